"""The coupled formulation (Mercy et al. 2017; paper Eq. 2): hyperplanes are NLP variables.

For every slot k (a sample, or in swept mode an interval whose robot
vertices at both ends are constrained) and robot/obstacle primitive pair s:
variables ``w_s``, ``b_s`` with ``w_s·p_r + b_s ≥ D_r`` for every robot vertex,
``w_s·v + b_s ≤ −D_o`` for every obstacle vertex (for a body that turns, in
swept mode, ``D_r`` grows by its chord margin: :class:`~sephyr.slots.HullSlots`) and ``‖w_s‖² = 1``
(``norm = "equality"``) or ``≤ 1`` (``norm = "ball"``, a convex relaxation
that stays safe: a shorter normal only enlarges the implied clearance).
The hyperplanes start from the LS-SVM (normalised, offset at the obstacle's
support) along the initial guess; nothing is updated during the solve.

``plane_budget = B`` keeps B hyperplanes per slot and robot primitive instead
of one per obstacle, so that the NLP's size stops growing with the map: each
is assigned, when a scene is loaded, to one of the B obstacles nearest the
initial guess there (least slack of the initial planes, which never exceeds
the distance: :class:`sephyr.plane_budget.PlaneBudget`'s first assignment),
and holds that obstacle's vertices as parameters.  The assignment is fixed
for the solve (the planes are variables: a plane cannot change its obstacle
under the solver), so an obstacle without a plane is unconstrained; the
certificate, over every obstacle, judges the plan as always.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.engine import HyperplaneEngine
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Formulation
from sephyr.ocp import OCP
from sephyr.options import Option, non_negative
from sephyr.plane_budget import PlaneBudget, plane_budget_value
from sephyr.slots import BETWEEN_SAMPLES, row_margin, slots_for


class Coupled(Formulation):
    name = "coupled"
    summary = "hyperplanes as NLP decision variables with bilinear separation constraints (the paper's baseline)"
    counts_initialisation = True  # n_ls/n_qp of a coupled solve are its initialisation
    options = {
        "norm": Option(
            "equality",
            "str",
            "normalisation of every normal: ‖w‖² = 1 or the convex ‖w‖² ≤ 1",
            choices=("equality", "ball"),
        ),
        "initial_backend": Option(
            "in_collision",
            "str",
            "classifier for the initial hyperplanes along the initial guess",
            choices=("in_collision", "collision_free"),
        ),
        "between_samples": BETWEEN_SAMPLES,
        "plane_budget": Option(
            "all",
            "any",
            "hyperplanes per robot primitive and slot: 'all' (one per obstacle, the paper) or a number B, each "
            "for one of the B obstacles nearest the initial guess there, fixed for a solve (the others are "
            "unconstrained; the certificate checks every obstacle); B at least the obstacle count means all",
            plane_budget_value,
        ),
        "budget_resolves": Option(
            2,
            "int",
            "with a plane budget: solves again from the plan, at most this many times, while an obstacle without a "
            "plane is within the filters' reach of it and nearer than one with a plane (the planes then go to the "
            "obstacles nearest the plan)",
            non_negative,
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        self._budget: PlaneBudget | None = None  # this planner's assignment, when plane_budget is a number
        self._vertices_at = None  # x -> robot vertices at every sample, for the reassignment
        self._resolves = 0  # solves again of this scene so far

    def slots(self, robot, scene):
        return slots_for(self.between_samples, robot, scene)

    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        nlp = ocp.nlp
        K, Nr, No = engine.shape
        if No == 0:
            return
        d = engine.layout.dim
        layout, obstacles = engine.layout, engine.obstacles
        if self.plane_budget != "all" and self.plane_budget < No:
            self._budget = PlaneBudget(engine, self.plane_budget)
        columns = No if self._budget is None else self._budget.per_primitive
        n_pairs = K * Nr * columns
        W = nlp.variable("W", d, n_pairs)
        B = nlp.variable("B", 1, n_pairs)
        # obstacles are parameters, so one NLP serves every scene of this structure; moving ones have their
        # points per slot (at the sample's time, or in swept mode at both ends of the interval); with a budget,
        # each plane holds the points of the obstacle it was assigned
        points = self._obstacle_points(ocp, engine)  # (1 or slots, No, v, d)
        n_sets, _, vo, _ = points.shape
        if self._budget is None:
            point_mask = np.tile(obstacles.mask, (1, vo // obstacles.mask.shape[1]))
            obstacle_vertices = nlp.parameter("obstacle_vertices", n_sets * No * vo * d)  # (set, l, v, coordinate)
            obstacle_inflation = nlp.parameter("obstacle_inflation", No)
        else:  # every point of the assigned obstacle: a padding point repeats a real one, its row a real row
            pair_vertices = nlp.parameter("pair_obstacle_vertices", n_pairs * vo * d)  # (pair, v, coordinate)
            pair_inflation = nlp.parameter("pair_obstacle_inflation", n_pairs)
        robot_rows, obstacle_rows = [], []
        sample_mask = ocp.robot.primitive_layout().mask
        v_per = sample_mask.shape[-1]
        vertices = [ocp.symbolic_vertices(k) for k in range(ocp.n_samples)]  # each (Nr * v, d)
        margins = engine.slots.margins(ocp)
        for slot in range(K):
            ends = [vertices[k] for k in engine.slots.samples(slot)]
            for j in range(Nr):
                clearance = float(layout.inflation[j]) + row_margin(margins, slot, j)
                for l in range(columns):
                    pair = (slot * Nr + j) * columns + l
                    w, b = W[:, pair], B[0, pair]
                    for V in ends:
                        for v in np.nonzero(sample_mask[j])[0]:
                            robot_rows.append(ca.dot(V[j * v_per + v, :].T, w) + b - clearance)
                    if self._budget is not None:
                        for v in range(vo):
                            at = (pair * vo + v) * d
                            obstacle_rows.append(ca.dot(pair_vertices[at : at + d], w) + b + pair_inflation[pair])
                        continue
                    for v in np.nonzero(point_mask[l])[0]:
                        at = (((slot if n_sets > 1 else 0) * No + l) * vo + v) * d
                        obstacle_rows.append(ca.dot(obstacle_vertices[at : at + d], w) + b + obstacle_inflation[l])
        nlp.constraint("collision_robot", ca.vertcat(*robot_rows), 0.0, np.inf)
        nlp.constraint("collision_obstacle", ca.vertcat(*obstacle_rows), -np.inf, 0.0)
        norms = ca.sum1(W * W).T
        nlp.constraint("hyperplane_norm", norms, -np.inf if self.norm == "ball" else 1.0, 1.0)
        if self._budget is not None:
            self._vertices_at = ocp.vertex_evaluator()
        ocp.on_load(lambda scene: self._load(ocp, engine))

    def reassigns(self, ocp: OCP, engine: HyperplaneEngine, x: np.ndarray) -> bool:
        """With a plane budget: when an obstacle without a plane at some slot is within the filters' reach of the
        plan ``x`` and nearer than one with a plane there, hand the slot's planes to the obstacles nearest ``x``
        (a plane kept keeps its value at ``x``; a new one starts from the closest points at ``x``) and solve again
        from ``x``, at most ``budget_resolves`` times a scene."""
        budget = self._budget
        if budget is None or self._resolves >= self.budget_resolves:
            return False
        vertices = self._vertices_at(x)
        distances = engine.distances(vertices)  # (K, Nr, No): exact within the filters' reach
        reach = max(engine.filters.broad_phase_ls, engine.filters.broad_phase_qp)
        held = np.zeros(distances.shape, dtype=bool)
        np.put_along_axis(held, budget.assigned, True, axis=2)
        farthest_held = np.take_along_axis(distances, budget.assigned, axis=2).max(axis=2, keepdims=True)
        if not np.any(~held & (distances <= reach) & (distances < farthest_held)):
            return False
        nearest = np.argpartition(distances, budget.per_primitive - 1, axis=2)[:, :, : budget.per_primitive]
        shape = budget.assigned.shape
        nlp = ocp.nlp
        w_x = nlp.value(x, "W").reshape(shape + (-1,))
        b_x = nlp.value(x, "B").reshape(shape)
        same = nearest[..., :, None] == budget.assigned[..., None, :]  # (K, Nr, B new, B old)
        kept, old = same.any(axis=-1), same.argmax(axis=-1)
        engine.initialise(vertices, engine.collision_free)  # planes for the newcomers
        k, j = _slot_rows(shape)
        w = np.where(kept[..., None], w_x[k, j, old], engine.w[k, j, nearest])
        offset = np.where(kept, b_x[k, j, old], engine.offset[k, j, nearest])
        engine.stats.budget_reassigned += int((~kept).sum())
        budget.assigned = nearest
        self._resolves += 1
        nlp.set_initial_vector(x)
        self._hold(ocp, engine, nearest, self._obstacle_points(ocp, engine))
        nlp.set_initial("W", w.reshape(offset.size, -1).T)
        nlp.set_initial("B", offset.reshape(1, offset.size))
        return True

    @staticmethod
    def _hold(ocp: OCP, engine: HyperplaneEngine, assigned: np.ndarray, points: np.ndarray) -> None:
        """The assigned obstacles' points (of :meth:`_obstacle_points`) and inflations, into the planes'
        parameters."""
        k, _ = _slot_rows(assigned.shape)
        sets = k if len(points) > 1 else np.zeros_like(k)
        ocp.nlp.set_parameter("pair_obstacle_vertices", points[sets, assigned].reshape(-1))
        ocp.nlp.set_parameter("pair_obstacle_inflation", engine.obstacles.inflation[assigned].reshape(-1))

    @staticmethod
    def _obstacle_points(ocp: OCP, engine: HyperplaneEngine) -> np.ndarray:
        """The obstacle points the constraints hold: static (1, No, v, d), moving one set per slot."""
        if not engine.moving:
            return engine.obstacles.vertices[None]
        return engine.slots.obstacle_points(ocp.scene, ocp.horizon_sample_times())

    def final_normals(self, ocp: OCP, engine: HyperplaneEngine, x: np.ndarray) -> np.ndarray:
        """The solution's hyperplane variables W, as (slots, Nr, No, d)."""
        if engine.offset.size == 0:
            return engine.w.copy()
        if self._budget is None:
            return ocp.nlp.value(x, "W").reshape(engine.w.shape)  # W is (d, pairs) column-major: pair-major rows
        normals = engine.w.copy()  # the pairs without a plane keep their initial ones
        assigned = self._budget.assigned
        k, j = _slot_rows(assigned.shape)
        normals[k, j, assigned] = ocp.nlp.value(x, "W").reshape(assigned.shape + (-1,))
        return normals

    def check_motion(self, ocp: OCP, engine: HyperplaneEngine, scene, sample_times: np.ndarray) -> None:
        """The NLP holds each slot's obstacle points as parameters, as many as it was built with: a scene whose
        obstacles bend inside more intervals' worth of points (swept hull slots) is refused, naming the way out."""
        if engine.moving and engine.obstacles.n:
            self._check_held(ocp, engine.slots.obstacle_points(scene, sample_times))  # the slots refuse the rest

    @staticmethod
    def _check_held(ocp: OCP, points: np.ndarray) -> None:
        blocks = ocp.nlp.parameter_blocks
        if "obstacle_vertices" in blocks:
            built, needed = blocks["obstacle_vertices"].size, points.size
        else:  # a budget's planes hold one obstacle's points each
            pairs = blocks["pair_obstacle_inflation"].size
            built, needed = blocks["pair_obstacle_vertices"].size, pairs * points.shape[2] * points.shape[3]
        if needed != built:
            per_slot, held = points.shape[2], built * points.shape[2] // needed
            raise ConfigError(
                "scenario.obstacles",
                f"the obstacles' waypoints inside the intervals need {per_slot} points per obstacle and interval, "
                f"where this NLP was built with {held}",
                accepted="waypoints that fall inside the intervals alike (or on the grid) for every solve, the "
                "decoupled formulation (which takes any), or formulation.between_samples = 'samples'",
            )

    def _load(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        """This solve's obstacles, and its initial hyperplanes along the initial guess."""
        nlp, obstacles = ocp.nlp, engine.obstacles
        points = self._obstacle_points(ocp, engine)
        if engine.moving and obstacles.n:
            self._check_held(ocp, points)
        vertices0 = ocp.initial_vertices()
        if ocp.guess is not None and ocp.guess.normals is not None:  # a warm start's hyperplanes
            engine.seed(vertices0, ocp.guess.normals)
        else:
            engine.initialise(
                vertices0, engine.in_collision if self.initial_backend == "in_collision" else engine.collision_free
            )
        w, offset = engine.w, engine.offset
        if self._budget is None:
            nlp.set_parameter("obstacle_vertices", points.reshape(-1))
            nlp.set_parameter("obstacle_inflation", obstacles.inflation)
        else:
            budget = self._budget
            engine.stats.budget = budget.per_primitive  # a new scene resets the engine's statistics
            budget.reset()  # none of the last scene's assignment is held over
            budget.assign(vertices0)  # the first assignment: the obstacles of least slack at the guess
            self._resolves = 0
            assigned = budget.assigned  # (K, Nr, B)
            self._hold(ocp, engine, assigned, points)
            k, j = _slot_rows(assigned.shape)
            w, offset = w[k, j, assigned], offset[k, j, assigned]
        n_pairs = offset.size
        nlp.set_initial("W", w.reshape(n_pairs, -1).T)
        nlp.set_initial("B", offset.reshape(1, n_pairs))


def _slot_rows(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Index grids (K, 1, 1) and (1, Nr, 1) that pick, with an assignment (K, Nr, B), each plane's pair."""
    k, j = np.indices(shape[:2], sparse=True)
    return k[..., None], j[..., None]


@hookimpl
def sephyr_register_formulations(register):
    register.add(Coupled)
