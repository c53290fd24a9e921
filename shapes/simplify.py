"""A convex hull with fewer vertices that still covers it: a subset of its vertices, grown by a radius.

A collision mesh's hull has a hundred vertices or more, and every vertex of a
robot primitive is a row of the decoupled NLP per obstacle and sample.  Keeping
``k`` of the vertices gives a hull inside the original; growing it by the
largest distance ``ε`` from a dropped vertex to it covers the original again,
because the grown hull is convex and holds every original vertex, hence their
hull.  So ``hull(kept) ⊕ ball(ε)`` contains the mesh and exceeds it by at most
``ε`` anywhere: a conservative primitive whose error is known exactly.

The vertices are chosen greedily (farthest point first, each distance exact):
start from a tetrahedron spanning the set, then keep adding the vertex that
lies farthest outside the kept hull.
"""

from __future__ import annotations

import numpy as np

from .closest import general_closest_points, triangle_edges, triangle_indices


def distances_to_hull(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance from each of ``points`` (n, 3) to the hull of ``vertices`` (k ≥ 4, 3); 0 inside.

    Inside is decided by the hull's facets, to 1e-12 of its size; outside, the
    closest point lies on a facet, so the distance is the least over the
    facets' triangles and their edges (a flat set's triangles are all its
    triples: every candidate lies inside it).
    """
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, float)
    vertices = np.asarray(vertices, float)
    try:
        hull = ConvexHull(vertices)
    except QhullError:  # flat: nothing is strictly inside; every triple of its vertices is a candidate face
        triangles, facets = triangle_indices(len(vertices)), None
    else:
        triangles, facets = tuple(hull.simplices.T), hull.equations
    batch = np.broadcast_to(vertices, (len(points),) + vertices.shape)
    _, _, dist = general_closest_points(points[:, None, :], batch, triangle_edges(*triangles), triangles)
    if facets is None:
        return dist
    scale = 1e-12 * max(1.0, float(np.abs(vertices).max()))
    inside = (points @ facets[:, :3].T + facets[:, 3] <= scale).all(axis=1)
    return np.where(inside, 0.0, dist)


def simplified_hull(points, max_vertices: int) -> tuple[np.ndarray, float]:
    """At most ``max_vertices`` (≥ 4) of the hull vertices of ``points`` (n, 3), and the radius that restores it.

    Returns ``(vertices, inflation)`` with ``hull(points) ⊆ hull(vertices) ⊕
    ball(inflation)`` and ``hull(vertices) ⊆ hull(points)``.  A hull with no
    more than ``max_vertices`` vertices is returned whole, with inflation 0.
    """
    from scipy.spatial import ConvexHull

    if max_vertices < 4:
        raise ValueError(f"max_vertices must be at least 4, got {max_vertices}")
    points = np.asarray(points, float)
    corners = points[ConvexHull(points).vertices]
    if len(corners) <= max_vertices:
        return corners, 0.0
    centre = corners.mean(axis=0)
    first = int(np.argmax(((corners - centre) ** 2).sum(axis=1)))
    second = int(np.argmax(((corners - corners[first]) ** 2).sum(axis=1)))
    axis = (corners[second] - corners[first]) / np.linalg.norm(corners[second] - corners[first])
    off_line = corners - corners[first] - np.outer((corners - corners[first]) @ axis, axis)
    third = int(np.argmax((off_line**2).sum(axis=1)))
    normal = np.cross(axis, corners[third] - corners[first])
    fourth = int(np.argmax(np.abs((corners - corners[first]) @ normal)))
    kept = [first, second, third, fourth]  # a tetrahedron spanning the set: the hull has volume from here on
    while len(kept) < max_vertices:
        gap = distances_to_hull(corners, corners[kept])
        gap[kept] = -1.0
        kept.append(int(np.argmax(gap)))
    vertices = corners[kept]
    inflation = float(distances_to_hull(corners, vertices).max())
    # round the radius up by the arithmetic's own error, so the cover never fails by a last bit
    return vertices, inflation + 1e-12 * max(1.0, float(np.abs(corners).max()))
