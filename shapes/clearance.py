"""Is a 2D segment at least ``need`` away from a convex obstacle?  Decided exactly, at the cost of a predicate.

A planner's validity checks ask a yes/no question many thousand times, one or
a few pairs at a time: computing each signed distance (as
:func:`sephyr.shapes.distance.segment_distance_2d` does, penetration depth
included) is most of their cost.  :class:`SegmentClearance` answers the
question itself, vectorised over pairs:

1. a separating-axis gap is a lower bound on the distance: along each facet
   normal of the obstacle's hull (:func:`sephyr.shapes.facets.halfspaces`, so
   points and segments too) and along the segment's own normal.  A gap of
   ``need`` proves the pair clear;
2. no gap on any of these axes proves that the two convex sets meet (the
   separating-axis theorem in 2D: the edge normals of both are enough), so the
   pair is not clear; touching counts as meeting;
3. only the pairs in between get their exact distance, the least
   endpoint-to-edge or vertex-to-segment distance of two separated convex sets.

A segment of no length is a point.  Every answer equals ``distance ≥ need``
for the exact distance (tested against the signed-distance kernels), but for
pairs at the distance ``need`` itself, up to rounding; a pair that touches or
overlaps is never clear of a ``need`` above rounding (tested from a nanometre).
"""

from __future__ import annotations

import numpy as np

from .facets import halfspaces
from .primitives import Primitives

_TINY = 1e-300


class SegmentClearance:
    """The obstacles' data for :meth:`clear`, computed once per obstacle set (2D, any convex cores)."""

    def __init__(self, obstacles: Primitives):
        if obstacles.dim != 2:
            raise ValueError(f"SegmentClearance is for 2D obstacles, got {obstacles.dim}D")
        self.normals, self.offsets = halfspaces(obstacles)  # (No, F, 2), (No, F); padding rows are zero
        self.real_facet = np.hypot(self.normals[..., 0], self.normals[..., 1]) > 0
        self.vertices = obstacles.vertices  # (No, v, 2), padding repeats a real vertex
        self.edges = np.roll(self.vertices, -1, axis=-2) - self.vertices
        self.edge_sq = np.maximum((self.edges**2).sum(axis=-1), _TINY)
        self.inflation = obstacles.inflation

    def clear(self, a: np.ndarray, b: np.ndarray, obstacle: np.ndarray, need: np.ndarray) -> np.ndarray:
        """Whether segment ``a[i] → b[i]`` (P, 2) keeps at least ``need[i]`` from the core of obstacle
        ``obstacle[i]`` (its inflation not included: add it to ``need``).  (P,) booleans."""
        normals, offsets = self.normals[obstacle], self.offsets[obstacle]  # (P, F, 2), (P, F)
        along_a = normals[..., 0] * a[:, None, 0] + normals[..., 1] * a[:, None, 1]
        along_b = normals[..., 0] * b[:, None, 0] + normals[..., 1] * b[:, None, 1]
        gap = np.where(self.real_facet[obstacle], np.minimum(along_a, along_b) - offsets, -np.inf).max(axis=1)
        s = b - a
        length = np.hypot(s[:, 0], s[:, 1])
        moving = length > 1e-12
        across = np.stack([-s[:, 1], s[:, 0]], axis=1) / np.where(moving, length, 1.0)[:, None]
        vertices = self.vertices[obstacle]  # (P, v, 2)
        rel_x, rel_y = vertices[..., 0] - a[:, None, 0], vertices[..., 1] - a[:, None, 1]
        side = rel_x * across[:, None, 0] + rel_y * across[:, None, 1]
        own = np.maximum(side.min(axis=1), -side.max(axis=1))  # every vertex on one side of the segment's line
        gap = np.maximum(gap, np.where(moving, own, -np.inf))
        out = (gap >= need) & (gap > 0.0)  # no gap: the two meet, touching included
        undecided = np.nonzero(~out & (gap > 0.0))[0]
        if len(undecided):
            out[undecided] = self._distance(a[undecided], b[undecided], obstacle[undecided]) >= need[undecided]
        return out

    def _distance(self, a: np.ndarray, b: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
        """Exact distance of separated pairs: endpoints to edges, vertices to the segment."""
        start, edge, edge_sq = self.vertices[obstacle], self.edges[obstacle], self.edge_sq[obstacle]
        least = np.full(len(a), np.inf)
        for p in (a, b):
            rel = p[:, None, :] - start
            t = np.clip((rel * edge).sum(axis=-1) / edge_sq, 0.0, 1.0)
            least = np.minimum(least, ((rel - t[..., None] * edge) ** 2).sum(axis=-1).min(axis=1))
        s = b - a
        rel = start - a[:, None, :]
        t = np.clip((rel * s[:, None, :]).sum(axis=-1) / np.maximum((s * s).sum(axis=-1), _TINY)[:, None], 0.0, 1.0)
        least = np.minimum(least, ((rel - t[..., None] * s[:, None, :]) ** 2).sum(axis=-1).min(axis=1))
        return np.sqrt(least)
