"""Fatrop: a structure-exploiting interior-point method for optimal control (in the CasADi wheel).

Fatrop factorises the KKT system stage by stage (a Riccati recursion) and
so needs the NLP ordered stage by stage: :class:`sephyr.stages.StagewiseView`
builds that order from the transcription's :class:`~sephyr.nlp.StageLayout`
(a free final time becomes a state with a copy per stage, the coupled
formulation's hyperplane variables become controls of their stage, carried
to the next as states where a swept plane constrains both).

Fatrop through CasADi never calls the iteration callback (measured: zero
calls on a solved OCP), so the hyperplanes cannot move between its
iterations.  sephyr then runs the decoupled method *between solves*
(:func:`sephyr.casadi_bridge.solve_in_rounds`): solve with the planes fixed,
update them once at the solution, solve again from there, until they stop
moving.  The coupled formulation needs no updates and solves in one round.
"""

from __future__ import annotations

import casadi as ca
from sephyr.casadi_bridge import ACCEPTABLE_ROUND_TOLERANCE, ROUND_TOLERANCE, NlpsolSolver, first_line, pass_through
from sephyr.errors import ConfigError, SolverError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import NLPSolver
from sephyr.nlp import NLP
from sephyr.options import Option, in_range
from sephyr.stages import StagewiseView


def check_options(options: dict) -> None:
    """Fatrop reads its options only when it solves: one tiny OCP solved with them, so a bad one fails here."""
    x0, u0, x1 = ca.SX.sym("x0"), ca.SX.sym("u0"), ca.SX.sym("x1")
    probe = ca.nlpsol(
        "sephyr_fatrop_probe",
        "fatrop",
        {"x": ca.vertcat(x0, u0, x1), "f": u0 * u0 + x1 * x1, "g": ca.vertcat(x1 - x0 - u0, x0 - 1)},
        {
            "structure_detection": "manual",
            "N": 1,
            "nx": [1, 1],
            "nu": [1, 0],
            "ng": [1, 0],
            "fatrop": {**options, "print_level": 0},
            "print_time": False,
            "error_on_fail": False,
        },
    )
    try:
        probe(x0=0, lbg=0, ubg=0)
    except RuntimeError as exc:
        raise ConfigError("options", f"Fatrop rejected them: {first_line(exc)}", accepted="Fatrop options") from None


class Fatrop(NLPSolver):
    name = "fatrop"
    summary = "Fatrop structure-exploiting interior point (CasADi nlpsol), fed stage by stage; decoupled: in rounds"
    options = {
        "options": Option(
            {},
            "table",
            "Fatrop options passed through (e.g. max_iter, tol, mu_init); sephyr's defaults tol = 1e-6, "
            "mu_init = 1e-3: with Fatrop's own (1e-8, 0.1) a round started from the previous round's solution "
            "failed after 41 iterations on the holonomic example, with these it converged in 9",
        ),
        "print_level": Option(0, "int", "Fatrop print_level (0 silent .. 10)", in_range(0, 10)),
        "rounds": Option(
            20,
            "int",
            "most solves of one decoupled problem: the hyperplanes are updated between solves (Fatrop cannot "
            "call back between iterations)",
            in_range(1, 1000),
        ),
        "round_tolerance": ROUND_TOLERANCE,
        "acceptable_round_tolerance": ACCEPTABLE_ROUND_TOLERANCE,
    }

    def __init__(self, **config):
        super().__init__(**config)
        options = pass_through(self.config["options"])
        self.fatrop_options = {"print_level": self.print_level, "tol": 1e-6, "mu_init": 1e-3, **options}
        check_options(self.fatrop_options)

    def build(self, nlp: NLP) -> FatropSolver:
        if nlp.stages is None:
            raise ConfigError(
                "solver.name",
                "fatrop needs a transcription that describes its stages (NLP.stages), and this one does not",
                accepted="a transcription with a StageLayout (multiple_shooting), or another solver",
            )
        try:
            view = StagewiseView(nlp, nlp.stages)
        except SolverError as exc:
            raise ConfigError(
                "solver.name",
                f"fatrop cannot take this NLP: {exc}",
                accepted="an NLP whose rows use one stage, or two adjacent ones (docs/solvers.md), or the solvers "
                "ipopt and sqpmethod",
            ) from None
        return FatropSolver(nlp, view, self)


class FatropSolver(NlpsolSolver):
    """One Fatrop ``nlpsol`` for one NLP structure (manual structure: the view's nx, nu, ng)."""

    reasons = {
        "Maximum_Iterations_Exceeded": "hit max_iter before convergence",
        "Maximum_Rounds_Exceeded": "the hyperplanes still moved after the last round",
    }

    def __init__(self, nlp: NLP, view: StagewiseView, plugin: Fatrop):
        self.max_iter = int(plugin.fatrop_options.get("max_iter", 1000))
        options = {
            "structure_detection": "manual",
            "N": view.layout.N,
            "nx": view.nx,
            "nu": view.nu,
            "ng": view.ng,
            "fatrop": plugin.fatrop_options,
            "print_time": False,
            "error_on_fail": False,
            "calc_lam_p": False,
        }
        super().__init__(
            nlp,
            "fatrop",
            options,
            view=view,
            callback=False,
            rounds=plugin.rounds,
            round_tolerance=plugin.round_tolerance,
            acceptable_round_tolerance=plugin.acceptable_round_tolerance,
        )

    def status_of(self, stats: dict) -> tuple[str, bool, int]:
        """CasADi reports Fatrop's outcome as a number; names for the two sephyr can tell apart."""
        iterations = int(stats.get("iter_count", 0))
        if stats.get("success", False):
            return "Solve_Succeeded", True, iterations
        if iterations >= self.max_iter:
            return "Maximum_Iterations_Exceeded", False, iterations
        return f"Fatrop_Failed_flag_{stats.get('fatrop', {}).get('return_flag', '?')}", False, iterations


@hookimpl
def sephyr_register_nlp_solvers(register):
    register.add(Fatrop)
