"""Which samples one hyperplane constrains: one sample, or both ends of an interval (swept).

A formulation holds one hyperplane per *slot*, robot primitive and obstacle
primitive.  :class:`SampleSlots` (the paper) has a slot per sample: the robot
is kept clear at the samples only, and may cut through an obstacle between
two.  :class:`SweptSlots` has a slot per interval k → k+1 whose robot
primitive is the convex hull of the primitive at both ends (for a circle or
sphere: a capsule), constrained at the vertices of both ends.  A hyperplane
that keeps both ends' vertices on the robot's side keeps every convex
combination there, so a robot that moves straight within an interval (the
holonomic robot) is collision-free in continuous time, not just at the
samples.  The hyperplane classifiers, filters and broad phase see the hull as
one more primitive and apply unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .options import Option
from .shapes import Primitives

BETWEEN_SAMPLES = Option(
    "auto",
    "str",
    "what the hyperplanes keep clear: 'samples' (the paper: only the samples), 'swept' (the hull of each "
    "interval's two ends: collision-free between samples for robots that move straight), 'auto' (swept for "
    "such robots, else samples)",
    choices=("auto", "samples", "swept"),
)
"""The option both built-in formulations declare (``formulation.between_samples``)."""

#: the core of a primitive's hull over an interval, for the cores whose hull is again a core the kernels know
_SWEPT_CORE = {"point": "segment"}


@dataclass(frozen=True)
class SampleSlots:
    """One slot per sample (the paper's formulation)."""

    swept = False

    def count(self, n_samples: int) -> int:
        return n_samples

    def layout(self, robot: Primitives) -> Primitives:
        return robot

    def vertices(self, sample_vertices: np.ndarray) -> np.ndarray:
        """Slot vertices from robot vertices at every sample (K, Nr, v, d)."""
        return sample_vertices

    def samples(self, slot: int) -> tuple[int, ...]:
        """The samples whose robot vertices the hyperplanes of ``slot`` constrain."""
        return (slot,)

    def penetration_vertices(self, vertices: np.ndarray, obstacle_centroids: np.ndarray) -> np.ndarray:
        """What the in-collision classifier separates for penetrating pairs (P, v, d): the primitive itself."""
        return vertices

    def moving_obstacles(self, scene, sample_times: np.ndarray) -> Primitives:
        """Each slot's obstacles, (K, No, v, d): where they are at the sample's time."""
        o = scene.obstacle_primitives
        K = len(sample_times)
        return Primitives(
            scene.obstacle_vertices_at(sample_times), np.broadcast_to(o.mask, (K,) + o.mask.shape), o.inflation, o.cores
        )

    def obstacle_points(self, scene, sample_times: np.ndarray) -> np.ndarray:
        """Each slot's obstacle points for constraints (K, No, v, d): the vertices at the sample's time."""
        return scene.obstacle_vertices_at(sample_times)


@dataclass(frozen=True)
class SweptSlots:
    """One slot per interval k → k+1: the hull of the robot primitive at both ends."""

    swept = True

    def count(self, n_samples: int) -> int:
        return n_samples - 1

    def layout(self, robot: Primitives) -> Primitives:
        return Primitives(
            np.concatenate([robot.vertices, robot.vertices], axis=-2),
            np.concatenate([robot.mask, robot.mask], axis=-1),
            robot.inflation,
            tuple(_SWEPT_CORE[c] for c in robot.cores),
        )

    def vertices(self, sample_vertices: np.ndarray) -> np.ndarray:
        """(K − 1, Nr, 2v, d): vertices at sample k, then at sample k + 1."""
        return np.concatenate([sample_vertices[:-1], sample_vertices[1:]], axis=-2)

    def samples(self, slot: int) -> tuple[int, ...]:
        return (slot, slot + 1)

    def moving_obstacles(self, scene, sample_times: np.ndarray) -> Primitives:
        """Each interval's obstacles, (K − 1, No, 2v, d): the hull of each at both ends of the interval.

        An obstacle that translates linearly over the interval stays in that
        hull, and the robot in its own (:meth:`layout`): a plane between the
        two keeps them apart at every instant, not only at the samples.  A
        circle's hull is a capsule (core ``segment``), a polygon's the polygon
        swept along the displacement (the Minkowski sum with a segment, in
        counter-clockwise order; vertices repeated where the sweep adds none
        are masked).  2D circles and polygons only, and motions whose velocity
        is constant within every interval.
        """
        o = scene.obstacle_primitives
        check_sweepable(scene, sample_times)
        at = scene.obstacle_vertices_at(sample_times)  # (K, No, v, d)
        start, delta = at[:-1], at[1:, :, :1] - at[:-1, :, :1]  # a translation: one displacement per obstacle
        S, No, v, d = start.shape
        vertices = np.empty((S, No, 2 * v, d))
        mask = np.zeros((S, No, 2 * v), dtype=bool)
        cores = []
        for l, core in enumerate(o.cores):
            if core == "point":
                vertices[:, l, :2] = np.concatenate([start[:, l, :1], start[:, l, :1] + delta[:, l]], axis=1)
                vertices[:, l, 2:] = vertices[:, l, 1:2]
                mask[:, l, :2] = True
                cores.append("segment")
            else:
                vertices[:, l], mask[:, l] = _swept_polygon(start[:, l], o.mask[l], delta[:, l, 0])
                cores.append("polygon")
        return Primitives(vertices, mask, o.inflation, tuple(cores))

    def obstacle_points(self, scene, sample_times: np.ndarray) -> np.ndarray:
        """Each interval's obstacle points for constraints (K − 1, No, 2v, d): the vertices at both ends."""
        check_sweepable(scene, sample_times)
        at = scene.obstacle_vertices_at(sample_times)
        return np.concatenate([at[:-1], at[1:]], axis=2)

    def penetration_vertices(self, vertices: np.ndarray, obstacle_centroids: np.ndarray) -> np.ndarray:
        """For penetrating pairs: the point of each interval's segment nearest the obstacle's centroid, twice.

        The LS-SVM of a segment that tunnels through an obstacle (robot labels
        at both ends, obstacle labels between them) has a normal near zero and
        of arbitrary direction; adjacent intervals then get opposing planes
        and Ipopt reports local infeasibility (measured: 3 of the 4 scenes of
        the tests whose straight-line guess crosses an obstacle).  The LS-SVM
        of the segment's deepest point pushes the interval out of the
        obstacle the way the paper's sample-wise LS-SVM pushes a sample.  A
        segment through the centroid itself (a symmetric tunnel, where no side
        is preferred) is moved off it by a millimetre to the left of its
        direction, so that all its intervals choose the same side.
        """
        start, end = vertices[:, 0], vertices[:, -1]
        along = end - start
        t = ((obstacle_centroids - start) * along).sum(axis=1) / np.maximum((along * along).sum(axis=1), 1e-300)
        deepest = start + np.clip(t, 0.0, 1.0)[:, None] * along
        centred = np.sqrt(((deepest - obstacle_centroids) ** 2).sum(axis=1)) < 1e-9
        if centred.any():
            deepest[centred] += 1e-3 * _left_of(along[centred])
        return np.repeat(deepest[:, None, :], vertices.shape[1], axis=1)


def check_sweepable(scene, sample_times: np.ndarray) -> None:
    """Swept slots of moving obstacles: 2D circles or polygons, each moving linearly within every interval."""
    if scene.dim != 2:
        raise ConfigError(
            "formulation.between_samples",
            "swept hyperplanes with moving obstacles are 2D only",
            accepted="'samples' for 3D scenes with moving obstacles",
        )
    if any(
        m is not None and c == "segment" for c, m in zip(scene.obstacle_primitives.cores, scene.motions, strict=False)
    ):
        raise ConfigError(
            "formulation.between_samples",
            "a moving capsule's hull over an interval is no primitive sephyr classifies",
            accepted="'samples', or circles and polygons for the moving obstacles",
        )
    t = scene.time + np.asarray(sample_times, dtype=float)
    for l, motion in enumerate(scene.motions):
        inside = [b for b in (motion.breakpoints() if motion else ()) if np.any((t[:-1] < b) & (b < t[1:]))]
        if inside:
            raise ConfigError(
                f"scenario.obstacles[{l}].waypoints",
                f"the velocity changes at t = {inside[0]:g} s, inside a sample interval: its hull over the interval "
                "would not hold the obstacle",
                accepted="waypoint times on the sample grid, or formulation.between_samples = 'samples'",
            )


def _swept_polygon(vertices: np.ndarray, mask: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A convex polygon (S, v, 2), counter-clockwise, swept by ``delta`` (S, 2): (S, 2v, 2) and its mask.

    Walking the polygon, vertex i is followed by itself moved by ``delta``
    where its outgoing edge faces the motion and was not facing it before,
    and preceded by the moved copy where it stops facing it: the hull's
    boundary in order.  Copies the sweep does not add are masked (and keep
    the previous vertex, so they make zero-length edges the kernels skip).
    """
    v = vertices.shape[1]
    r = int(mask.sum())
    i = np.arange(v)
    nxt = np.where(i + 1 < r, i + 1, 0)
    prv = np.where(i > 0, i - 1, r - 1)
    e_next = vertices[:, nxt] - vertices
    e_prev = vertices - vertices[:, prv]

    def facing(e):  # the outward normal (ey, −ex) of a counter-clockwise edge points along the motion
        return e[..., 1] * delta[:, None, 0] - e[..., 0] * delta[:, None, 1] > 0

    f_prev, f_next = facing(e_prev), facing(e_next)
    moved = vertices + delta[:, None, :]
    first = np.where(f_prev[..., None], moved, vertices)
    second = np.where(f_next[..., None], moved, vertices)
    out = np.stack([first, second], axis=2).reshape(vertices.shape[0], 2 * v, 2)
    keep = np.stack([np.ones_like(f_prev), f_prev != f_next], axis=2).reshape(vertices.shape[0], 2 * v)
    keep[:, 2 * r :] = False
    out[:, 2 * r :] = out[:, 2 * r - 1 : 2 * r]  # padding repeats the last vertex
    return out, keep  # a masked copy equals the vertex before it: a zero-length edge, which the kernels skip


def _left_of(direction: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each direction (P, d): 2D its left, 3D its cross product with z (or x)."""
    if direction.shape[1] == 2:
        side = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    else:
        side = np.cross(direction, [0.0, 0.0, 1.0])
        flat = np.sqrt((side**2).sum(axis=1)) < 1e-12
        side[flat] = np.cross(direction[flat], [1.0, 0.0, 0.0])
    norm = np.sqrt((side**2).sum(axis=1))
    side[norm < 1e-12] = np.eye(direction.shape[1])[1]  # a robot at rest on the centroid: any side
    return side / np.sqrt((side**2).sum(axis=1))[:, None]


Slots = SampleSlots | SweptSlots


def slots_for(between_samples: str, robot, key: str = "formulation.between_samples") -> Slots:
    """The slots ``between_samples`` asks for, for ``robot`` (a :class:`~sephyr.interfaces.Robot`)."""
    cores = robot.primitive_layout().cores
    sweepable = all(c in _SWEPT_CORE for c in cores)
    if between_samples == "samples" or (between_samples == "auto" and not (sweepable and robot.moves_straight)):
        return SampleSlots()
    if not sweepable:
        bad = sorted({c for c in cores if c not in _SWEPT_CORE})
        raise ConfigError(
            key,
            f"robot {robot.name!r} has {', '.join(bad)} primitives, whose hull over an interval sephyr "
            "cannot yet classify and certify as one primitive",
            accepted="'samples' (certify.between_samples = 'fail' then refuses trajectories that cut through "
            "obstacles between samples) or a robot of circles/spheres",
        )
    return SweptSlots()
