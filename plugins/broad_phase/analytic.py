"""The ``analytic`` broad phase: exact numpy distances, all pairs in one call."""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.shapes import Primitives
from sephyr.shapes.closest import HULL, hull_pairs
from sephyr.shapes.distance import PolygonEdges, pairwise, pairwise_of


class AnalyticBroadPhase(BroadPhaseBackend):
    name = "analytic"
    summary = (
        "exact vectorised distances: any convex 2D primitives; 3D spheres/capsules vs spheres/capsules/boxes; "
        "hulls of vertex sets (swept rotating bodies) vs anything"
    )
    tolerance = 1e-9  # agreement with the exact distance (metres), for tests and comparisons
    options = {}

    def __init__(self):
        super().__init__()
        self._obstacles: Primitives | None = None
        self._edges: PolygonEdges | None = None

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        if HULL in robot.cores:
            return self.distances_of_every_pair(robot, obstacles)  # distances_of takes hulls pair by pair
        return pairwise(robot, obstacles, self._polygon_edges(robot, obstacles))

    def distances_of(self, robot: Primitives, obstacles: Primitives, pairs) -> np.ndarray:
        if HULL in robot.cores:
            return hull_pairs(robot, obstacles, pairs)
        if obstacles is not self._obstacles and len(pairs[0]) < obstacles.n:
            return pairwise_of(robot, obstacles, pairs)  # a set met once (a re-plan's): its pairs' edges only
        return pairwise_of(robot, obstacles, pairs, self._polygon_edges(robot, obstacles))

    def _polygon_edges(self, robot: Primitives, obstacles: Primitives) -> PolygonEdges | None:
        if (
            robot.dim == 2 and obstacles.n and obstacles is not self._obstacles
        ):  # a new obstacle set (identity, never id())
            self._obstacles, self._edges = obstacles, PolygonEdges(obstacles)
        return self._edges if obstacles is self._obstacles else None


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(AnalyticBroadPhase)
