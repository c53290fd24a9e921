"""A solver-agnostic NLP container built with CasADi SX.

Transcriptions add variables and constraints; formulations add constraints,
*live parameters* (values that change between solver iterations: the solver
reads them again after every iteration's hooks) and iteration hooks.  *Parameters* hold the
scene data that change between solves (start, goal, obstacles): the NLP is
built once per structure and solved many times with new parameter values and
initial guesses.  NLP solver plugins turn it into a CasADi ``nlpsol`` with
:func:`sephyr.casadi_bridge.casadi_problem`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import PluginFailure


@dataclass
class Block:
    name: str
    start: int
    size: int


@dataclass
class LiveParameter:
    name: str
    symbol: ca.SX
    value: Callable[[], np.ndarray]
    #: ``(used, now) -> bool``: whether a round solved with the values ``used`` needs no other round for this
    #: parameter's sake, now that its hooks give ``now``; None: only when they are equal
    settled: Callable[[np.ndarray, np.ndarray], bool] | None = None


@dataclass
class StageLayout:
    """What a transcription knows of its stages (indices into the NLP's variables and constraints)."""

    N: int
    states: list[np.ndarray]  # N + 1 index arrays: x_k
    controls: list[np.ndarray]  # N index arrays: u_k
    gaps: list[np.ndarray]  # N row arrays: x_{k+1} − F(x_k, u_k), row i for states[k + 1][i]
    globals: np.ndarray  # variables constant over the horizon (free final time): lifted to states


class NLP:
    def __init__(self) -> None:
        self._vars: list[ca.SX] = []
        self._lbx: list[np.ndarray] = []
        self._ubx: list[np.ndarray] = []
        self._x0: list[np.ndarray] = []
        self._cons: list[ca.SX] = []
        self._lbg: list[np.ndarray] = []
        self._ubg: list[np.ndarray] = []
        self.variable_blocks: dict[str, Block] = {}
        self.constraint_blocks: dict[str, Block] = {}
        self.objective: ca.SX = ca.SX(0)
        self.live: list[LiveParameter] = []
        self._params: list[ca.SX] = []
        self._param_values: list[np.ndarray] = []
        self.parameter_blocks: dict[str, Block] = {}
        self._np = 0
        self.iteration_hooks: list[Callable[[np.ndarray], None]] = []
        self._nx = 0
        self._ng = 0
        #: the stages of an OCP's NLP, set by the transcription; None: unknown
        self.stages: StageLayout | None = None

    # -- building ----------------------------------------------------------------
    def variable(self, name: str, rows: int, cols: int = 1, *, lb=-np.inf, ub=np.inf, init=0.0) -> ca.SX:
        """A (rows, cols) matrix of decision variables, stored column-major."""
        if name in self.variable_blocks:
            raise ValueError(f"variable block {name!r} exists")
        sym = ca.SX.sym(name, rows, cols)
        n = rows * cols
        self._vars.append(ca.vec(sym))
        self._lbx.append(_fill(lb, rows, cols))
        self._ubx.append(_fill(ub, rows, cols))
        self._x0.append(_fill(init, rows, cols))
        self.variable_blocks[name] = Block(name, self._nx, n)
        self._nx += n
        return sym

    def set_initial_vector(self, x: np.ndarray) -> None:
        """The whole initial guess at once, as the solver's primal vector (e.g. a previous solve's last iterate)."""
        x = np.asarray(x, dtype=float)
        start = 0
        for i, block in enumerate(self.variable_blocks.values()):
            self._x0[i] = x[start : start + block.size].copy()
            start += block.size

    def variable_bounds(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of variable block ``name`` (flat, column-major; copies)."""
        i = list(self.variable_blocks).index(name)
        return self._lbx[i].copy(), self._ubx[i].copy()

    def set_variable_bounds(self, name: str, lb, ub) -> None:
        """New bounds for variable block ``name`` (flat, column-major): per-solve data, the structure stays."""
        i = list(self.variable_blocks).index(name)
        n = self.variable_blocks[name].size
        self._lbx[i] = np.broadcast_to(np.asarray(lb, float).reshape(-1), (n,)).copy()
        self._ubx[i] = np.broadcast_to(np.asarray(ub, float).reshape(-1), (n,)).copy()

    def set_initial(self, name: str, value) -> None:
        i = list(self.variable_blocks).index(name)
        block = self.variable_blocks[name]
        self._x0[i] = np.asarray(value, dtype=float).reshape(-1, order="F") * np.ones(block.size)

    def parameter(self, name: str, size: int) -> ca.SX:
        """A parameter vector, fixed during a solve; its value is set per solve with :meth:`set_parameter`."""
        if name in self.parameter_blocks:
            raise ValueError(f"parameter block {name!r} exists")
        sym = ca.SX.sym(name, size)
        self._params.append(sym)
        self._param_values.append(np.full(size, np.nan))  # NaN until set: an unset parameter cannot go unnoticed
        self.parameter_blocks[name] = Block(name, self._np, size)
        self._np += size
        return sym

    def set_parameter(self, name: str, value) -> None:
        i = list(self.parameter_blocks).index(name)
        size = self.parameter_blocks[name].size
        value = np.asarray(value, dtype=float).reshape(-1, order="F")
        if value.size != size:
            raise ValueError(f"parameter {name!r} has {size} values, got {value.size}")
        self._param_values[i] = value.copy()

    def constraint(self, name: str, expr, lb=0.0, ub=0.0) -> None:
        """``lb <= expr <= ub`` (expr flattened column-major)."""
        expr = ca.vec(ca.SX(expr) if not isinstance(expr, ca.SX) else expr)
        n = expr.numel()
        if name in self.constraint_blocks:
            raise ValueError(f"constraint block {name!r} exists")
        self._cons.append(expr)
        self._lbg.append(np.broadcast_to(np.asarray(lb, float).reshape(-1), (n,)).copy())
        self._ubg.append(np.broadcast_to(np.asarray(ub, float).reshape(-1), (n,)).copy())
        self.constraint_blocks[name] = Block(name, self._ng, n)
        self._ng += n

    def set_constraint_bounds(self, name: str, lb, ub) -> None:
        """New bounds for the constraint block ``name`` (e.g. bounds that depend on a bridged OCP's parameters)."""
        i = list(self.constraint_blocks).index(name)
        n = self.constraint_blocks[name].size
        self._lbg[i] = np.broadcast_to(np.asarray(lb, float).reshape(-1), (n,)).copy()
        self._ubg[i] = np.broadcast_to(np.asarray(ub, float).reshape(-1), (n,)).copy()

    def live_parameter(
        self,
        name: str,
        size: int,
        value: Callable[[], np.ndarray],
        settled: Callable[[np.ndarray, np.ndarray], bool] | None = None,
    ) -> ca.SX:
        """A parameter vector that changes *during* a solve.

        ``value()`` is read at the start of a solve and after every iteration's hooks.

        To the solver it is a parameter, so its derivative is zero (the
        zero-order Taylor approximation of Eq. 7).  ``value()`` must return a
        *new* array object whenever the values change: several live
        parameters are joined again only when one of them does.  ``settled``
        (default: equal values) tells a solver that runs in rounds whether the
        values a round used still serve once its hooks have moved them (see
        :func:`sephyr.casadi_bridge.solve_in_rounds`).
        """
        sym = ca.SX.sym(name, size)
        self.live.append(LiveParameter(name, sym, value, settled))
        return sym

    def on_iteration(self, hook: Callable[[np.ndarray], None]) -> None:
        """Call ``hook(x)`` with the primal iterate after every solver iteration."""
        self.iteration_hooks.append(hook)

    def run_iteration_hooks(self, out: SolverOutput) -> SolverOutput | None:
        """The iteration hooks at ``out``'s iterate, run by the caller rather than the solver (between rounds,
        or a real-time iterate's preparation): None when they ran, else ``out`` failed as the plugin that raised
        (``plugin_error``)."""
        try:
            for hook in self.iteration_hooks:
                hook(out.x)
        except PluginFailure as exc:
            return dataclasses.replace(out, success=False, status="plugin_error", reason=str(exc))
        return None

    # -- assembled views -----------------------------------------------------------
    @property
    def x(self) -> ca.SX:
        return ca.vertcat(*self._vars)

    @property
    def g(self) -> ca.SX:
        return ca.vertcat(*self._cons) if self._cons else ca.SX(0, 1)

    @property
    def p(self) -> ca.SX:
        return ca.vertcat(*self._params) if self._params else ca.SX(0, 1)

    @property
    def n_parameters(self) -> int:
        return self._np

    def parameter_values(self) -> np.ndarray:
        return np.concatenate(self._param_values) if self._param_values else np.zeros(0)

    @property
    def n_variables(self) -> int:
        return self._nx

    @property
    def n_constraints(self) -> int:
        return self._ng

    def bounds(self) -> dict[str, np.ndarray]:
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
        return {
            "x0": cat(self._x0),
            "lbx": cat(self._lbx),
            "ubx": cat(self._ubx),
            "lbg": cat(self._lbg),
            "ubg": cat(self._ubg),
        }

    def value(self, z: np.ndarray, name: str) -> np.ndarray:
        """The named variable block of a primal vector (flat, column-major)."""
        block = self.variable_blocks[name]
        return np.asarray(z, dtype=float)[block.start : block.start + block.size]


def evaluator(x: ca.SX, expr: ca.SX, shape: tuple[int, ...]) -> Callable[[np.ndarray], np.ndarray]:
    """``z -> expr(z)`` as an array of ``shape`` (filled row-major from ``expr``'s column): one compiled function
    called through a CasADi ``FunctionBuffer`` on preallocated arrays, ≈ 0.5 µs a call against ≈ 45 µs for a plain
    call with its numpy/DM conversions (an update's hot path). Build it once (it costs milliseconds)."""
    fn = ca.Function("evaluator", [x], [expr])
    z_in = np.zeros(x.numel())
    out = np.zeros(shape)
    buffer, trigger = fn.buffer()
    buffer.set_arg(0, memoryview(z_in))
    buffer.set_res(0, memoryview(out.reshape(-1)))

    def evaluate(z: np.ndarray) -> np.ndarray:
        z_in[:] = z
        trigger()
        return out.copy()  # the buffer overwrites ``out`` at the next call

    evaluate.buffer = buffer  # the buffer points into z_in and out: it lives as long as the closure
    return evaluate


def _fill(value, rows: int, cols: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == rows:  # one value per row, for every column (N = 1 too)
        arr = np.repeat(arr[:, None], cols, axis=1)
    return np.broadcast_to(arr, (rows, cols)).reshape(-1, order="F").copy()


@dataclass
class SolverOutput:
    """What an NLP solver plugin returns; failures are values, not exceptions."""

    x: np.ndarray
    objective: float
    g: np.ndarray
    success: bool
    status: str
    iterations: int
    wall_time_s: float
    reason: str = ""
    stats: dict = field(default_factory=dict)
