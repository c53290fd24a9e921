"""Exact distances from Coal: the independent geometry reference of the tests.

2D shapes are embedded in 3D: circles become spheres and capsules stay
capsules in the plane z = 0, polygons become prisms, so every 3D distance
(and penetration depth, for prisms taller than any in-plane depth) equals the
2D one. Not *much* taller: Coal's GJK misses separations between prisms of
aspect ratio ~1000 (0 instead of 0.25 for two unit boxes 2 000 m tall).
"""

from __future__ import annotations

import numpy as np

coal = __import__("pytest").importorskip("coal")

PRISM_HALF_HEIGHT = 20.0  # the test shapes lie within ±5 m: deeper than any in-plane penetration


def _transform(rotation=None, translation=None):
    T = coal.Transform3s()
    if rotation is not None:
        T.setRotation(np.asarray(rotation, float))
    if translation is not None:
        T.setTranslation(np.asarray(translation, float))
    return T


def _lift(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, float)
    if points.shape[1] == 3:
        return points
    return np.hstack([points, np.zeros((len(points), 1))])


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def geometry(vertices: np.ndarray, inflation: float, core: str):
    """(coal geometry, transform) for a sephyr primitive (vertices, inflation, core)."""
    v = np.asarray(vertices, float)
    d = v.shape[1]
    if core == "point":
        return coal.Sphere(max(inflation, 1e-12)), _transform(translation=_lift(v[:1])[0])
    if core == "segment":
        a, b = _lift(v[:2])
        length = np.linalg.norm(b - a)
        if length < 1e-12:
            return coal.Sphere(max(inflation, 1e-12)), _transform(translation=a)
        return coal.Capsule(max(inflation, 1e-12), length), _transform(_rotation_z_to(b - a), (a + b) / 2)
    assert inflation == 0.0, "inflated polytopes have no Coal primitive"
    if d == 2:
        pts = np.vstack([np.hstack([v, np.full((len(v), 1), z)]) for z in (-PRISM_HALF_HEIGHT, PRISM_HALF_HEIGHT)])
    else:
        pts = v
    from sephyr.plugins.broad_phase.coal import convex
    from sephyr.plugins.broad_phase.embedding import hull_triangles  # scipy's qhull: coal's segfaults on thin prisms

    # qhull, not the broad phase's own prisms (embedding.prism_triangles): the reference stays independent of them
    return convex(coal, *hull_triangles(pts)), _transform()


def signed_distance(a_vertices, a_inflation, a_core, b_vertices, b_inflation, b_core) -> float:
    ga, ta = geometry(a_vertices, a_inflation, a_core)
    gb, tb = geometry(b_vertices, b_inflation, b_core)
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = 1e-10
    res = coal.DistanceResult()
    return float(coal.distance(ga, ta, gb, tb, req, res))


def shape_distance(a, b) -> float:
    """Signed distance between two sephyr shapes."""
    return signed_distance(a.vertices, a.inflation, a.core, b.vertices, b.inflation, b.core)
