"""Ipopt through CasADi's ``nlpsol`` (MUMPS by default)."""

from __future__ import annotations

import ctypes.util
import math
import time

import casadi as ca
import numpy as np

from sephyr.casadi_bridge import IterationCallback, LiveValues, casadi_problem
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BuiltSolver, NLPSolver
from sephyr.nlp import NLP, SolverOutput
from sephyr.options import Option, in_range

HSL_SOLVERS = {"ma27", "ma57", "ma77", "ma86", "ma97"}
HSL_LIBRARIES = ("hsl", "coinhsl")


def hsl_available() -> bool:
    return any(ctypes.util.find_library(name) for name in HSL_LIBRARIES)


class Ipopt(NLPSolver):
    name = "ipopt"
    summary = "Ipopt interior point (CasADi nlpsol); MUMPS linear solver unless told otherwise"
    options = {
        "options": Option({}, "table", "Ipopt options passed through (e.g. max_iter, tol, linear_solver)"),
        "print_level": Option(0, "int", "Ipopt print_level (0 silent .. 12)", in_range(0, 12)),
    }

    def __init__(self, options: dict | None = None, print_level: int = 0):
        options = dict(options or {})
        super().__init__(options=options, print_level=print_level)
        linear = options.get("linear_solver", "mumps")
        if isinstance(linear, str) and linear.lower() in HSL_SOLVERS and not hsl_available():
            raise ConfigError(
                "options.linear_solver",
                f"{linear!r} needs the HSL library (libhsl.so / libcoinhsl.so), which is not installed",
                accepted="'mumps' (the default, bundled with CasADi), or install HSL and put it on LD_LIBRARY_PATH",
            )
        for key, value in options.items():
            if not isinstance(value, (int, float, str)) or isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"options.{key}", f"got {value!r}", accepted="a finite number or a string (an Ipopt option value)")
        self.ipopt_options = {"print_level": print_level, "sb": "yes", **options}

    def build(self, nlp: NLP) -> "IpoptSolver":
        return IpoptSolver(nlp, self.ipopt_options)


class IpoptSolver(BuiltSolver):
    """One ``nlpsol`` for one NLP structure, solved as often as asked.

    It is called through a CasADi ``FunctionBuffer`` bound to preallocated
    numpy arrays: a plain call converts its six numpy arguments to ``DM``
    first, which cost 0.2-0.4 ms per solve (measured, holonomic example),
    as much as a third of a short 2D solve.
    """

    def __init__(self, nlp: NLP, ipopt_options: dict):
        self.nlp = nlp
        problem, self._keep_alive, derivatives = casadi_problem(nlp)  # Python callbacks the solver calls: they live as long as it does
        self.live = next((obj for obj in self._keep_alive if isinstance(obj, LiveValues)), None)
        # calc_lam_p: with parameters, CasADi would evaluate the Lagrangian's p-gradient after every solve; nothing reads it
        opts: dict = {"ipopt": ipopt_options, "print_time": False, "error_on_fail": False, "calc_lam_p": False, **derivatives}
        self.iteration = None
        if nlp.iteration_hooks:
            self.iteration = IterationCallback(nlp.n_variables, nlp.n_constraints, nlp.n_parameters, nlp.iteration_hooks)
            opts["iteration_callback"] = self.iteration
        try:
            self.solver = ca.nlpsol("sephyr_ipopt", "ipopt", problem, opts)
        except RuntimeError as exc:
            raise ConfigError("solver.options", f"Ipopt rejected the set-up: {_first_line(exc)}", accepted="valid Ipopt options") from None
        s = self.solver
        self._in = {s.name_in(i): np.zeros(s.size1_in(i) * s.size2_in(i)) for i in range(s.n_in())}
        self._out = {s.name_out(i): np.zeros(s.size1_out(i) * s.size2_out(i)) for i in range(s.n_out())}
        self._buffer, self._call = s.buffer()
        for i in range(s.n_in()):
            self._buffer.set_arg(i, memoryview(self._in[s.name_in(i)]))
        for i in range(s.n_out()):
            self._buffer.set_res(i, memoryview(self._out[s.name_out(i)]))
        self._timers: dict[str, float] = {}  # the buffer's timers add up over its solves: the totals after the last one

    def solve(self) -> SolverOutput:
        nlp, iteration = self.nlp, self.iteration
        bounds = nlp.bounds()
        for name in ("x0", "lbx", "ubx", "lbg", "ubg"):
            self._in[name][:] = bounds[name]
        self._in["p"][:] = nlp.parameter_values()
        if iteration is not None:
            iteration.error = None
        if self.live is not None:
            self.live.evaluations, self.live.seconds = 0, 0.0
        t0 = time.perf_counter()
        try:
            self._call()
        except RuntimeError as exc:  # evaluation errors: a result, not a crash
            elapsed = time.perf_counter() - t0
            return SolverOutput(bounds["x0"], math.nan, np.full(nlp.n_constraints, np.nan), False, "exception", 0, elapsed, _first_line(exc))
        elapsed = time.perf_counter() - t0
        res = {k: v.copy() for k, v in self._out.items()}  # the buffer's arrays are overwritten by the next solve
        stats = self._buffer.stats()
        totals = {k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "t_proc_", "n_call_"))}
        stats.update({k: v - self._timers.get(k, 0.0) for k, v in totals.items()})  # this solve's share
        self._timers = totals
        status = str(stats.get("return_status", "unknown"))
        reason = ""
        if iteration is not None and iteration.error is not None:
            status = "iteration_hook_failed"
            reason = f"{type(iteration.error).__name__}: {iteration.error}"
        elif not stats.get("success", False):
            reason = _REASONS.get(status, status.replace("_", " ").lower())
        return SolverOutput(
            x=res["x"],
            objective=float(res["f"][0]),
            g=res["g"],
            success=bool(stats.get("success", False)) and (iteration is None or iteration.error is None),
            status=status,
            iterations=int(stats.get("iter_count", 0)),
            wall_time_s=elapsed,
            reason=reason,
            stats={
                "t_wall_nlp_f": _t(stats, "nlp_f"),
                "t_wall_nlp_g": _t(stats, "nlp_g"),
                "t_wall_nlp_jac_g": _t(stats, "nlp_jac_g"),
                "t_wall_nlp_hess_l": _t(stats, "nlp_hess_l"),
                "t_wall_callback": _t(stats, "callback_fun"),  # the iteration callback: hyperplane updates included
                "n_live_values": self.live.evaluations if self.live is not None else 0,  # Python crossings from function evaluations
                "t_live_values": self.live.seconds if self.live is not None else 0.0,
            },
        )


_REASONS = {
    "Infeasible_Problem_Detected": "Ipopt converged to a point of local infeasibility",
    "Restoration_Failed": "the restoration phase failed (often: constraints changed under the solver)",
    "Maximum_Iterations_Exceeded": "hit max_iter before convergence",
    "Error_In_Step_Computation": "the step computation failed (singular or ill-conditioned KKT system)",
    "Invalid_Number_Detected": "NaN or Inf in a function evaluation",
    "User_Requested_Stop": "stopped by an iteration hook",
    "Maximum_CpuTime_Exceeded": "hit max_cpu_time",
    "Maximum_WallTime_Exceeded": "hit max_wall_time",
    "Solved_To_Acceptable_Level": "converged to the acceptable tolerance only",
}


def _t(stats: dict, name: str) -> float:
    return float(stats.get(f"t_wall_{name}", 0.0) or 0.0)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[-1] if text else type(exc).__name__


@hookimpl
def sephyr_register_nlp_solvers(register):
    register.add(Ipopt)
