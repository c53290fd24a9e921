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
