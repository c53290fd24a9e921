"""Exact max-margin hyperplanes from closest points: the hard-margin SVM without a QP.

For two disjoint convex sets the hard-margin SVM hyperplane of Eq. 5 is the
perpendicular bisector of the segment between their closest points (the
paper's future work: hyperplanes "based on the GJK algorithm").  sephyr
normalises every normal and moves the offset to the obstacle's support, so
only that direction matters.  :mod:`sephyr.shapes.closest` computes it for
all pairs of a call at once, exactly (no iteration, no tolerance but the
separation check); touching or overlapping pairs are ``ok = False`` and the
engine takes the LS-SVM hyperplane for them, as it does for a failed QP.
"""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.options import Option, positive
from sephyr.shapes.closest import separating_direction


class ClosestPoints(HyperplaneBackend):
    name = "closest_points"
    summary = "exact hard-margin hyperplanes from the closest points of the two hulls, vectorised (no QP)"
    allows_penetration = False
    options = {
        "tolerance": Option(
            1e-9,
            "float",
            "gap (relative to the coordinates) below which a pair counts as touching, and the slack of the "
            "separation check",
            positive,
        ),
    }

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask) -> HyperplaneBatch:
        if len(robot_vertices) == 0:
            d = robot_vertices.shape[-1]
            return HyperplaneBatch(np.zeros((0, d)), np.zeros(0), np.zeros(0, bool), [])
        w, b, dist, ok = separating_direction(
            robot_vertices, robot_mask, obstacle_vertices, obstacle_mask, self.tolerance
        )
        reasons = (
            []
            if ok.all()
            else [
                f"closest_points: the hulls touch or overlap (closest-feature distance {dist[i]:.2e})"
                for i in np.nonzero(~ok)[0][:5]
            ]
        )
        return HyperplaneBatch(w, b, ok, reasons)


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(ClosestPoints)
