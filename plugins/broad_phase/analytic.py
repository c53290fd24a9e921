"""The ``analytic`` broad phase: exact numpy distances, all pairs in one call."""

from __future__ import annotations

import numpy as np

from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.shapes import Primitives
from sephyr.shapes.distance import pairwise


class AnalyticBroadPhase(BroadPhaseBackend):
    name = "analytic"
    summary = "exact vectorised distances: any convex 2D primitives; 3D spheres/capsules vs spheres/capsules/boxes"
    tolerance = 1e-9  # agreement with the exact distance (metres), for tests and comparisons
    options = {}

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        return pairwise(robot, obstacles)


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(AnalyticBroadPhase)
