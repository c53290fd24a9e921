"""The result of one solve: everything a study row or a user needs, JSON-ready."""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from .errors import ResultError
from .files import write_text_atomically
from .shapes.shapes import as_numbers

#: the largest result file read back (a result of 10 000 samples of a 12-state arm is about 10 MB)
MAX_RESULT_BYTES = 2**30
#: statuses that are never a success, whatever the solver said
FAILED_STATUSES = ("collision", "inter_sample_collision", "unproven_between_samples")


@dataclass
class Result:
    success: bool  # solver converged AND the trajectory is collision-free by exact geometry
    status: str  # the NLP solver's status, or "collision" when it converged onto a colliding trajectory
    reason: str  # short explanation when not successful
    iterations: int
    wall_time_s: float  # the solve call only (updates included), not the construction
    wall_per_iter_s: float
    build_time_s: float  # NLP construction, reported separately
    objective: float
    n_ls: int
    n_qp: int
    t_ls_s: float
    t_qp_s: float
    min_clearance: float  # smallest exact signed distance robot/obstacle over all samples
    min_clearance_continuous: float  # the same on the refined grid between samples (sampled: an upper bound)
    collision_free: bool  # at the samples, with certify.margin
    inter_sample_collision: bool  # clear at the samples but not at a sub-step between them
    n_qp_fallback: int
    trajectory: list  # states, one row per sample
    controls: list  # one row per interval
    times: list  # sample times
    scene: dict
    config: dict
    hyperplanes: dict = field(default_factory=dict)  # engine statistics
    solver_stats: dict = field(default_factory=dict)
    solver_status: str = ""  # the NLP solver's own status, always
    final_time_s: float | None = None  # T, for free-time problems
    worst_pair: dict = field(default_factory=dict)
    certificate: dict = field(default_factory=dict)
    active_hyperplanes: list = field(default_factory=list)  # final planes of pairs within the broad-phase threshold
    #: a frozen finish (the formulation's ``wants_frozen_finish``), a swept re-solve (``"then": "swept"``) or a retry
    #: (``"then": "retry"``, ``Formulation.retry_options``): the first solve's status and iterations
    finish: dict = field(default_factory=dict)
    #: a lower bound on the clearance at every instant (sephyr.continuous); NaN where it was only sampled
    proven_clearance: float = math.nan
    #: "bound" (proved for every instant), "sampled" (sub-steps only) or "not_checked" (the samples collide)
    between_samples: str = ""

    @property
    def first_solver_status(self) -> str | None:
        """The status of the solve before a frozen finish, a swept re-solve (``finish["then"] == "swept"``:
        ``formulation.between_samples = "samples_then_swept"``) or a retry (``"retry"``: a plane budget that
        overflowed), or None when there was none."""
        return self.finish.get("first_status")

    def __repr__(self) -> str:  # the dataclass repr would print the whole trajectory
        return (
            f"Result(success={self.success}, status={self.status!r}, iterations={self.iterations}, "
            f"objective={self.objective:.6g}, "
            f"wall_time_s={self.wall_time_s:.3g}, min_clearance={self.min_clearance:.3g}, "
            f"samples={len(self.trajectory)})"
        )

    # numpy views of the JSON-ready lists
    @property
    def state_array(self) -> np.ndarray:
        """States, one row per sample: (N + 1, nx)."""
        return np.asarray(self.trajectory, dtype=float)

    @property
    def control_array(self) -> np.ndarray:
        """Controls, one row per interval: (N, nu)."""
        return np.asarray(self.controls, dtype=float)

    @property
    def time_array(self) -> np.ndarray:
        """Sample times: (N + 1,)."""
        return np.asarray(self.times, dtype=float)

    @classmethod
    def read(cls, path: str | Path) -> Result:
        """A result written by :meth:`write` (or ``sephyr solve --out``), with its numbers restored.

        Anything else is a :class:`~sephyr.errors.ResultError` naming the file and field: not JSON, a field
        of the wrong type, a trajectory that is not numbers, or ``success`` that its certificate contradicts.
        """
        path = Path(path)
        try:
            with open(path, "rb") as fh:
                text = fh.read(MAX_RESULT_BYTES + 1)
        except OSError as exc:
            raise ResultError(str(path), f"cannot read: {exc.strerror or exc}", accepted="a result file") from None
        if len(text) > MAX_RESULT_BYTES:
            raise ResultError(str(path), f"is over {MAX_RESULT_BYTES:,} bytes", accepted="a result file")
        try:
            data = json.loads(text.decode("utf-8", errors="replace"))
        except (ValueError, RecursionError) as exc:
            raise ResultError(str(path), f"is not JSON: {str(exc)[:80]}", accepted="a result file") from None
        if not isinstance(data, dict):
            raise ResultError(str(path), f"holds {type(data).__name__}", accepted="a result: a JSON table")
        values = {}
        for f in fields(cls):
            if f.name not in data:
                if f.default is MISSING and f.default_factory is MISSING:  # a field without a default is required
                    raise ResultError(f"{path}: {f.name}", "is missing", accepted="a result written by sephyr")
                continue
            value = _restore(data[f.name])
            problem = _check_field(f.name, str(f.type), value)
            if problem:
                raise ResultError(f"{path}: {f.name}", problem, accepted="a result written by sephyr")
            values[f.name] = value
        result = cls(**values)
        contradiction = result.contradiction()
        if contradiction:
            raise ResultError(f"{path}: success", contradiction, accepted="a result whose certificate supports it")
        return result

    def contradiction(self) -> str | None:
        """Why ``success`` is not what the certificate supports (None when it is): success needs a status that
        is not a failure, the samples clear, and between them what ``certify.between_samples`` demands."""
        if not self.success:
            return None
        cert = self.certificate
        between = self.config.get("certify", {}).get("between_samples", "fail")
        proof = cert.get("between_samples") or {}
        if self.status in FAILED_STATUSES:
            return f"true with status {self.status!r}"
        if not (self.collision_free and cert.get("collision_free")):
            return "true, but the certificate finds the samples in collision"
        if between == "fail" and (self.inter_sample_collision or cert.get("inter_sample_collision")):
            return "true, but the certificate finds a collision between samples"
        if between == "fail" and proof.get("method") == "bound" and not proof.get("proved"):
            return "true, but the certificate does not prove the clearance between samples"
        return None

    def to_arrow(self):
        """The trajectory as a ``pyarrow.Table``, one row per sample: ``time``, ``x0``… (the state), ``u0``… (the
        control applied from that sample on; null at the last). ``.to_pandas()`` for pandas,
        ``polars.from_arrow(...)`` for polars."""
        import pyarrow as pa

        states, controls = self.state_array, self.control_array
        columns = {"time": pa.array(self.time_array)}
        columns |= {f"x{i}": pa.array(states[:, i]) for i in range(states.shape[1] if states.ndim == 2 else 0)}
        for i in range(controls.shape[1] if controls.ndim == 2 else 0):
            columns[f"u{i}"] = pa.array([*controls[:, i].tolist(), None], type=pa.float64())
        return pa.table(columns)

    def plot(self, path: str | Path) -> None:
        """The figure of ``sephyr solve --plot``: the 2D scene, trajectory and active hyperplanes, or the arm in 3D."""
        from .plotting import plot_result

        plot_result(self, Path(path))

    def to_dict(self) -> dict:
        return json_safe(asdict(self))

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def write(self, path: str | Path) -> None:
        """Write atomically (temp file, then rename) so a crash never leaves half a file."""
        write_text_atomically(path, self.to_json(indent=2))

    def summary(self) -> str:
        verdict = "success" if self.success else "FAILED"
        lines = [
            f"{verdict}: status {self.status}" + (f" ({self.reason})" if self.reason else ""),
            f"  iterations {self.iterations}, wall {self.wall_time_s * 1e3:.2f} ms ({self.wall_per_iter_s * 1e3:.3f} "
            f"ms/iter), build {self.build_time_s * 1e3:.0f} ms",
            *self._second_solve(),
            f"  objective {self.objective:.6g}",
            f"  hyperplanes: {self.n_ls} in collision ({self._backend('in_collision')}, {self.t_ls_s * 1e3:.3f} ms), "
            f"{self.n_qp} collision-free ({self._backend('collision_free')}, {self.t_qp_s * 1e3:.3f} ms), "
            f"{self.n_qp_fallback} rejected and replaced",
            f"  min clearance {self.min_clearance:.4g} m at the samples (exact geometry), "
            f"{self._between_samples()} -> "
            + (
                "IN COLLISION"
                if not self.collision_free
                else "collision-free"
                + (
                    ", but not between samples"
                    if self.inter_sample_collision
                    else ", not proved between samples"
                    if self.status == "unproven_between_samples"
                    else ""
                )
            ),
        ]
        return "\n".join(lines)

    def _second_solve(self) -> list[str]:
        """A line saying what followed a first solve that did not succeed (none when there was one solve)."""
        if "first_status" not in self.finish:
            return []
        then = self.finish.get("then")
        if then == "swept":
            what = "then solved again with swept hyperplanes"
        elif then == "retry":
            what = "then solved again with " + options_text(self.finish["retry"])
        else:
            what = "then finished with the hyperplanes frozen"
        first = f"{self.finish['first_status']} after {self.finish['first_iterations']} iterations"
        return [f"  the first solve ended in {first}; {what} (counts and times above: every solve's)"]

    def _between_samples(self) -> str:
        sampled = f"{self.min_clearance_continuous:.4g} m at sub-steps between them"
        if self.between_samples == "bound" and math.isinf(self.proven_clearance) and self.proven_clearance < 0:
            return f"{sampled}, nothing proved at every instant (a motion's hull meets an obstacle)"
        if self.between_samples == "bound":
            drift = self.certificate.get("between_samples", {}).get("integration_error", 0.0)
            how = "proved by a motion bound"
            if drift > 0.0:  # its reference's own error is a step-doubling estimate (sephyr.continuous)
                how += f", the integrator's error of up to {drift:.2g} m included"
            return f"{sampled}, >= {self.proven_clearance:.4g} m at every instant ({how})"
        if self.between_samples == "sampled":
            return f"{sampled} (sampled only: the robot gives no motion bound)"
        return sampled

    def _backend(self, slot: str) -> str:
        """The hyperplane backend of a slot as the config names it (``qp`` with its qpsolvers backend)."""
        table = self.config.get("hyperplanes", {}).get(slot, {})
        name = str(table.get("backend", "?"))
        return f"{name}: {table['solver']}" if "solver" in table else name


_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
_TYPES = {"bool": (bool,), "str": (str,), "int": (int,), "float": (int, float), "list": (list,), "dict": (dict,)}
_ARRAYS = {"trajectory": 2, "controls": 2, "times": 1}  # fields that are arrays of numbers, and their rank


def _check_field(name: str, annotation: str, value) -> str | None:
    """Why ``value`` does not fit a Result field annotated ``annotation`` (None when it does)."""
    if value is None and "None" in annotation:
        return None
    types = _TYPES[annotation.split(" |")[0]]
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        return f"got {value!r:.60}, not {annotation}"
    if name in _ARRAYS:
        try:
            arr = as_numbers(value)
        except (TypeError, ValueError) as exc:
            return f"is not an array of numbers ({exc})"
        if arr.ndim != _ARRAYS[name] and arr.size:
            return f"has shape {arr.shape}, not {_ARRAYS[name]}-dimensional"
    return None


def _restore(value):
    """Inverse of :func:`json_safe` for what it changed: non-finite numbers written as strings."""
    if isinstance(value, dict):
        return {k: _restore(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore(v) for v in value]
    return _NON_FINITE.get(value, value) if isinstance(value, str) else value


def json_safe(value):
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else ("inf" if value > 0 else "-inf" if value < 0 else "nan")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def options_text(options: dict) -> str:
    """Config options as a reader writes them: ``key = value, ...`` (a retry's, in its reason and summary)."""
    return ", ".join(f"{key} = {value!r}" for key, value in options.items())
