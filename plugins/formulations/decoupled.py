"""The decoupled formulation (paper Section V): hyperplanes are parameters.

The NLP keeps only ``w·p_r(x_k) + w_b ≥ D`` per slot (a sample, or in swept
mode an interval, constrained at both ends, with the chord margin of a body
that turns: :class:`~sephyr.slots.HullSlots`), robot vertex and obstacle
primitive.  ``w`` and ``w_b`` are one live parameter vector, read
through a single zero-derivative callback, and are updated between solver
iterations by the :class:`~sephyr.engine.HyperplaneEngine`.
"""

from __future__ import annotations

import numpy as np
from sephyr.engine import HyperplaneEngine
from sephyr.errors import PluginError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Formulation
from sephyr.ocp import OCP
from sephyr.options import Option, non_negative
from sephyr.plane_budget import PlaneBudget, plane_budget_value
from sephyr.slots import BETWEEN_SAMPLES, plane_rows, slots_for


class Decoupled(Formulation):
    name = "decoupled"
    summary = "hyperplanes as NLP parameters, updated between iterations (LS-SVM / QP-SVM, filters)"
    options = {
        "initial_backend": Option(
            "auto",
            "str",
            "classifier for the initial hyperplanes along the initial guess (penetrating pairs fall back to "
            "in_collision): 'auto' is in_collision when the guess collides and the hyperplanes are sample-wise (the "
            "paper), else collision_free (swept: an LS-SVM plane of a separated interval need not separate it, and "
            "a far pair keeps its initial plane)",
            choices=("auto", "in_collision", "collision_free"),
        ),
        "update": Option(
            True,
            "bool",
            "update the hyperplanes between iterations (false: keep the initial ones, an ablation baseline)",
        ),
        "between_samples": BETWEEN_SAMPLES,
        "plane_budget": Option(
            "all",
            "any",
            "plane rows per robot primitive and slot: 'all' (one per obstacle, the paper) or a number B; the rows "
            "go to the B obstacles whose planes bind most and the NLP's size no longer grows with the obstacles "
            "(sephyr.plane_budget; B at least the obstacle count means all)",
            plane_budget_value,
        ),
        "budget_overflow": Option(
            "grow",
            "str",
            "when a solve with a plane_budget fails after more obstacles of one (slot, robot primitive) came within "
            "the filters' reach than it has rows: 'grow' solves it once more from the same start with as many rows "
            "as came within reach at once (a second planner, built on first use; the result's finish says so), "
            "'report' only counts them (hyperplanes.budget_overflows)",
            choices=("grow", "report"),
        ),
        "budget_fallback": Option(
            False,
            "bool",
            "when a solve with a plane_budget fails, for whatever reason, and after budget_overflow's retry and "
            "swept hyperplanes where those apply: solve it once more from the same start with every row, the "
            "every-row solve itself; the budget then never solves fewer scenes than every row does, at the price "
            "of one more solve after each failure",
        ),
        "zonotope_smoothing": Option(
            3e-3,
            "float",
            "ε (m) of the one row per plane that a zonotope robot primitive (Robot.zonotopes, e.g. a rectangle "
            "footprint) keeps in place of a row per vertex: w·c − Σ sqrt((w·g)² + ε²) + b ≥ D, which keeps every "
            "vertex clear and up to ε per generator more; 0: a row per vertex (docs/between_samples.md)",
            non_negative,
        ),
        "frozen_finish": Option(
            False,
            "bool",
            "when Ipopt ends in Error_In_Step_Computation, Restoration_Failed, Infeasible_Problem_Detected or the "
            "iteration limit after the hyperplanes moved, solve once more from its last iterate with them frozen "
            "(both statuses are reported; off by default: it rescued 1 of 57 failures in docs/clutter.md)",
        ),
    }

    #: the solver statuses after which a frozen finish is tried (Ipopt's; other solvers' never match)
    FINISH_AFTER = (
        "Error_In_Step_Computation",
        "Restoration_Failed",
        "Infeasible_Problem_Detected",
        "Maximum_Iterations_Exceeded",
    )

    def wants_frozen_finish(self, out, engine: HyperplaneEngine) -> bool:
        return self.frozen_finish and self.update and engine.stats.n_updates > 0 and out.status in self.FINISH_AFTER

    def retry_options(self, engine: HyperplaneEngine) -> dict | None:
        stats = engine.stats
        if self.budget_overflow != "grow" or stats.budget is None or stats.budget_overflows == 0:
            return None
        rows = stats.budget_most_within_reach  # more than the budget: it overflowed
        # once: the second solve only reports its own overflows
        return {"plane_budget": rows if rows < engine.shape[2] else "all", "budget_overflow": "report"}

    def fallback_options(self, engine: HyperplaneEngine) -> dict | None:
        if not self.budget_fallback or engine.stats.budget is None:
            return None
        return {"plane_budget": "all"}  # the NLP without a budget, whose planner has nothing to fall back to

    def slots(self, robot, scene):
        return slots_for(self.between_samples, robot, scene)

    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        nlp = ocp.nlp
        K, Nr, No = engine.shape
        d = engine.layout.dim
        budget = (
            None
            if No == 0 or self.plane_budget == "all" or self.plane_budget >= No
            else PlaneBudget(engine, self.plane_budget)
        )
        ocp.on_load(lambda scene: self._initialise(ocp, engine, budget))
        if No == 0:
            return
        columns = No if budget is None else budget.per_primitive
        values = engine.values if budget is None else budget.values
        planes = nlp.live_parameter("hyperplanes", K * Nr * columns * (d + 1), values)
        vertices = [ocp.symbolic_vertices(k) for k in range(ocp.n_samples)]  # each (Nr * v, d)
        zonotopes = [ocp.symbolic_zonotopes(k) for k in range(ocp.n_samples)] if self.zonotope_smoothing else None
        if zonotopes is not None and zonotopes[0] is None:
            zonotopes = None  # the robot declares none
        if zonotopes is not None:
            _check_zonotopes(ocp)
        rows = plane_rows(
            engine, vertices, planes, engine.slots.margins(ocp), columns, zonotopes, self.zonotope_smoothing
        )
        nlp.constraint("collision", rows, 0.0, np.inf)
        if self.update:
            vertices_at = ocp.vertex_evaluator()
            nlp.on_iteration(lambda z: _update(engine, budget, vertices_at(z)))  # the engine maps samples to slots

    def _initialise(self, ocp: OCP, engine: HyperplaneEngine, budget: PlaneBudget | None) -> None:
        """Hyperplanes along the initial guess of this solve (a warm start's own, when it brings them)."""
        vertices0 = ocp.initial_vertices()
        if ocp.guess is not None and ocp.guess.normals is not None:
            engine.seed(vertices0, ocp.guess.normals)
        else:
            engine.initialise(vertices0, self._initial(engine, vertices0))
        if budget is not None:
            engine.stats.budget = budget.per_primitive  # a new scene resets the engine's statistics
            budget.reset()  # and the rows: none is held over from the last scene
            budget.assign(vertices0)

    def _initial(self, engine: HyperplaneEngine, vertices0: np.ndarray):
        if self.initial_backend == "in_collision":
            return engine.in_collision
        if self.initial_backend == "collision_free":
            return engine.collision_free
        return engine.paper_initial(vertices0)


def _check_zonotopes(ocp: OCP) -> None:
    """Refuse a robot whose zonotopes (Robot.zonotopes) are not its vertices, at a few states: a row for a zonotope
    that is not the primitive would not keep the primitive clear (the certificate would still catch it)."""
    states = np.random.default_rng(0).uniform(-3.0, 3.0, (ocp.robot.nx, 8))
    j, gap = ocp.zonotope_mismatch(states)
    scale = max(1.0, float(np.abs(ocp.sample_vertices(states)).max()))
    if gap > 1e-9 * scale:
        raise PluginError(
            f"robot {ocp.robot.name!r}: Robot.zonotopes of primitive {j} is not its vertices (a vertex or a zonotope "
            f"corner {gap:.3g} m from the other set); its centre ± generators must be exactly the vertices, in any "
            "order, or return None for it"
        )


def _update(engine: HyperplaneEngine, budget: PlaneBudget | None, sample_vertices: np.ndarray) -> None:
    engine.update(sample_vertices)
    if budget is not None:
        budget.assign(sample_vertices)


@hookimpl
def sephyr_register_formulations(register):
    register.add(Decoupled)
