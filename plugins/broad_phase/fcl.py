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

from .coal import _rotation_z_to


class FclBroadPhase(BroadPhaseBackend):
    name = "fcl"
    summary = "exact signed distances from python-fcl: spheres, capsules, boxes, convex polytopes, 2D and 3D"
    requires = ("fcl",)
    install_hint = "pip install python-fcl"
    tolerance = 1e-4  # agreement with the exact distance (metres), for tests and comparisons
    options = {}

    def __init__(self):
        super().__init__()
        import fcl

        self._fcl = fcl
        self._request = fcl.DistanceRequest(enable_signed_distance=True)
        self._objects: dict = {}

    def _lift(self, v: np.ndarray) -> np.ndarray:
        return v if v.shape[-1] == 3 else np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1)

    def _object(self, vertices: np.ndarray, inflation: float, core: str, key):
        """A collision object for a primitive, posed at ``vertices`` (cached by shape, re-posed each call)."""
        fcl = self._fcl
        v = self._lift(np.asarray(vertices, float))
        # one object per primitive (``key``): two primitives never share an object, whose pose is set per query
        if core == "point":
            geometry_key, R, t = ("sphere", inflation, key), np.eye(3), v[0]
        elif core == "segment":
            length = float(np.linalg.norm(v[1] - v[0]))
            if length < 1e-12:
                geometry_key, R, t = ("sphere", inflation, key), np.eye(3), v[0]
            else:
                geometry_key, R, t = ("capsule", inflation, round(length, 12), key), _rotation_z_to(v[1] - v[0]), (v[0] + v[1]) / 2
        else:
            geometry_key, R, t = ("convex", key), np.eye(3), np.zeros(3)
        moving_hull = geometry_key[0] == "convex" and key[0] == "robot"  # built in world coordinates: never reused
        if moving_hull or geometry_key not in self._objects:
            self._objects[geometry_key] = fcl.CollisionObject(self._geometry(geometry_key, v, np.asarray(vertices).shape[-1]), fcl.Transform())
        obj = self._objects[geometry_key]
        obj.setTransform(fcl.Transform(R, t))
        return obj

    def _geometry(self, key, v: np.ndarray, dim: int):
        fcl = self._fcl
        if key[0] == "sphere":
            return fcl.Sphere(max(key[1], 1e-12))
        if key[0] == "capsule":
            return fcl.Capsule(max(key[1], 1e-12), key[2])
        from scipy.spatial import ConvexHull

        pts = v
        if dim == 2:
            h = 2.0 * float(np.ptp(v, axis=0).max()) + 1.0
            pts = np.vstack([v + [0, 0, -h], v + [0, 0, h]])
        hull = ConvexHull(pts)
        index = {int(i): k for k, i in enumerate(hull.vertices)}
        faces = []
        for simplex, normal in zip(hull.simplices, hull.equations[:, :3]):
            a, b, c = (index[int(i)] for i in simplex)
            p = hull.points[hull.vertices]
            if np.cross(p[b] - p[a], p[c] - p[a]) @ normal < 0:  # outward, counter-clockwise faces
                b, c = c, b
            faces += [3, a, b, c]
        return fcl.Convex(hull.points[hull.vertices], len(hull.simplices), np.array(faces, dtype=np.int64))

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        fcl = self._fcl
        lead = robot.vertices.shape[:-3]
        flat = robot.vertices.reshape((-1,) + robot.vertices.shape[-3:])
        out = np.empty((flat.shape[0], robot.n, obstacles.n))
        swept = ("point", "segment")
        closed_form = [l for l, c in enumerate(obstacles.cores) if c in swept] if all(c in swept for c in robot.cores) else []
        if closed_form:
            from sephyr.shapes.distance import pairwise

            subset = Primitives(obstacles.vertices[closed_form], obstacles.mask[closed_form], obstacles.inflation[closed_form], tuple(obstacles.cores[l] for l in closed_form))
            out[:, :, closed_form] = pairwise(robot.with_vertices(flat), subset)
        for l in range(obstacles.n):
            if l in closed_form:
                continue
            ob = self._object(obstacles.vertices[l][obstacles.mask[l]], float(obstacles.inflation[l]), obstacles.cores[l], ("obstacle", id(obstacles), l))
            for j in range(robot.n):
                for k in range(flat.shape[0]):
                    ro = self._object(flat[k, j][robot.mask[j]], float(robot.inflation[j]), robot.cores[j], ("robot", j) if robot.cores[j] in swept else ("robot", j, k))
                    out[k, j, l] = fcl.distance(ro, ob, self._request, fcl.DistanceResult())
        return out.reshape(lead + (robot.n, obstacles.n))


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(FclBroadPhase)
