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

from .embedding import hull_mesh, lift, rotation_z_to, unmodelled_inflation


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
            else:  # an obstacle translates (a moving box is a new obstacle set, of new indices, at every time)
                key = ("obstacle-hull", core, inflation, translation_key(vertices))
                if len(self._cache) > MOST_CACHED:  # a long study meets ever new obstacles: start afresh
                    self._cache.clear()
                self._obstacle_geometry[l] = self._moved_hulls(key, vertices[None], inflation, core, translation_fit)[0]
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
        return convex(coal, *hull_mesh(vertices, self.prism_half_height)), np.eye(3), np.zeros(3)

    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        return self.distances_of_every_pair(robot, obstacles)

    def distances_of(self, robot: Primitives, obstacles: Primitives, pairs) -> np.ndarray:
        coal = self._coal
        placed = {}  # (geometry, transform) of each obstacle the pairs name, built once per call
        for l in np.unique(pairs[2]).tolist():
            g_o, R_o, t_o = self._obstacle(obstacles, l)
            placed[l] = (g_o, coal.Transform3s(R_o, t_o))
        posed = self._robot_poses(robot, pairs[0], pairs[1])
        out = np.empty(len(pairs[0]))
        result = coal.DistanceResult()
        for i, (k, j, l) in enumerate(zip(*(a.tolist() for a in pairs), strict=True)):
            g_r, T_robot = posed[k, j]
            g_o, T_obstacle = placed[l]
            result.clear()
            out[i] = coal.distance(g_r, T_robot, g_o, T_obstacle, self._request, result)
        # a hull's inflation is not in its Coal geometry (spheres and capsules carry theirs): growing a convex set
        # by r lowers its signed distance to any convex set by exactly r, penetrating or not
        return out - unmodelled_inflation(robot)[pairs[1]] - unmodelled_inflation(obstacles)[pairs[2]]

    def _robot_poses(self, robot: Primitives, k: np.ndarray, j: np.ndarray) -> dict:
        """(geometry, transform) of every robot primitive j at every sample k the pairs name, by (k, j).

        A hull primitive's poses are fitted all at once (one batched Kabsch per primitive and call, not one SVD a
        pose: those took a third of a profiled Panda solve; batched, the Panda's link-box distances cost 0.3x).
        """
        coal = self._coal
        poses = {}
        unique = np.unique(np.stack([j, k]), axis=1)  # primitive-major: one batch per primitive
        for jj in np.unique(unique[0]).tolist():
            ks = unique[1][unique[0] == jj]
            core, inflation = robot.cores[jj], float(robot.inflation[jj])
            v = robot.vertices[ks, jj][:, robot.mask[jj]]
            if core in ("point", "segment"):
                placed = [self._robot_geometry(robot, jj, vk) for vk in v]
            else:
                placed = self._moved_hulls(
                    ("robot-hull", jj, v.shape[1:], inflation, core), v, inflation, core, rigid_fit
                )
            for kk, (geometry, rotation, translation) in zip(ks.tolist(), placed, strict=True):
                poses[kk, jj] = (geometry, coal.Transform3s(rotation, translation))
        return poses

    def _robot_geometry(self, robot: Primitives, j: int, v: np.ndarray):
        """A point's or a segment's geometry and placement (``v``: its real vertices)."""
        core = robot.cores[j]
        if core == "point":
            key = ("robot-sphere", float(robot.inflation[j]))
            if key not in self._cache:
                self._cache[key] = self._coal.Sphere(max(float(robot.inflation[j]), 1e-12))
            return self._cache[key], np.eye(3), lift(v)[0]
        a, b = lift(v)[:2]
        length = round(float(np.linalg.norm(b - a)), 12)
        key = ("robot-capsule", float(robot.inflation[j]), length)
        if key not in self._cache:
            self._cache[key] = self._coal.Capsule(max(float(robot.inflation[j]), 1e-12), max(length, 1e-12))
        return self._cache[key], rotation_z_to(b - a) if length > 1e-12 else np.eye(3), (a + b) / 2

    def _moved_hulls(self, key: tuple, v: np.ndarray, inflation: float, core: str, fit) -> list[tuple]:
        """Hull primitives' Coal geometry, built once per ``key``: a later set that ``fit`` maps it onto moves it.

        ``v`` (n, vertices, d): the same primitive's sets.  A footprint that
        turns, or an arm's link mesh, is the same body at every sample
        (``rigid_fit``), a moving obstacle the same at every certified time
        (``translation_fit``); building a hull (qhull) cost 1-2.5 ms a pose.  A
        set the fit misses by more than 1e-9 of the body's size (a swept hull, a
        body that deforms, another scene's obstacle) gets a hull of its own.
        """
        built = None
        if key not in self._cache:
            built = self._geometry(v[0], inflation, core)
            self._cache[key] = (v[0].copy(), built[0])
        reference, geometry = self._cache[key]
        rotation, translation = fit(reference, v)
        moved = np.einsum("vd,ned->nve", reference, rotation) + translation[:, None, :]
        scale = np.maximum(1.0, np.abs(v).max(axis=(1, 2)))
        fits = np.abs(moved - v).max(axis=(1, 2)) <= 1e-9 * scale
        placed = [
            (geometry, _as_3d(rotation[i]), lift(translation[i][None])[0])
            if fits[i]
            else self._geometry(v[i], inflation, core)
            for i in range(len(v))
        ]
        if built is not None:  # the reference itself: placed as built, not by its fit to itself
            placed[0] = built
        return placed


#: geometries the cache holds at most (an obstacle hull costs a few kB)
MOST_CACHED = 4096


def translation_key(vertices: np.ndarray) -> bytes:
    """The same for a vertex set and its translations: the vertices about their mean, to 1e-7. A hint only: two
    sets that share it share a hull only where :func:`translation_fit` maps one onto the other (to 1e-9)."""
    return (np.round(vertices - vertices.mean(axis=0), 7) + 0.0).tobytes()  # + 0.0: no -0.0 in the key


def rigid_fit(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations R (n, d, d) and translations t (n, d) that best map ``reference`` (v, d) onto each of ``points``
    (n, v, d), rows as points (Kabsch, batched)."""
    centre_r, centre_p = reference.mean(axis=0), points.mean(axis=1)
    u, _, vt = np.linalg.svd(np.einsum("vd,nve->nde", reference - centre_r, points - centre_p[:, None, :]))
    v_ut = np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)
    flip = np.broadcast_to(np.eye(reference.shape[1]), v_ut.shape).copy()
    sign = np.sign(np.linalg.det(v_ut))
    flip[:, -1, -1] = np.where(sign == 0, 1.0, sign)
    rotation = np.swapaxes(vt, 1, 2) @ flip @ np.swapaxes(u, 1, 2)
    return rotation, centre_p - np.einsum("nde,e->nd", rotation, centre_r)


def translation_fit(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The identity and the translations that best map ``reference`` (v, d) onto each of ``points`` (n, v, d)."""
    d = reference.shape[1]
    return np.broadcast_to(np.eye(d), (len(points), d, d)), points.mean(axis=1) - reference.mean(axis=0)


def _as_3d(rotation: np.ndarray) -> np.ndarray:
    if rotation.shape == (3, 3):
        return rotation
    out = np.eye(3)
    out[:2, :2] = rotation
    return out


def convex(coal, vertices: np.ndarray, triangles: np.ndarray):
    """A Coal ``Convex`` from a hull's vertices and outward triangles (``embedding.hull_mesh``)."""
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
