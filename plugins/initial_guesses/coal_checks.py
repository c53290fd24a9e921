"""A global search's validity checks through Coal's broad phase: one C++ query per state or motion.

A search asks one state or one motion at a time, a few thousand times, and a
numpy kernel pays its fixed cost of ~40 µs on every call; Coal answers the
same question in 6 µs (a state) to 11 µs (a disc's motion).  The obstacles are registered once in a
``DynamicAABBTreeCollisionManager`` (its bounding-volume tree finds the few
near the query); the robot's primitives are Coal geometries of its footprint
at the zero configuration, placed by each query's pose.

The question is "does every robot primitive keep ``clearance`` from every
obstacle?".  Coal's collision request decides it with its security margin
(a pair nearer than the margin collides); the robot's bounding box is grown by
the same margin, as the tree would otherwise skip pairs that are near but
apart.  Inflations enter as in :mod:`sephyr.plugins.broad_phase.coal`: points
and segments are spheres and capsules of their radius, a hull's inflation is
added to the margin (the obstacles are grouped by it, one tree each).  2D
polygons are prisms no taller than needed (``embedding``).  Coal decides each
pair with its narrow phase, to that phase's tolerances; the tests hold its
answers to sephyr's exact kernels at thousands of states and motions (the same
answer wherever the distance is not within 1e-9 m of the margin).
"""

from __future__ import annotations

import math

import numpy as np
from sephyr.interfaces import Robot
from sephyr.plugins.broad_phase.embedding import lift, rotation_z_to
from sephyr.scene import Scene
from sephyr.shapes import Primitives

_HULLS = ("box", "polygon")


class CoalChecks:
    """Validity of a planar robot's states (position or pose) and of a disc robot's straight motions."""

    def __init__(self, robot: Robot, scene: Scene, local: np.ndarray, pose: bool):
        import coal

        self._coal = coal
        self.pose = pose
        layout = robot.primitive_layout()
        obstacles = scene.obstacle_primitives
        self._trees, self._obstacle_objects = _obstacle_trees(coal, obstacles)  # the trees hold pointers only
        self.discs = all(core == "point" for core in layout.cores)
        # each robot primitive: its geometry, placement at the zero configuration, and the inflation it leaves out
        self._parts = [_robot_part(coal, local[j][layout.mask[j]], layout, j) for j in range(layout.n)]
        # a disc's sweep: one capsule each, lengthened for every motion (creating one costs more than the query)
        self._sweeps = []
        for radius in layout.inflation if self.discs else ():
            capsule = coal.Capsule(max(float(radius), 1e-12), 1.0)
            self._sweeps.append((capsule, coal.CollisionObject(capsule)))
        self._objects = []
        for geometry, rotation, _, _ in self._parts:
            obj = coal.CollisionObject(geometry)
            obj.setRotation(rotation)  # moved by each query: only its translation changes in position space
            self._objects.append(obj)
        self._callback = coal.CollisionCallBackDefault()
        self._data = self._callback.data  # references into the callback, held: each lookup is a binding call
        self._request, self._result = self._data.request, self._data.result
        self._request.num_max_contacts = 1

    def state(self, configuration, clearance: float) -> bool:
        """Whether the robot at ``configuration`` (x, y[, θ]) keeps ``clearance`` from every obstacle."""
        x, y = float(configuration[0]), float(configuration[1])
        if self.pose:
            c, s = math.cos(configuration[2]), math.sin(configuration[2])
            turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for obj, (_, rotation, centre, left_out) in zip(self._objects, self._parts, strict=True):
            if self.pose:  # the part's own placement, turned about the reference point, then moved
                obj.setRotation(turn @ rotation)
                obj.setTranslation(
                    np.array([c * centre[0] - s * centre[1] + x, s * centre[0] + c * centre[1] + y, centre[2]])
                )
            else:
                obj.setTranslation(np.array([centre[0] + x, centre[1] + y, centre[2]]))
            if not self._clear(obj, clearance + left_out):
                return False
        return True

    def motion(self, start: np.ndarray, end: np.ndarray, clearance: float) -> bool:
        """Whether a robot of discs translating from ``start`` to ``end`` (anything indexed by 0 and 1: OMPL's
        states too) keeps ``clearance`` at every instant: each disc sweeps the capsule of its two positions."""
        x0, y0, x1, y1 = float(start[0]), float(start[1]), float(end[0]), float(end[1])
        length = math.hypot(x1 - x0, y1 - y0)
        if length < 1e-12:
            return self.state((x0, y0), clearance)
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        rotation = np.array([[0.0, uy, ux], [0.0, -ux, uy], [1.0, 0.0, 0.0]])  # its z axis (a capsule's) along
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        for (capsule, obj), (_, _, centre, _) in zip(self._sweeps, self._parts, strict=True):
            capsule.halfLength = length / 2
            capsule.computeLocalAABB()
            obj.setRotation(rotation)
            obj.setTranslation(np.array([centre[0] + mx, centre[1] + my, 0.0]))
            if not self._clear(obj, clearance):
                return False
        return True

    def _clear(self, obj, margin: float) -> bool:
        data, request, result = self._data, self._request, self._result
        for inflation, tree in self._trees:
            need = margin + inflation
            obj.computeAABB()
            obj.getAABB().expand(need)  # in place: the tree's query box, grown as far as the margin reaches
            request.security_margin = need
            result.clear()
            data.done = False
            tree.collide(obj, self._callback)
            if result.isCollision():
                return False
        return True


def _obstacle_trees(coal, obstacles: Primitives) -> tuple[list[tuple[float, object]], list]:
    """One broad-phase tree per inflation that the obstacles' Coal geometry leaves out (hulls leave out theirs),
    and the collision objects, which the caller keeps alive (a tree holds pointers to them)."""
    boxes = _rectangles(obstacles)  # a map of many boxes: their frames at once
    groups: dict[float, list] = {}
    for l in range(obstacles.n):
        core, inflation = obstacles.cores[l], float(obstacles.inflation[l])
        if l in boxes:
            size, rotation, centre = boxes[l]
            geometry = coal.Box(size)
        else:
            geometry, rotation, centre = _geometry(coal, obstacles.vertices[l][obstacles.mask[l]], core, inflation)
        obj = coal.CollisionObject(geometry)
        obj.setRotation(rotation)
        obj.setTranslation(centre)
        obj.computeAABB()
        groups.setdefault(inflation if core in _HULLS else 0.0, []).append(obj)
    trees = []
    for inflation, objects in groups.items():
        tree = coal.DynamicAABBTreeCollisionManager()
        for obj in objects:
            tree.registerObject(obj)
        tree.setup()
        trees.append((inflation, tree))
    return trees, [obj for objects in groups.values() for obj in objects]


def _rectangles(primitives: Primitives) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The primitives of four vertices that are rectangles, counter-clockwise (sephyr's boxes), by index: their
    Coal box size (a prism as tall as ``embedding.hull_points`` makes it), rotation about z and centre."""
    vertices = primitives.vertices
    if primitives.n == 0 or vertices.shape[1] < 4:
        return {}
    v = vertices[:, :4]
    along, across = v[:, 1] - v[:, 0], v[:, 3] - v[:, 0]
    square = (along**2).sum(axis=1) + (across**2).sum(axis=1)
    scale = 1e-12 * (1.0 + np.abs(v).max(axis=(1, 2)))
    rectangle = (
        np.array([core in _HULLS for core in primitives.cores])
        & (primitives.mask.sum(axis=1) == 4)
        & (np.abs((along * across).sum(axis=1)) <= 1e-12 * square)
        & np.all(np.abs(v[:, 2] - (v[:, 1] + across)) <= scale[:, None], axis=1)
        & (along[:, 0] * across[:, 1] - along[:, 1] * across[:, 0] > 0)  # counter-clockwise
    )
    half_height = 2.0 * np.ptp(v, axis=1).max(axis=1) + 1.0  # GJK dislikes tall prisms (embedding)
    sizes = np.column_stack([np.hypot(*along.T), np.hypot(*across.T), 2.0 * half_height])
    c, s = (along / np.maximum(sizes[:, :1], 1e-300)).T
    rotations = np.zeros((len(v), 3, 3))
    rotations[:, 0, 0], rotations[:, 0, 1], rotations[:, 1, 0], rotations[:, 1, 1], rotations[:, 2, 2] = c, -s, s, c, 1
    centres = np.column_stack([v.mean(axis=1), np.zeros(len(v))])
    return {int(l): (sizes[l], rotations[l], centres[l]) for l in np.nonzero(rectangle)[0]}


def _robot_part(coal, vertices: np.ndarray, layout: Primitives, j: int) -> tuple:
    """Robot primitive ``j``'s geometry, its rotation and centre at the zero configuration, and the inflation its
    geometry leaves out (a hull's)."""
    core, inflation = layout.cores[j], float(layout.inflation[j])
    geometry, rotation, centre = _geometry(coal, vertices, core, inflation)
    return geometry, rotation, centre, inflation if core in _HULLS else 0.0


def _geometry(coal, vertices: np.ndarray, core: str, inflation: float) -> tuple:
    """A 2D primitive's Coal geometry (its real vertices), with the rotation and centre that place it."""
    v = lift(vertices)
    if core == "point" or (core == "segment" and np.linalg.norm(v[1] - v[0]) < 1e-12):
        return coal.Sphere(max(inflation, 1e-12)), np.eye(3), v[0]
    if core == "segment":
        return (
            coal.Capsule(max(inflation, 1e-12), float(np.linalg.norm(v[1] - v[0]))),
            rotation_z_to(v[1] - v[0]),
            (v[0] + v[1]) / 2,
        )
    one = Primitives(vertices[None], np.ones((1, len(vertices)), dtype=bool), np.array([inflation]), (core,))
    if rectangle := _rectangles(one).get(0):
        size, rotation, centre = rectangle
        return coal.Box(size), rotation, centre
    return _prism(coal, vertices, 2.0 * float(np.ptp(v, axis=0).max()) + 1.0), np.eye(3), np.zeros(3)


def _prism(coal, polygon: np.ndarray, half_height: float):
    """A convex polygon (counter-clockwise) extruded to ±half_height, triangulated directly (no qhull)."""
    keep = np.r_[True, np.any(np.abs(np.diff(polygon, axis=0)) > 0, axis=1)]
    polygon = polygon[keep]
    if len(polygon) > 1 and np.all(polygon[-1] == polygon[0]):
        polygon = polygon[:-1]
    n = len(polygon)
    points = coal.StdVec_Vec3s()
    for z in (-half_height, half_height):
        for x, y in polygon:
            points.append(np.array([x, y, z]))
    triangles = coal.StdVec_Triangle()
    for i in range(1, n - 1):
        triangles.append(coal.Triangle(n, n + i, n + i + 1))  # top, seen from above counter-clockwise
        triangles.append(coal.Triangle(0, i + 1, i))  # bottom
    for i in range(n):
        k = (i + 1) % n
        triangles.append(coal.Triangle(i, k, n + k))  # sides, outward
        triangles.append(coal.Triangle(i, n + k, n + i))
    return coal.Convex(points, triangles)
