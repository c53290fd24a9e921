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
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.engine import HyperplaneEngine
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Formulation
from sephyr.ocp import OCP
from sephyr.options import Option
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
    }

    def slots(self, robot, scene):
        return slots_for(self.between_samples, robot, scene)

    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        nlp = ocp.nlp
        K, Nr, No = engine.shape
        if No == 0:
            return
        d = engine.layout.dim
        layout, obstacles = engine.layout, engine.obstacles
        n_pairs = K * Nr * No
        W = nlp.variable("W", d, n_pairs)
        B = nlp.variable("B", 1, n_pairs)
        # obstacles are parameters, so one NLP serves every scene of this structure; moving ones have their
        # points per slot (at the sample's time, or in swept mode at both ends of the interval)
        points = self._obstacle_points(ocp, engine)  # (1 or slots, No, v, d)
        n_sets, _, vo, _ = points.shape
        point_mask = np.tile(obstacles.mask, (1, vo // obstacles.mask.shape[1]))
        obstacle_vertices = nlp.parameter("obstacle_vertices", n_sets * No * vo * d)  # (set, l, v, coordinate)
        obstacle_inflation = nlp.parameter("obstacle_inflation", No)
        robot_rows, obstacle_rows = [], []
        sample_mask = ocp.robot.primitive_layout().mask
        v_per = sample_mask.shape[-1]
        vertices = [ocp.symbolic_vertices(k) for k in range(ocp.n_samples)]  # each (Nr * v, d)
        margins = engine.slots.margins(ocp)
        for slot in range(K):
            ends = [vertices[k] for k in engine.slots.samples(slot)]
            for j in range(Nr):
                clearance = float(layout.inflation[j]) + row_margin(margins, slot, j)
                for l in range(No):
                    pair = (slot * Nr + j) * No + l
                    w, b = W[:, pair], B[0, pair]
                    for V in ends:
                        for v in np.nonzero(sample_mask[j])[0]:
                            robot_rows.append(ca.dot(V[j * v_per + v, :].T, w) + b - clearance)
                    for v in np.nonzero(point_mask[l])[0]:
                        at = (((slot if n_sets > 1 else 0) * No + l) * vo + v) * d
                        obstacle_rows.append(ca.dot(obstacle_vertices[at : at + d], w) + b + obstacle_inflation[l])
        nlp.constraint("collision_robot", ca.vertcat(*robot_rows), 0.0, np.inf)
        nlp.constraint("collision_obstacle", ca.vertcat(*obstacle_rows), -np.inf, 0.0)
        norms = ca.sum1(W * W).T
        nlp.constraint("hyperplane_norm", norms, -np.inf if self.norm == "ball" else 1.0, 1.0)
        ocp.on_load(lambda scene: self._load(ocp, engine))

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
        return ocp.nlp.value(x, "W").reshape(engine.w.shape)  # W is (d, pairs) column-major: pair-major rows

    def check_motion(self, ocp: OCP, engine: HyperplaneEngine, scene, sample_times: np.ndarray) -> None:
        """The NLP holds each slot's obstacle points as parameters, as many as it was built with: a scene whose
        obstacles bend inside more intervals' worth of points (swept hull slots) is refused, naming the way out."""
        if engine.moving and engine.obstacles.n:
            self._check_held(ocp, engine.slots.obstacle_points(scene, sample_times))  # the slots refuse the rest

    @staticmethod
    def _check_held(ocp: OCP, points: np.ndarray) -> None:
        built = ocp.nlp.parameter_blocks["obstacle_vertices"].size
        if points.size != built:
            per_slot, held = points.shape[2], built // (points.shape[0] * points.shape[1] * points.shape[3])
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
        nlp.set_parameter("obstacle_vertices", points.reshape(-1))
        nlp.set_parameter("obstacle_inflation", obstacles.inflation)
        if ocp.guess is not None and ocp.guess.normals is not None:  # a warm start's hyperplanes
            engine.seed(ocp.initial_vertices(), ocp.guess.normals)
        else:
            engine.initialise(
                ocp.initial_vertices(),
                engine.in_collision if self.initial_backend == "in_collision" else engine.collision_free,
            )
        n_pairs = engine.offset.size
        nlp.set_initial("W", engine.w.reshape(n_pairs, -1).T)
        nlp.set_initial("B", engine.offset.reshape(1, n_pairs))


@hookimpl
def sephyr_register_formulations(register):
    register.add(Coupled)
