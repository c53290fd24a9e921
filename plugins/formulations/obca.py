"""OBCA (Zhang, Liniger, Borrelli, "Optimization-Based Collision Avoidance", IEEE TCST 2020): the dual of the
distance between a robot primitive and a polytopic obstacle, its multipliers NLP variables.

An obstacle is ``{y : A y ≤ b}`` (its facets: :func:`~sephyr.shapes.facets.halfspaces`).  For any robot point
set P and D ≥ 0, ``dist(hull P, obstacle) ≥ D`` exactly when some ``λ ≥ 0`` has ``‖Aᵀλ‖ ≤ 1`` (equivalently
``= 1``: scaling such a λ up keeps its rows) and ``(A p − b)ᵀλ ≥ D`` for every p in P: by LP duality
``max_{y ∈ obstacle} aᵀy = min {bᵀλ : Aᵀλ = a, λ ≥ 0}``, so ``a = Aᵀλ`` is a separating
direction and ``bᵀλ`` bounds the obstacle's support along it.  OBCA writes the robot as ``{y : G y ≤ g}``
moved by ``R(x), t(x)`` with a second multiplier μ (``−gᵀμ + (A t − b)ᵀλ ≥ D``, ``Gᵀμ + RᵀAᵀλ = 0``); a sephyr
robot gives its primitives as posed vertices, whose support is their minimum, so μ is eliminated and each
robot vertex keeps one row.  D is the pair's inflations plus ``certify.margin`` (OBCA's minimum-distance
version, d_min).  As in the coupled formulation, a slot is a sample or, in swept mode, an interval whose
robot vertices at both ends share one λ (the hull of both poses kept clear, grown by a turning body's chord
margin), so the plans are proved between samples in the same way.  The multipliers start from the
hyperplanes the engine classifies along the initial guess (non-negative least squares on the facet normals).
Obstacles are NLP parameters (one NLP serves every scene of its structure); they stand still, in 2D.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.engine import HyperplaneEngine
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Formulation
from sephyr.ocp import OCP
from sephyr.shapes.facets import halfspaces
from sephyr.slots import BETWEEN_SAMPLES, row_margin, slots_for


class OBCA(Formulation):
    name = "obca"
    summary = "OBCA: the dual of the robot-obstacle distance, its multipliers NLP variables (Zhang et al. 2020)"
    counts_initialisation = True  # n_ls/n_qp of a solve are its initialisation, as the coupled formulation's
    options = {"between_samples": BETWEEN_SAMPLES}

    def slots(self, robot, scene):
        if scene.dim != 2:
            raise ConfigError(
                "formulation.name", f"'obca' got a {scene.dim}D scene", accepted="2D scenes, or 'coupled'/'decoupled'"
            )
        if scene.moving:
            raise ConfigError(
                "formulation.name",
                "'obca' got moving obstacles: its facets are parameters of obstacles that stand still",
                accepted="still obstacles, or 'coupled'/'decoupled' among moving ones",
            )
        return slots_for(self.between_samples, robot, scene)

    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        nlp = ocp.nlp
        K, Nr, No = engine.shape
        if No == 0:
            return
        A0, _ = halfspaces(engine.obstacles)
        F = A0.shape[1]
        n_pairs = K * Nr * No
        multipliers = nlp.variable("Lambda", F, n_pairs, lb=0.0)
        normals = nlp.parameter("obstacle_normals", No * F * 2)  # (l, f, coordinate)
        offsets = nlp.parameter("obstacle_offsets", No * F)
        inflation = nlp.parameter("obstacle_inflation", No)
        layout = engine.layout
        sample_mask = ocp.robot.primitive_layout().mask
        v_per = sample_mask.shape[-1]
        vertices = [ocp.symbolic_vertices(k) for k in range(ocp.n_samples)]
        margins = engine.slots.margins(ocp)
        A = [ca.reshape(normals[l * F * 2 : (l + 1) * F * 2], 2, F).T for l in range(No)]  # each (F, 2)
        b = [offsets[l * F : (l + 1) * F] for l in range(No)]
        rows, norms = [], []
        for slot in range(K):
            ends = [vertices[k] for k in engine.slots.samples(slot)]
            for j in range(Nr):
                clearance = float(layout.inflation[j]) + row_margin(margins, slot, j)
                for l in range(No):
                    lam = multipliers[:, (slot * Nr + j) * No + l]
                    direction = ca.mtimes(A[l].T, lam)  # a = Aᵀλ, (2, 1)
                    support = ca.dot(b[l], lam)
                    for V in ends:
                        for v in np.nonzero(sample_mask[j])[0]:
                            rows.append(ca.dot(V[j * v_per + v, :].T, direction) - support - clearance - inflation[l])
                    norms.append(ca.sumsqr(direction))
        nlp.constraint("collision_dual", ca.vertcat(*rows), 0.0, np.inf)
        # ‖Aᵀλ‖ = 1 rather than OBCA's ≤ 1: the same set of motions (D ≥ 0, so a λ that keeps the rows scaled up
        # to the sphere still keeps them), and the row's multiplier gives the far pairs' λ the curvature they lack:
        # with ≤ 1 Ipopt stalled at its iteration limit on the parking scenes (1 039 iterations against 68)
        nlp.constraint("dual_norm", ca.vertcat(*norms), 1.0, 1.0)
        ocp.on_load(lambda scene: self._load(ocp, engine))

    def final_normals(self, ocp: OCP, engine: HyperplaneEngine, x: np.ndarray) -> np.ndarray:
        """The separating directions ``Aᵀλ`` of the solution, (slots, Nr, No, d)."""
        if engine.offset.size == 0:
            return engine.w.copy()
        A, _ = halfspaces(engine.obstacles)
        K, Nr, No = engine.shape
        lam = ocp.nlp.value(x, "Lambda").reshape(K, Nr, No, A.shape[1])
        return np.einsum("lfd,kjlf->kjld", A, lam)

    def _load(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        """This solve's facets, and multipliers that reproduce the hyperplanes along the initial guess."""
        nlp, obstacles = ocp.nlp, engine.obstacles
        A, b = halfspaces(obstacles)
        nlp.set_parameter("obstacle_normals", A.reshape(-1))
        nlp.set_parameter("obstacle_offsets", b.reshape(-1))
        nlp.set_parameter("obstacle_inflation", obstacles.inflation)
        if ocp.guess is not None and ocp.guess.normals is not None:  # a warm start's directions
            engine.seed(ocp.initial_vertices(), ocp.guess.normals)
        else:
            engine.initialise(ocp.initial_vertices(), engine.in_collision)
        # imported here: registering the plugins imports this module, and scipy.optimize took 0.7 s of every
        # sephyr command's start (a third of a study's overhead beyond its solves)
        from scipy.optimize import nnls

        K, Nr, No, _ = engine.w.shape
        lam = np.zeros((K, Nr, No, A.shape[1]))
        for k, j, l in np.ndindex(K, Nr, No):
            x, _ = nnls(A[l].T, engine.w[k, j, l])
            size = np.linalg.norm(A[l].T @ x)
            lam[k, j, l] = x / size if size > 0 else x  # on the unit sphere the norm row keeps
        nlp.set_initial("Lambda", lam.reshape(-1, A.shape[1]).T)


@hookimpl
def sephyr_register_formulations(register):
    register.add(OBCA)
