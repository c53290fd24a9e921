"""The ``fcl`` broad phase: exact distances from python-fcl (signed, GJK/EPA).

Same embedding of 2D primitives as the ``coal`` backend (prisms no taller
than needed); collision objects are built once and only their poses change.
Pairs of two sphere-swept primitives (spheres, capsules, circles) use sephyr's
closed-form segment distance instead: python-fcl's signed distance hung
(inside its EPA) on such a pair in the property tests.
"""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.shapes import Primitives

from .embedding import hull_mesh, lift, rotation_z_to, unmodelled_inflation


class FclBroadPhase(BroadPhaseBackend):
    name = "fcl"
    summary = "exact signed distances from python-fcl: spheres, capsules, boxes, convex polytopes, 2D and 3D"
    requires = ("fcl",)
    install_hint = "pip install python-fcl"
    # agreement with the exact distance (metres), for tests and comparisons: FCL's GJK put a capsule 1.5 mm
    # farther from a thin box than it is (tests/test_robots.py keeps that case), Coal and the analytic kernel agree
    tolerance = 2e-3
    certification_rank = 10  # independent, but its EPA is less accurate than Coal's (see tolerance)
    options = {}

    def __init__(self):
        super().__init__()
        import fcl

        self._fcl = fcl
        self._request = fcl.DistanceRequest(enable_signed_distance=True)
        self._objects: dict = {}
        self._obstacles: Primitives | None = None

    def _object(self, vertices: np.ndarray, inflation: float, core: str, key):
        """A collision object for a primitive, posed at ``vertices`` (cached by shape, re-posed each call)."""
        fcl = self._fcl
        v = lift(vertices)
        # one object per primitive (``key``): two primitives never share an object, whose pose is set per query
        if core == "point":
            geometry_key, R, t = ("sphere", inflation, key), np.eye(3), v[0]
        elif core == "segment":
            length = float(np.linalg.norm(v[1] - v[0]))
            if length < 1e-12:
                geometry_key, R, t = ("sphere", inflation, key), np.eye(3), v[0]
            else:
                geometry_key, R, t = (
                    ("capsule", inflation, round(length, 12), key),
                    rotation_z_to(v[1] - v[0]),
                    (v[0] + v[1]) / 2,
                )
        else:
            geometry_key, R, t = ("convex", key), np.eye(3), np.zeros(3)
        moving_hull = geometry_key[0] == "convex" and key[0] == "robot"  # built in world coordinates: never reused
        if moving_hull or geometry_key not in self._objects:
            self._objects[geometry_key] = fcl.CollisionObject(self._geometry(geometry_key, vertices), fcl.Transform())
        obj = self._objects[geometry_key]
        obj.setTransform(fcl.Transform(R, t))
        return obj

    def _geometry(self, key, vertices: np.ndarray):
        fcl = self._fcl
        if key[0] == "sphere":
            return fcl.Sphere(max(key[1], 1e-12))
        if key[0] == "capsule":
            return fcl.Capsule(max(key[1], 1e-12), key[2])
        points, triangles = hull_mesh(vertices)
        faces = np.hstack([np.full((len(triangles), 1), 3), triangles]).ravel()
        return fcl.Convex(points, len(triangles), faces.astype(np.int64))

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        fcl = self._fcl
        lead = robot.vertices.shape[:-3]
        flat = robot.vertices.reshape((-1,) + robot.vertices.shape[-3:])
        out = np.empty((flat.shape[0], robot.n, obstacles.n))
        if self._obstacles is not obstacles:  # a new obstacle set: never reuse objects keyed by a recycled id()
            self._objects = {k: v for k, v in self._objects.items() if k[-1][0] != "obstacle"}
            self._obstacles = obstacles
        swept = ("point", "segment")
        closed_form = (
            [l for l, c in enumerate(obstacles.cores) if c in swept] if all(c in swept for c in robot.cores) else []
        )
        if closed_form:
            from sephyr.shapes.distance import pairwise

            out[:, :, closed_form] = pairwise(robot.with_vertices(flat), obstacles.take(closed_form))
        for l in range(obstacles.n):
            if l in closed_form:
                continue
            ob = self._object(
                obstacles.vertices[l][obstacles.mask[l]],
                float(obstacles.inflation[l]),
                obstacles.cores[l],
                ("obstacle", id(obstacles), l),
            )
            for j in range(robot.n):
                for k in range(flat.shape[0]):
                    ro = self._object(
                        flat[k, j][robot.mask[j]],
                        float(robot.inflation[j]),
                        robot.cores[j],
                        ("robot", j) if robot.cores[j] in swept else ("robot", j, k),
                    )
                    out[k, j, l] = fcl.distance(ro, ob, self._request, fcl.DistanceResult())
        # closed-form pairs are points and segments, whose inflation unmodelled_inflation leaves alone
        out -= unmodelled_inflation(robot)[:, None] + unmodelled_inflation(obstacles)[None, :]
        return out.reshape(lead + (robot.n, obstacles.n))


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(FclBroadPhase)
