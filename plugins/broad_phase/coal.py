"""The ``coal`` broad phase: exact distances from Coal (GJK/EPA), any convex primitive.

2D primitives are embedded in 3D (circles as spheres and capsules in the plane
z = 0, polygons as prisms), which leaves distances and penetration depths
unchanged as long as a prism is taller than any in-plane penetration can be
deep. Not much taller: Coal's GJK returned 0 instead of 0.25 for two
unit boxes embedded as prisms 2 000 m tall (found by the property tests), so
the default height is twice the polygon's diameter plus one metre.  Collision objects are built once per
obstacle and once per robot primitive; only poses change between calls.
"""

from __future__ import annotations

import numpy as np

from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.options import Option, non_negative
from sephyr.shapes import Primitives


class CoalBroadPhase(BroadPhaseBackend):
    name = "coal"
    summary = "exact distances from Coal (GJK/EPA): spheres, capsules, boxes, convex polytopes, 2D and 3D"
    requires = ("coal",)
    install_hint = "pip install coal (or pip install 'sephyr[geometry]')"
    tolerance = 1e-8  # agreement with the exact distance (metres), for tests and comparisons
    options = {
        "prism_half_height": Option(0.0, "float", "half height of the prisms that embed 2D polygons in 3D (0: twice the polygon's diameter + 1 m)", non_negative),
    }

    def __init__(self, prism_half_height: float = 0.0):
        super().__init__(prism_half_height=prism_half_height)
        import coal

        self._coal = coal
        self.prism_half_height = prism_half_height
        self._cache: dict = {}
        self._request = coal.DistanceRequest()
        self._request.gjk_tolerance = 1e-10
        self._request.epa_tolerance = 1e-10

    # -- geometry ---------------------------------------------------------------
    def _lift(self, points: np.ndarray) -> np.ndarray:
        return points if points.shape[-1] == 3 else np.concatenate([points, np.zeros(points.shape[:-1] + (1,))], axis=-1)

    def _obstacle(self, obstacles: Primitives, l: int):
        key = ("obstacle", id(obstacles), l)
        if key not in self._cache:
            self._cache[key] = self._geometry(obstacles.vertices[l][obstacles.mask[l]], float(obstacles.inflation[l]), obstacles.cores[l])
        return self._cache[key]

    def _geometry(self, vertices: np.ndarray, inflation: float, core: str):
        """(geometry, rotation, translation); rotation/translation place it in the world."""
        coal = self._coal
        v = self._lift(np.asarray(vertices, float))
        if core == "point":
            return coal.Sphere(max(inflation, 1e-12)), np.eye(3), v[0]
        if core == "segment":
            a, b = v[0], v[1]
            length = float(np.linalg.norm(b - a))
            if length < 1e-12:
                return coal.Sphere(max(inflation, 1e-12)), np.eye(3), a
            return coal.Capsule(max(inflation, 1e-12), length), _rotation_z_to(b - a), (a + b) / 2
        pts = v
        if np.asarray(vertices).shape[-1] == 2:
            h = self.prism_half_height or 2.0 * float(np.ptp(v, axis=0).max()) + 1.0
            pts = np.vstack([v + [0, 0, -h], v + [0, 0, h]])
        return convex(coal, pts), np.eye(3), np.zeros(3)

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        coal = self._coal
        lead = robot.vertices.shape[:-3]
        flat = robot.vertices.reshape((-1,) + robot.vertices.shape[-3:])
        out = np.empty((flat.shape[0], robot.n, obstacles.n))
        T_robot, T_obstacle = coal.Transform3s(), coal.Transform3s()
        for l in range(obstacles.n):
            g_o, R_o, t_o = self._obstacle(obstacles, l)
            T_obstacle.setRotation(R_o)
            T_obstacle.setTranslation(t_o)
            for j in range(robot.n):
                for k in range(flat.shape[0]):
                    # the robot primitive moves; its geometry is rebuilt only when its shape is not rigid
                    g_r, R_r, t_r = self._robot_geometry(robot, j, flat[k, j])
                    T_robot.setRotation(R_r)
                    T_robot.setTranslation(t_r)
                    result = coal.DistanceResult()
                    out[k, j, l] = coal.distance(g_r, T_robot, g_o, T_obstacle, self._request, result)
        return out.reshape(lead + (robot.n, obstacles.n))

    def _robot_geometry(self, robot: Primitives, j: int, vertices: np.ndarray):
        core = robot.cores[j]
        v = vertices[robot.mask[j]]
        if core == "point":
            key = ("robot-sphere", float(robot.inflation[j]))
            if key not in self._cache:
                self._cache[key] = self._coal.Sphere(max(float(robot.inflation[j]), 1e-12))
            return self._cache[key], np.eye(3), self._lift(v)[0]
        if core == "segment":
            a, b = self._lift(v)[:2]
            length = round(float(np.linalg.norm(b - a)), 12)
            key = ("robot-capsule", float(robot.inflation[j]), length)
            if key not in self._cache:
                self._cache[key] = self._coal.Capsule(max(float(robot.inflation[j]), 1e-12), max(length, 1e-12))
            return self._cache[key], _rotation_z_to(b - a) if length > 1e-12 else np.eye(3), (a + b) / 2
        return self._geometry(v, float(robot.inflation[j]), core)


def convex(coal, points: np.ndarray):
    """A Coal ``Convex`` from points, triangulated by scipy's qhull.

    Not ``coal.Convex.convexHull``: its bundled qhull segfaulted (instead of
    raising) on thin prisms and on coordinates of 1e308 in the property and
    fuzz tests; scipy raises a clean error instead.
    """
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(points, float))
    vertices = coal.StdVec_Vec3s()
    for p in hull.points[hull.vertices]:
        vertices.append(np.asarray(p, float))
    index = {int(v): i for i, v in enumerate(hull.vertices)}
    triangles = coal.StdVec_Triangle()
    for a, b, c in hull.simplices:
        triangles.append(coal.Triangle(index[int(a)], index[int(b)], index[int(c)]))
    return coal.Convex(vertices, triangles)


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(CoalBroadPhase)
