"""Geometry shared by the backends that wrap 3D collision libraries (coal, fcl).

2D primitives are embedded in 3D: points and segments in the plane z = 0,
polygons as prisms. A prism must be taller than any in-plane penetration can
be deep, but not much taller: Coal's GJK returned 0 instead of 0.25 for two
unit boxes embedded as prisms 2 000 m tall (found by the property tests), so
the default half height is twice the polygon's diameter plus one metre.
"""

from __future__ import annotations

import numpy as np


def lift(points: np.ndarray) -> np.ndarray:
    """2D points to z = 0; 3D points unchanged."""
    points = np.asarray(points, float)
    return points if points.shape[-1] == 3 else np.concatenate([points, np.zeros(points.shape[:-1] + (1,))], axis=-1)


def hull_points(vertices: np.ndarray, half_height: float = 0.0) -> np.ndarray:
    """The 3D points whose hull is the primitive: a prism for 2D vertices (``half_height`` 0: the default)."""
    vertices = np.asarray(vertices, float)
    if vertices.shape[-1] == 3:
        return vertices
    v = lift(vertices)
    h = half_height or _default_half_height(vertices)
    return np.vstack([v + [0, 0, -h], v + [0, 0, h]])


def _default_half_height(vertices: np.ndarray) -> float:
    """Twice the polygon's extent plus one metre (see the module docstring)."""
    return 2.0 * float(np.ptp(vertices, axis=0).max()) + 1.0


def hull_mesh(vertices: np.ndarray, half_height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The primitive's hull (the prism of :func:`hull_points` for 2D vertices): its vertices and outward,
    counter-clockwise triangles.

    A prism is built directly from its polygon's corners (:func:`prism_triangles`):
    qhull gave the same hull, but importing scipy.spatial cost 0.25-0.45 s of
    every command that certifies, and each hull 0.5 ms.  3D vertices, and 2D
    ones with fewer than three corners (a flat set), go to qhull
    (:func:`hull_triangles`).
    """
    vertices = np.asarray(vertices, float)
    if vertices.shape[-1] == 2:
        corners = polygon_corners(vertices)
        if len(corners) >= 3:
            points = hull_points(corners, half_height or _default_half_height(vertices))
            return points, prism_triangles(corners)
    return hull_triangles(hull_points(vertices, half_height))


def polygon_corners(points: np.ndarray) -> np.ndarray:
    """The corners of the convex hull of 2D ``points``, counter-clockwise (Andrew's monotone chain).

    A point is dropped only where its computed turn is not strictly convex:
    exactly collinear points, which leave the hull as it is, and points within
    a few rounding errors (of the polygon's size) of the line through their
    neighbours, whose turn rounds to zero or below.
    """
    ordered = sorted({(float(x), float(y)) for x, y in points})
    if len(ordered) < 3:
        return np.array(ordered, float).reshape(-1, 2)

    def chain(sequence: list[tuple[float, float]]) -> list[tuple[float, float]]:
        kept: list[tuple[float, float]] = []
        for x, y in sequence:
            while len(kept) >= 2:
                (ax, ay), (bx, by) = kept[-2], kept[-1]
                if (bx - ax) * (y - ay) - (by - ay) * (x - ax) > 0:
                    break
                kept.pop()
            kept.append((x, y))
        return kept

    lower, upper = chain(ordered), chain(ordered[::-1])
    return np.array(lower[:-1] + upper[:-1], float)


def prism_triangles(corners: np.ndarray) -> np.ndarray:
    """Outward, counter-clockwise triangles of a prism over a convex polygon's ``corners`` (n, 2),
    counter-clockwise, its points as :func:`hull_points` stacks them: the bottom corners 0..n-1, then the top
    ones n..2n-1.

    Each cap is a fan from corner 0, unless its smallest triangle is less than half the best apex's smallest:
    then from that best one.  A corner kept because rounding bends a collinear run by a hair
    (:func:`polygon_corners`) makes a fan from either of its neighbours hold a triangle of no area, and so of
    no normal (a hypothesis test found one).
    """
    n = len(corners)
    i = np.arange(n)
    j = (i + 1) % n
    k = np.arange(1, n - 1)
    fans = (i[:, None] + k) % n, (i[:, None] + k + 1) % n  # (apex, fan triangle): its second and third corner
    r1, r2 = corners[fans[0]] - corners[:, None], corners[fans[1]] - corners[:, None]
    smallest = (r1[..., 0] * r2[..., 1] - r1[..., 1] * r2[..., 0]).min(axis=1)  # twice the least area, per apex
    apex = 0 if smallest[0] >= 0.5 * smallest.max() else int(np.argmax(smallest))  # 0: every box's as before
    near, far = fans[0][apex], fans[1][apex]
    return np.concatenate(
        [
            np.column_stack([np.full(n - 2, apex), far, near]),  # bottom, facing -z
            np.column_stack([np.full(n - 2, n + apex), n + near, n + far]),  # top, facing +z
            np.column_stack([i, j, n + j]),  # the side over edge i -> i+1, facing out of the polygon
            np.column_stack([i, n + j, n + i]),
        ]
    ).astype(np.int64)


def hull_triangles(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hull vertices and outward, counter-clockwise triangles, by scipy's qhull.

    Not the libraries' own hull builders: Coal's bundled qhull segfaulted
    (instead of raising) on thin prisms and on coordinates of 1e308 in the
    property and fuzz tests; scipy raises a clean error instead.  A flat set
    (a box of zero width, found by the config fuzzer) has no 3D hull: qhull
    then runs on joggled input ("QJ"), a full-dimensional hull within about
    1e-11 of the flat one, relative to its size.
    """
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, float)
    try:
        hull = ConvexHull(points)
    except QhullError:
        hull = ConvexHull(points, qhull_options="QJ")
    vertices = hull.points[hull.vertices]
    position = np.empty(len(hull.points), dtype=np.int64)
    position[hull.vertices] = np.arange(len(hull.vertices))
    triangles = position[hull.simplices]  # (T, 3) into ``vertices``
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    inward = np.einsum("td,td->t", np.cross(b - a, c - a), hull.equations[:, :3]) < 0  # all triangles at once
    triangles[inward] = triangles[inward][:, [0, 2, 1]]
    return vertices, triangles


def unmodelled_inflation(primitives) -> np.ndarray:
    """Per primitive, the inflation its library geometry leaves out: all of it for hulls (polygons, boxes,
    polytopes), none for points and segments (built as spheres and capsules of that radius)."""
    hull = np.array([core not in ("point", "segment") for core in primitives.cores], dtype=bool)
    return np.where(hull, primitives.inflation, 0.0)


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``direction`` (capsules are built along z)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = _cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, _cross(z, x), z])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for two 3-vectors: np.cross costs ~10 µs a call, once per robot pose here."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
