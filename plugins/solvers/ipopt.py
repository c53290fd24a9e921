"""Ipopt through CasADi's ``nlpsol`` (MUMPS by default)."""

from __future__ import annotations

import ctypes.util
from pathlib import Path

from sephyr.casadi_bridge import NlpsolSolver, pass_through
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import NLPSolver
from sephyr.nlp import NLP
from sephyr.options import Option, in_range

HSL_SOLVERS = {"ma27", "ma57", "ma77", "ma86", "ma97"}

#: Ipopt's warm start from a previous solve's primal and dual point: a barrier parameter near the end of a solve
#: and small pushes off the bounds (measured on examples/moving.toml's closed loop, unshifted multipliers: median
#: 4 iterations a re-plan with mu_init 1e-6, 7 with 1e-4, 9 with 1e-3, against 10 from the primal point alone)
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-6,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
}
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
    #: its warm start (WARM_START: the previous multipliers, a small barrier) fits the previous rows: measured on
    #: examples/moving.toml, 5 iterations a re-plan with the shifted planes, 7 with planes classified afresh
    warm_planes = "shifted"

    def __init__(self, **config):
        super().__init__(**config)
        # not bound as an attribute: ``options`` is the schema's name
        options = pass_through(self.config["options"])
        linear = options.get("linear_solver", "mumps")
        if isinstance(linear, str) and linear.lower() in HSL_SOLVERS and not hsl_available():
            raise ConfigError(
                "options.linear_solver",
                f"{linear!r} needs the HSL library (libhsl.so / libcoinhsl.so), which is not installed",
                accepted="'mumps' (the default, bundled with CasADi), or install HSL and put it on LD_LIBRARY_PATH",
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

    def warm_started(self) -> Ipopt:
        """Ipopt from the given multipliers (WARM_START; the user's own options win)."""
        return Ipopt(**{**self.config, "options": {**WARM_START, **self.config["options"]}})


class IpoptSolver(NlpsolSolver):
    """One Ipopt ``nlpsol`` for one NLP structure, solved as often as asked.

    See :class:`~sephyr.casadi_bridge.BufferedSolve`.
    """

    def __init__(self, nlp: NLP, ipopt_options: dict):
        # calc_lam_p: CasADi would evaluate the Lagrangian's p-gradient after every solve; nothing reads it
        opts = {"ipopt": ipopt_options, "print_time": False, "error_on_fail": False, "calc_lam_p": False}
        super().__init__(nlp, "ipopt", opts)
        self.reasons = _REASONS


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


@hookimpl
def sephyr_register_nlp_solvers(register):
    register.add(Ipopt)
