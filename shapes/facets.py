"""Convex 2D primitives as facets ``A y ≤ b``: what OBCA's multipliers weigh, and the separating axes of a
quick separation test."""

from __future__ import annotations

import numpy as np

from .primitives import Primitives


def halfspaces(primitives: Primitives) -> tuple[np.ndarray, np.ndarray]:
    """Each 2D primitive's hull as facets ``A y ≤ b``: (No, F, 2) unit outward normals and (No, F)
    offsets, F the most any has (a polygon one per edge, a point or a segment four), padded by zero rows.

    Polygons, the common case (a map of boxes), in one pass over all of them: each edge between consecutive
    vertices (the padding repeats the last real one, so its edges have no length and are left out, as are
    repeated vertices), in the vertices' order.  Points and segments one at a time."""
    vertices = primitives.vertices
    n = primitives.n
    edges = np.roll(vertices, -1, axis=-2) - vertices  # (n, v, 2)
    keep = np.hypot(edges[..., 0], edges[..., 1]) > 1e-12
    new_vertex = np.ones(vertices.shape[:2], dtype=bool)  # a real vertex unlike the one before it
    new_vertex[:, 1:] = np.any(np.abs(np.diff(vertices, axis=1)) > 0, axis=2)
    polygon = (primitives.mask & new_vertex).sum(axis=1) >= 3
    normals = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)  # outward for counter-clockwise hulls
    normals = (
        np.where(keep[..., None], normals, 0.0) / np.where(keep, np.hypot(*np.moveaxis(normals, -1, 0)), 1.0)[..., None]
    )
    offsets = np.einsum("nvd,nvd->nv", normals, vertices)
    order = np.argsort(~keep, axis=1, kind="stable")  # each polygon's edges first, in their order
    normals = np.take_along_axis(normals, order[..., None], axis=1)
    offsets = np.take_along_axis(offsets, order, axis=1)
    rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for l in np.nonzero(~polygon)[0]:
        v = vertices[l][primitives.mask[l]]
        v = v[np.r_[True, np.any(np.abs(np.diff(v, axis=0)) > 0, axis=1)]]  # repeated vertices: one
        if len(v) == 2 and np.hypot(*(v[1] - v[0])) > 1e-12:
            along = (v[1] - v[0]) / np.hypot(*(v[1] - v[0]))
        else:  # a point
            along = np.array([1.0, 0.0])
        across = np.array([-along[1], along[0]])
        facets = np.array([across, -across, along, -along])
        rows[int(l)] = (facets, (facets @ v.T).max(axis=1))
    F = max(int(keep[polygon].sum(axis=1).max(initial=0)), 4 if rows else 0)
    A, b = np.zeros((n, F, 2)), np.zeros((n, F))
    width = min(F, vertices.shape[1])
    A[polygon, :width], b[polygon, :width] = normals[polygon, :width], offsets[polygon, :width]
    for l, (facets, facet_offsets) in rows.items():
        A[l], b[l] = 0.0, 0.0
        A[l, :4], b[l, :4] = facets, facet_offsets
    return A, b
