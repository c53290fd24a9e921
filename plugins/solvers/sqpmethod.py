"""CasADi's ``sqpmethod``: sequential quadratic programming with a QP solver chosen by name.

Each SQP iteration solves one QP through one of CasADi's conic interfaces
(``qpoases`` by default; ``hpipm``, ``qrqp``, ``osqp``, ``proxqp``, ``daqp``).
``highs`` is left out: it crashed the process ("corrupted double-linked
list") on the coupled holonomic NLP.  ``hpipm`` detects a stage structure
of its own and refuses the coupled formulation's NLP and the UR5's; on the
holonomic decoupled one, warm-started in a re-planning loop, it needs one
iteration a re-solve (docs/solvers.md, docs/moving.md).

``sqpmethod`` calls the iteration callback, so the hyperplanes move between
its iterations as with Ipopt.  But it evaluates the constraints *before* the
callback, so an iteration's QP still sees the planes of the previous one, and
its convergence test can pass on planes that have just moved (measured on the
holonomic example: "converged" after 2 iterations, the trajectory 15 mm into
an obstacle).  So a solve runs in rounds (:func:`sephyr.casadi_bridge.solve_in_rounds`):
the next round starts from the last one's solution and multipliers, until the
planes stop moving.  With the planes fixed the decoupled NLP of the holonomic
robot is a QP, which one SQP iteration solves.
"""

from __future__ import annotations

import casadi as ca
from sephyr.casadi_bridge import ACCEPTABLE_ROUND_TOLERANCE, ROUND_TOLERANCE, NlpsolSolver, pass_through, quiet_stdout
from sephyr.errors import ConfigError, closest
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import NLPSolver
from sephyr.nlp import NLP
from sephyr.options import Option, in_range

#: CasADi conic plugins that solve convex QPs with inequality constraints, as sqpmethod needs
QP_SOLVERS = ("qrqp", "osqp", "proxqp", "qpoases", "hpipm", "daqp")

#: options that keep each QP solver quiet and make a failed QP a status, not an exception
_QUIET = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False}},
    "qpoases": {"printLevel": "none"},
}


def has_conic(name: str) -> bool:
    """Whether CasADi has the QP interface (loading qpOASES prints its licence banner to stdout: kept off it)."""
    with quiet_stdout():
        return bool(ca.has_conic(name))


def _check_qp_solver(key: str, name: str) -> None:
    """A QP solver sqpmethod can use and this CasADi has, else a ConfigError naming ``key``."""
    if name not in QP_SOLVERS:
        raise ConfigError(
            key,
            f"{name!r} is not a QP solver sqpmethod can use",
            accepted=", ".join(QP_SOLVERS),
            suggestion=closest(name, QP_SOLVERS),
        )
    if not has_conic(name):
        usable = [q for q in QP_SOLVERS if has_conic(q)]
        raise ConfigError(key, f"this CasADi ({ca.__version__}) has no {name!r} interface", accepted=", ".join(usable))


class Sqpmethod(NLPSolver):
    name = "sqpmethod"
    summary = "CasADi sqpmethod (SQP, exact Hessian) with a QP solver chosen by name; runs in rounds"
    options = {
        "qpsol": Option(
            "qpoases", "str", f"the QP solver of each SQP iteration (CasADi conic plugin: {', '.join(QP_SOLVERS)})"
        ),
        "qpsol_options": Option({}, "table", "options of the QP solver, passed through (e.g. { max_iter = 2000 })"),
        "real_time_qpsol": Option(
            "",
            "str",
            "the QP solver of a real-time iteration (mpc.real_time), if not qpsol: e.g. qpsol = 'hpipm' solves the "
            "first plan to convergence and real_time_qpsol = 'daqp' each re-plan's one QP (qpsol_options stay "
            "qpsol's); empty: qpsol",
        ),
        "options": Option(
            {},
            "table",
            "sqpmethod options passed through (e.g. max_iter, tol_pr, tol_du, hessian_approximation); "
            "convexify_strategy defaults to 'regularize' (the UR5's Lagrangian Hessian is indefinite)",
        ),
        "print_level": Option(0, "int", "0: silent; 1 or more: sqpmethod's header and iterations", in_range(0, 12)),
        "rounds": Option(
            20,
            "int",
            "most solves of one problem: a round after which the hyperplanes moved is followed by another "
            "from its solution (1: a single sqpmethod run)",
            in_range(1, 1000),
        ),
        "round_tolerance": ROUND_TOLERANCE,
        "acceptable_round_tolerance": ACCEPTABLE_ROUND_TOLERANCE,
        "warm_duals": Option(
            True, "bool", "start every round after the first from the previous round's multipliers (saves iterations)"
        ),
    }

    def __init__(self, **config):
        super().__init__(**config)
        _check_qp_solver("qpsol", self.qpsol)
        if self.real_time_qpsol:
            _check_qp_solver("real_time_qpsol", self.real_time_qpsol)
        options = pass_through(self.config["options"])
        qp_options = {**_QUIET.get(self.qpsol, {}), "error_on_fail": False}
        for key, value in self.config["qpsol_options"].items():  # nested tables merge (osqp = { eps_abs = ... })
            if isinstance(value, dict) and isinstance(qp_options.get(key), dict):
                qp_options[key] = {**qp_options[key], **value}
            else:
                qp_options[key] = value
        self.qp_options = qp_options
        self.casadi_options = {
            "qpsol": self.qpsol,
            "qpsol_options": qp_options,
            "convexify_strategy": "regularize",
            "print_header": self.print_level > 0,
            "print_iteration": self.print_level > 0,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
            "calc_lam_p": False,
            **options,
        }

    #: whether its iterations run the NLP's iteration hooks (the real-time variant's leave them to the planner)
    calls_back = True

    def build(self, nlp: NLP) -> SqpSolver:
        return SqpSolver(nlp, self)

    def warm_started(self) -> Sqpmethod:
        """sqpmethod takes multipliers as they are: itself."""
        return self

    def real_time(self) -> Sqpmethod:
        """One SQP iteration (one QP) per solve, in one round, without the iteration callback: the hyperplanes
        move after it, for the next, when the planner runs the hooks (the preparation; see NLPSolver.real_time)."""
        one_iteration = {**self.config, "rounds": 1, "options": {**self.config["options"], "max_iter": 1}}
        if self.real_time_qpsol and self.real_time_qpsol != self.qpsol:  # qpsol_options are another solver's
            one_iteration.update(qpsol=self.real_time_qpsol, qpsol_options={})
        variant = Sqpmethod(**one_iteration)
        variant.calls_back = False
        return variant


class SqpSolver(NlpsolSolver):
    """One ``sqpmethod`` for one NLP structure, solved in rounds."""

    reasons = {
        "Maximum_Iterations_Exceeded": "hit max_iter before convergence",
        "Search_Direction_Becomes_Too_Small": "the SQP step became too small before convergence",
        "Maximum_Rounds_Exceeded": "the hyperplanes still moved after the last round",
    }

    def __init__(self, nlp: NLP, plugin: Sqpmethod):
        super().__init__(
            nlp,
            "sqpmethod",
            plugin.casadi_options,
            callback=plugin.calls_back,
            rounds=plugin.rounds,
            round_tolerance=plugin.round_tolerance,
            acceptable_round_tolerance=plugin.acceptable_round_tolerance,
            warm_duals=plugin.warm_duals,
            option_tables={"solver.options": plugin.config["options"], "solver.qpsol_options": plugin.qp_options},
            setup_key=(
                "solver.qpsol",
                "another QP solver, one that takes this NLP's structure "
                f"({', '.join(s for s in QP_SOLVERS if s != plugin.qpsol)}; qpoases takes any)",
            ),
        )


@hookimpl
def sephyr_register_nlp_solvers(register):
    register.add(Sqpmethod)
