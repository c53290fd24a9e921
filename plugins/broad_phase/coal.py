"""The ``coal`` broad phase: exact distances from Coal (GJK/EPA), any convex primitive.

2D primitives are embedded in 3D (see ``embedding``: circles as spheres and
capsules in the plane z = 0, polygons as prisms no taller than needed), which
leaves distances and penetration depths unchanged.  Collision objects are built once per
obstacle and once per robot primitive; only poses change between calls.
"""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import BroadPhaseBackend
from sephyr.options import Option, non_negative
from sephyr.shapes import Primitives

from .embedding import hull_points, hull_triangles, lift, rotation_z_to, unmodelled_inflation


class CoalBroadPhase(BroadPhaseBackend):
    name = "coal"
    summary = "exact distances from Coal (GJK/EPA): spheres, capsules, boxes, convex polytopes, 2D and 3D"
    requires = ("coal",)
    install_hint = "pip install coal (or pip install 'sephyr[geometry]')"
    tolerance = 1e-8  # agreement with the exact distance (metres), for tests and comparisons
    certification_rank = 20  # an independent library, GJK/EPA on every primitive: the preferred certifier
    options = {
        "prism_half_height": Option(
            0.0,
            "float",
            "half height of the prisms that embed 2D polygons in 3D (0: twice the polygon's diameter + 1 m)",
            non_negative,
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        import coal

        self._coal = coal
        self._cache: dict = {}  # robot geometry by shape
        self._obstacles: Primitives | None = None
        self._obstacle_geometry: dict = {}
        self._request = coal.DistanceRequest()
        self._request.gjk_tolerance = 1e-10
        self._request.epa_tolerance = 1e-10

    # -- geometry ---------------------------------------------------------------
    def _obstacle(self, obstacles: Primitives, l: int):
        # geometry of the obstacle set seen last; a new set (a planner's next scene) replaces it,
        # never keyed by id() alone, which Python recycles once an old set is freed
        if self._obstacles is not obstacles:
            self._obstacles, self._obstacle_geometry = obstacles, {}
        if l not in self._obstacle_geometry:
            vertices, inflation, core = (
                obstacles.vertices[l][obstacles.mask[l]],
                float(obstacles.inflation[l]),
                obstacles.cores[l],
            )
            if core in ("point", "segment"):
                self._obstacle_geometry[l] = self._geometry(vertices, inflation, core)
            else:  # an obstacle translates (a moving box is a new obstacle set at every certified time)
                key = ("obstacle-hull", l, vertices.shape, inflation, core)
                self._obstacle_geometry[l] = self._moved_hull(key, vertices, inflation, core, translation_fit)
        return self._obstacle_geometry[l]

    def _geometry(self, vertices: np.ndarray, inflation: float, core: str):
        """(geometry, rotation, translation); rotation/translation place it in the world."""
        coal = self._coal
        v = lift(vertices)
        if core == "point":
            return coal.Sphere(max(inflation, 1e-12)), np.eye(3), v[0]
        if core == "segment":
            a, b = v[0], v[1]
            length = float(np.linalg.norm(b - a))
            if length < 1e-12:
                return coal.Sphere(max(inflation, 1e-12)), np.eye(3), a
            return coal.Capsule(max(inflation, 1e-12), length), rotation_z_to(b - a), (a + b) / 2
        return convex(coal, hull_points(vertices, self.prism_half_height)), np.eye(3), np.zeros(3)

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        return self.distances_of_every_pair(robot, obstacles)

    def distances_of(self, robot: Primitives, obstacles: Primitives, pairs) -> np.ndarray:
        coal = self._coal
        placed = {}  # (geometry, transform) of each obstacle the pairs name, built once per call
        for l in np.unique(pairs[2]).tolist():
            g_o, R_o, t_o = self._obstacle(obstacles, l)
            placed[l] = (g_o, coal.Transform3s(R_o, t_o))
        out = np.empty(len(pairs[0]))
        result = coal.DistanceResult()
        posed = None
        for i, (k, j, l) in enumerate(zip(*(a.tolist() for a in pairs), strict=True)):
            if posed is None or posed[0] != (k, j):  # pairs come in C order: one robot pose serves its run of obstacles
                g_r, R_r, t_r = self._robot_geometry(robot, j, robot.vertices[k, j])
                posed = ((k, j), g_r, coal.Transform3s(R_r, t_r))
            g_o, T_obstacle = placed[l]
            result.clear()
            out[i] = coal.distance(posed[1], posed[2], g_o, T_obstacle, self._request, result)
        # a hull's inflation is not in its Coal geometry (spheres and capsules carry theirs): growing a convex set
        # by r lowers its signed distance to any convex set by exactly r, penetrating or not
        return out - unmodelled_inflation(robot)[pairs[1]] - unmodelled_inflation(obstacles)[pairs[2]]

    def _robot_geometry(self, robot: Primitives, j: int, vertices: np.ndarray):
        core = robot.cores[j]
        v = vertices[robot.mask[j]]
        if core == "point":
            key = ("robot-sphere", float(robot.inflation[j]))
            if key not in self._cache:
                self._cache[key] = self._coal.Sphere(max(float(robot.inflation[j]), 1e-12))
            return self._cache[key], np.eye(3), lift(v)[0]
        if core == "segment":
            a, b = lift(v)[:2]
            length = round(float(np.linalg.norm(b - a)), 12)
            key = ("robot-capsule", float(robot.inflation[j]), length)
            if key not in self._cache:
                self._cache[key] = self._coal.Capsule(max(float(robot.inflation[j]), 1e-12), max(length, 1e-12))
            return self._cache[key], rotation_z_to(b - a) if length > 1e-12 else np.eye(3), (a + b) / 2
        key = ("robot-hull", j, v.shape, float(robot.inflation[j]), core)
        return self._moved_hull(key, v, float(robot.inflation[j]), core, rigid_fit)

    def _moved_hull(self, key: tuple, v: np.ndarray, inflation: float, core: str, fit):
        """A hull primitive's Coal geometry, built once per ``key``: a later set that ``fit`` maps it onto moves it.

        A footprint that turns, or an arm's link mesh, is the same body at every
        sample (``rigid_fit``), a moving obstacle the same at every certified time
        (``translation_fit``); building a hull (qhull) cost 1-2.5 ms a pose.  A
        set the fit misses by more than 1e-9 of the body's size (a swept hull, a
        body that deforms, another scene's obstacle) gets a hull of its own.
        """
        if key in self._cache:
            reference, geometry = self._cache[key]
            rotation, translation = fit(reference, v)
            if np.abs(reference @ rotation.T + translation - v).max() <= 1e-9 * max(1.0, float(np.abs(v).max())):
                return geometry, _as_3d(rotation), lift(translation[None])[0]
        geometry, rotation, translation = self._geometry(v, inflation, core)
        if key not in self._cache:
            self._cache[key] = (v.copy(), geometry)
        return geometry, rotation, translation


def rigid_fit(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation R and translation t that best map ``reference`` onto ``points`` (Kabsch), rows as points."""
    centre_r, centre_p = reference.mean(axis=0), points.mean(axis=0)
    u, _, vt = np.linalg.svd((reference - centre_r).T @ (points - centre_p))
    flip = np.eye(len(centre_r))
    flip[-1, -1] = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ flip @ u.T
    return rotation, centre_p - rotation @ centre_r


def translation_fit(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The translation that best maps ``reference`` onto ``points`` (rows as points), with the identity."""
    return np.eye(reference.shape[1]), points.mean(axis=0) - reference.mean(axis=0)


def _as_3d(rotation: np.ndarray) -> np.ndarray:
    if rotation.shape == (3, 3):
        return rotation
    out = np.eye(3)
    out[:2, :2] = rotation
    return out


def convex(coal, points: np.ndarray):
    """A Coal ``Convex`` from points, triangulated by scipy (``embedding.hull_triangles``)."""
    vertices, triangles = hull_triangles(points)
    vec = coal.StdVec_Vec3s()
    for p in vertices:
        vec.append(np.asarray(p, float))
    tris = coal.StdVec_Triangle()
    for a, b, c in triangles:
        tris.append(coal.Triangle(int(a), int(b), int(c)))
    return coal.Convex(vec, tris)


@hookimpl
def sephyr_register_broad_phase_backends(register):
    register.add(CoalBroadPhase)
