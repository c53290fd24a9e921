"""CasADi plumbing shared by every ``nlpsol``-based solver plugin.

* :func:`casadi_problem` — the NLP as one SX problem.  Its parameter vector
  ``p`` holds the NLP's parameters (scene data, fixed during a solve) and
  then its *live* parameters (the hyperplanes), so the constraints, their
  Jacobian and the Lagrangian's Hessian are plain SX functions that CasADi
  differentiates and evaluates without ever calling back into Python.
* :class:`BufferedSolve` — an ``nlpsol`` called through a CasADi
  ``FunctionBuffer`` bound to preallocated numpy arrays.  CasADi reads the
  parameters through the buffer's pointer at every evaluation, so writing the
  live values into that array after an iteration's hooks is all an update
  takes (:func:`parameters_read_through_buffer` checks it once per process).
  A plain call instead converts its numpy arguments to ``DM`` (0.2-0.4 ms per
  solve) and copies them, which is why parameters cannot change mid-solve
  that way.
* :class:`IterationCallback` — ``nlpsol``'s ``iteration_callback``: runs the
  NLP's iteration hooks with the current primal iterate, then refreshes the
  live values.  It uses ``eval_buffer``: with ``eval`` SWIG wraps its seven
  inputs in ``DM`` objects first, 85 µs per iteration against 16 µs
  (measured, holonomic example, N = 30).

Measured against the previous design (a zero-derivative Python ``Callback``
returning the live values inside every function evaluation, wrapped in MX):
that callback ran 3-4 times per iteration, and CasADi's derivatives through
the MX call cost 4-5x the SX ones on the UR5.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import lru_cache

import casadi as ca
import numpy as np

from .errors import SolverError
from .nlp import NLP


def casadi_problem(nlp: NLP) -> dict:
    """The ``nlpsol`` problem dict: ``p`` = the NLP's parameters, then its live parameters."""
    live = [lp.symbol for lp in nlp.live]
    if live and ca.depends_on(nlp.objective, ca.vertcat(*live)):
        raise ValueError("live parameters may enter the constraints only, not the objective")
    return {"x": nlp.x, "p": ca.vertcat(nlp.p, *live), "f": nlp.objective, "g": nlp.g}


def live_values(nlp: NLP) -> Callable[[], np.ndarray]:
    """One flat vector of every live parameter's current value, joined again only when one changes.

    Providers hand back the very same array until its values change (the
    contract of :meth:`sephyr.nlp.NLP.live_parameter`).
    """
    providers = [lp.value for lp in nlp.live]
    if len(providers) == 1:  # the common case (one hyperplane vector): no joining at all
        (provider,) = providers
        return lambda: np.asarray(provider(), dtype=float).reshape(-1)
    last: list = [None] * len(providers)
    joined = np.zeros(0)

    def value() -> np.ndarray:
        nonlocal joined
        parts = [p() for p in providers]
        if any(a is not b for a, b in zip(parts, last, strict=True)):
            joined = np.concatenate([np.asarray(p, dtype=float).reshape(-1) for p in parts])
            last[:] = parts
        return joined

    return value


class IterationCallback(ca.Callback):
    def __init__(self, nx: int, ng: int, np_: int, hooks, after: Callable[[], None]):
        ca.Callback.__init__(self)
        self._dims = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1, "p": np_, "lam_p": np_}
        self._hooks = hooks
        self._after = after
        self.error: BaseException | None = None
        self.construct("sephyr_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = self._dims[ca.nlpsol_out(i)]
        return ca.Sparsity.dense(n, 1) if n != 1 or ca.nlpsol_out(i) != "f" else ca.Sparsity.scalar()

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        x = np.frombuffer(arg[0], dtype=float).copy()  # CasADi's memory: valid during this call only
        status = 0
        try:
            for hook in self._hooks:
                hook(x)
            self._after()
        except Exception as exc:  # surfaced after the solve; stop the solver cleanly
            self.error = exc
            status = 1
        np.frombuffer(res[0], dtype=float)[0] = status
        return 0


class BufferedSolve:
    """One ``nlpsol`` of an NLP, solved as often as asked through a ``FunctionBuffer``.

    ``solve()`` copies the NLP's current initial guess, bounds, parameters
    and live values into the bound arrays, runs the solver and returns its
    outputs (copies) and this solve's statistics: the buffer's CasADi timers
    add up over its solves, so each solve reports the difference.
    """

    def __init__(self, nlp: NLP, plugin: str, name: str, options: dict):
        self.nlp = nlp
        self.live = live_values(nlp) if nlp.live else None
        self.n_static = nlp.n_parameters
        self.iteration = None
        opts = dict(options)
        if nlp.live and not parameters_read_through_buffer():
            raise SolverError(
                f"this CasADi ({ca.__version__}) copies an nlpsol's parameters at the start of a solve, "
                "so the hyperplanes cannot be updated between iterations; "
                "sephyr needs CasADi >= 3.6, whose FunctionBuffer reads them in place"
            )
        if nlp.iteration_hooks:
            self.iteration = IterationCallback(
                nlp.n_variables,
                nlp.n_constraints,
                self.n_static + sum(lp.symbol.numel() for lp in nlp.live),
                nlp.iteration_hooks,
                self._write_live,
            )
            opts["iteration_callback"] = self.iteration
        self.solver = ca.nlpsol(name, plugin, casadi_problem(nlp), opts)
        s = self.solver
        self._in = {s.name_in(i): np.zeros(s.size1_in(i) * s.size2_in(i)) for i in range(s.n_in())}
        self._out = {s.name_out(i): np.zeros(s.size1_out(i) * s.size2_out(i)) for i in range(s.n_out())}
        self._buffer, self._call = s.buffer()
        for i in range(s.n_in()):  # the buffer points into these arrays for its whole life
            self._buffer.set_arg(i, memoryview(self._in[s.name_in(i)]))
        for i in range(s.n_out()):
            self._buffer.set_res(i, memoryview(self._out[s.name_out(i)]))
        self._timers: dict[str, float] = {}

    def _write_live(self) -> None:
        if self.live is not None:
            self._in["p"][self.n_static :] = self.live()

    def solve(self) -> tuple[dict[str, np.ndarray], dict, float]:
        """(outputs, statistics of this solve, wall time); evaluation errors raise RuntimeError."""
        nlp = self.nlp
        bounds = nlp.bounds()
        for name in ("x0", "lbx", "ubx", "lbg", "ubg"):
            self._in[name][:] = bounds[name]
        self._in["p"][: self.n_static] = nlp.parameter_values()
        self._write_live()
        if self.iteration is not None:
            self.iteration.error = None
        t0 = time.perf_counter()
        try:
            self._call()
        finally:
            elapsed = time.perf_counter() - t0
            stats = self._buffer.stats()
            totals = {k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "t_proc_", "n_call_"))}
            stats.update({k: v - self._timers.get(k, 0.0) for k, v in totals.items()})  # this solve's share
            self._timers = totals
        return {k: v.copy() for k, v in self._out.items()}, stats, elapsed


@lru_cache(maxsize=1)
def parameters_read_through_buffer() -> bool:
    """Does an nlpsol called through a FunctionBuffer see parameter values written during its iteration callback?

    A probe, once per process (about 5 ms): min x² s.t. x ≥ p from x = 10, p
    moved from 1 to 5 at the third iteration; the answer is 5 only if the
    solver read the moved value.
    """
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    values = {
        "x0": 10.0,
        "p": 1.0,
        "lbx": -math.inf,
        "ubx": math.inf,
        "lbg": 0.0,
        "ubg": math.inf,
        "lam_x0": 0.0,
        "lam_g0": 0.0,
    }
    arrays = {k: np.array([v]) for k, v in values.items()}
    calls = []

    def move(_x) -> None:
        calls.append(1)
        if len(calls) == 3:
            arrays["p"][0] = 5.0

    probe = IterationCallback(1, 1, 1, [move], lambda: None)
    solver = ca.nlpsol(
        "sephyr_probe",
        "ipopt",
        {"x": x, "p": p, "f": x * x, "g": x - p},
        {
            "ipopt": {"print_level": 0, "sb": "yes"},
            "print_time": False,
            "iteration_callback": probe,
            "calc_lam_p": False,
        },
    )
    buffer, call = solver.buffer()
    outputs = {solver.name_out(i): np.zeros(1) for i in range(solver.n_out())}
    for i in range(solver.n_in()):
        buffer.set_arg(i, memoryview(arrays[solver.name_in(i)]))
    for i in range(solver.n_out()):
        buffer.set_res(i, memoryview(outputs[solver.name_out(i)]))
    call()
    return abs(outputs["x"][0] - 5.0) < 1e-4
