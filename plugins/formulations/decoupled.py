"""The decoupled formulation (paper Section V): hyperplanes are parameters.

The NLP keeps only ``w·p_r(x_k) + w_b ≥ D`` per sample, robot vertex and
obstacle primitive.  ``w`` and ``w_b`` are one live parameter vector, read
through a single zero-derivative callback, and are updated between solver
iterations by the :class:`~sephyr.hyperplanes.HyperplaneEngine`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.hyperplanes import HyperplaneEngine
from sephyr.interfaces import Formulation
from sephyr.ocp import OCP
from sephyr.options import Option


class Decoupled(Formulation):
    name = "decoupled"
    summary = "hyperplanes as NLP parameters, updated between iterations (LS-SVM / QP-SVM, filters)"
    options = {
        "initial_backend": Option(
            "in_collision",
            "str",
            "classifier for the initial hyperplanes along the initial guess",
            choices=("in_collision", "collision_free", "auto"),
        ),
        "update": Option(
            True,
            "bool",
            "update the hyperplanes between iterations (false: keep the initial ones, an ablation baseline)",
        ),
    }

    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        nlp = ocp.nlp
        K, Nr, No = engine.shape
        d = engine.robot.dim
        layout = engine.robot
        ocp.on_load(lambda scene: self._initialise(ocp, engine))
        if No == 0:
            return
        p = nlp.live_parameter("hyperplanes", K * Nr * No * (d + 1), engine.values)
        W = p[: K * Nr * No * d]
        B = p[K * Nr * No * d :]
        rows = []
        for k in range(K):
            V = ocp.symbolic_vertices(k)  # (Nr * v, d)
            for j in range(Nr):
                for v in np.nonzero(layout.mask[j])[0]:
                    pv = V[j * layout.vertices.shape[-2] + v, :]
                    for l in range(No):
                        pair = (k * Nr + j) * No + l
                        rows.append(ca.dot(pv.T, W[pair * d : (pair + 1) * d]) + B[pair] - float(layout.inflation[j]))
        nlp.constraint("collision", ca.vertcat(*rows), 0.0, np.inf)
        if self.update:
            vertices_at = ocp.vertex_evaluator()
            nlp.on_iteration(lambda z: engine.update(vertices_at(z)))

    def _initialise(self, ocp: OCP, engine: HyperplaneEngine) -> None:
        """Hyperplanes along the initial guess of this solve."""
        vertices0 = ocp.initial_vertices()
        engine.initialise(vertices0, self._initial(engine, vertices0))

    def _initial(self, engine: HyperplaneEngine, vertices0: np.ndarray):
        if self.initial_backend == "in_collision":
            return engine.in_collision
        if self.initial_backend == "collision_free":
            return engine.collision_free
        return engine.in_collision if (engine.distances(vertices0) < 0).any() else engine.collision_free


@hookimpl
def sephyr_register_formulations(register):
    register.add(Decoupled)
