"""Ipopt through CasADi's ``nlpsol`` (MUMPS by default)."""

from __future__ import annotations

import ctypes.util
import math
import time
from pathlib import Path

import numpy as np
from sephyr.casadi_bridge import BufferedSolve
from sephyr.errors import ConfigError, PluginFailure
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

    def __init__(self, **config):
        super().__init__(**config)
        options = dict(self.config["options"])  # not bound as an attribute: ``options`` is the schema's name
        linear = options.get("linear_solver", "mumps")
        if isinstance(linear, str) and linear.lower() in HSL_SOLVERS and not hsl_available():
            raise ConfigError(
                "options.linear_solver",
                f"{linear!r} needs the HSL library (libhsl.so / libcoinhsl.so), which is not installed",
                accepted="'mumps' (the default, bundled with CasADi), or install HSL and put it on LD_LIBRARY_PATH",
            )
        for key, value in options.items():
            if not isinstance(value, (int, float, str)) or (isinstance(value, float) and not math.isfinite(value)):
                raise ConfigError(
                    f"options.{key}", f"got {value!r}", accepted="a finite number or a string (an Ipopt option value)"
                )
        log = options.get("output_file")
        if isinstance(log, str) and Path(log).exists() and Path(log).is_file():
            raise ConfigError(
                "options.output_file",
                f"{log} exists and Ipopt would truncate it",
                accepted="a new file for Ipopt's log (or remove the old one first)",
            )
        self.ipopt_options = {"print_level": self.print_level, "sb": "yes", **options}

    def build(self, nlp: NLP) -> IpoptSolver:
        return IpoptSolver(nlp, self.ipopt_options)


class IpoptSolver(BuiltSolver):
    """One Ipopt ``nlpsol`` for one NLP structure, solved as often as asked.

    See :class:`~sephyr.casadi_bridge.BufferedSolve`.
    """

    def __init__(self, nlp: NLP, ipopt_options: dict):
        self.nlp = nlp
        # calc_lam_p: CasADi would evaluate the Lagrangian's p-gradient after every solve; nothing reads it
        opts = {"ipopt": ipopt_options, "print_time": False, "error_on_fail": False, "calc_lam_p": False}
        try:
            self.buffered = BufferedSolve(nlp, "ipopt", "sephyr_ipopt", opts)
        except RuntimeError as exc:
            raise ConfigError(
                "solver.options", f"Ipopt rejected the set-up: {_first_line(exc)}", accepted="valid Ipopt options"
            ) from None

    def solve(self) -> SolverOutput:
        nlp, iteration = self.nlp, self.buffered.iteration
        t0 = time.perf_counter()
        try:
            res, stats, elapsed = self.buffered.solve()
        except RuntimeError as exc:  # evaluation errors: a result, not a crash
            return SolverOutput(
                nlp.bounds()["x0"],
                math.nan,
                np.full(nlp.n_constraints, np.nan),
                False,
                "exception",
                0,
                time.perf_counter() - t0,
                _first_line(exc),
            )
        status = str(stats.get("return_status", "unknown"))
        reason = ""
        if iteration is not None and iteration.error is not None:
            failed_plugin = isinstance(iteration.error, PluginFailure)
            status = "plugin_error" if failed_plugin else "iteration_hook_failed"
            reason = str(iteration.error) if failed_plugin else f"{type(iteration.error).__name__}: {iteration.error}"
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
