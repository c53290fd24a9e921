"""The ``analytic`` broad phase: exact numpy distances, all pairs in one call."""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.shapes import Primitives
from sephyr.shapes.closest import HULL, hull_pairs
from sephyr.shapes.distance import PolygonEdges, pairwise, pairwise_of

_KEPT_SETS = 4  # obstacle sets whose polygon edges are kept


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
        # the edges of the last few obstacle sets, most recent first; a set first met for fewer pairs than it has
        # obstacles is kept when met again (before, it never was: the swept update's few candidate pairs rebuilt
        # their edges at every iteration, 90 us a call)
        self._edges: list[tuple[Primitives, PolygonEdges]] = []
        self._met_once: Primitives | None = None

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        if HULL in robot.cores:
            return self.distances_of_every_pair(robot, obstacles)  # distances_of takes hulls pair by pair
        return pairwise(robot, obstacles, self._polygon_edges(robot, obstacles))

    def distances_of(self, robot: Primitives, obstacles: Primitives, pairs) -> np.ndarray:
        if HULL in robot.cores:
            return hull_pairs(robot, obstacles, pairs)
        if robot.dim == 2 and self._kept(obstacles) is None and len(pairs[0]) < obstacles.n:
            if obstacles is not self._met_once:  # a set met once (a re-plan's): its pairs' edges only
                self._met_once = obstacles
                return pairwise_of(robot, obstacles, pairs)
        return pairwise_of(robot, obstacles, pairs, self._polygon_edges(robot, obstacles))

    def _kept(self, obstacles: Primitives) -> PolygonEdges | None:
        for known, edges in self._edges:  # identity, never id(): a set kept here cannot be collected and reused
            if known is obstacles:
                return edges
        return None

    def _polygon_edges(self, robot: Primitives, obstacles: Primitives) -> PolygonEdges | None:
        if robot.dim != 2 or not obstacles.n:
            return None
        edges = self._kept(obstacles)
        if edges is None:
            edges = PolygonEdges(obstacles)
        self._edges = [(obstacles, edges), *((o, e) for o, e in self._edges if o is not obstacles)][:_KEPT_SETS]
        return edges


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(AnalyticBroadPhase)
