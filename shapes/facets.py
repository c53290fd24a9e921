"""Convex 2D primitives as facets ``A y ≤ b``: what OBCA's multipliers weigh, and the separating axes of a
quick separation test."""

from __future__ import annotations

import numpy as np

from .primitives import Primitives


def halfspaces(primitives: Primitives) -> tuple[np.ndarray, np.ndarray]:
    """Each 2D primitive's hull as facets ``A y ≤ b``: (No, F, 2) unit outward normals and (No, F)
    offsets, F the most any has (a polygon one per edge, a point or a segment four), padded by zero rows."""
    rows: list[tuple[np.ndarray, np.ndarray]] = []
    for l in range(primitives.n):
        v = primitives.vertices[l][primitives.mask[l]]
        v = v[np.r_[True, np.any(np.abs(np.diff(v, axis=0)) > 0, axis=1)]]  # repeated vertices: one
        if len(v) >= 3:
            edges = np.roll(v, -1, axis=0) - v
            keep = np.hypot(edges[:, 0], edges[:, 1]) > 1e-12
            normals = np.column_stack([edges[:, 1], -edges[:, 0]])[keep]  # outward for counter-clockwise hulls
            normals /= np.hypot(normals[:, 0], normals[:, 1])[:, None]
            rows.append((normals, np.einsum("fd,fd->f", normals, v[keep])))
            continue
        if len(v) == 2 and np.hypot(*(v[1] - v[0])) > 1e-12:
            along = (v[1] - v[0]) / np.hypot(*(v[1] - v[0]))
        else:  # a point
            along = np.array([1.0, 0.0])
        across = np.array([-along[1], along[0]])
        normals = np.array([across, -across, along, -along])
        rows.append((normals, (normals @ v.T).max(axis=1)))
    F = max((len(a) for a, _ in rows), default=0)
    A, b = np.zeros((primitives.n, F, 2)), np.zeros((primitives.n, F))
    for l, (normals, offsets) in enumerate(rows):
        A[l, : len(normals)], b[l, : len(offsets)] = normals, offsets
    return A, b
