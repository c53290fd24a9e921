"""The scene a robot plans in (start, goal, obstacles and how they move), and the checks of a scene made in Python."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import ConfigError
from .motion import Motion
from .shapes import Primitives, Shape
from .shapes.shapes import MAX_COORDINATE, as_numbers

MAX_OBSTACLES = 20_000
"""Most obstacles a scene may have. The engine keeps a plane for every pair (measured with a plane budget,
N = 120: 10 000 rectangles build in 9.8 s and peak at 628 MB, 20 000 in 18 s and 1.2 GB; docs/scaling.md);
beyond this a solve is better served by a scenario that keeps only the obstacles near the path."""


def check_obstacle_count(n: int) -> None:
    """A ConfigError when a scene would have more than :data:`MAX_OBSTACLES` obstacles."""
    if n > MAX_OBSTACLES:
        raise ConfigError("scenario.obstacles", f"{n} obstacles", accepted=f"at most {MAX_OBSTACLES} a scene")


@dataclass
class Scene:
    """Start, goal (in the robot's terms) and obstacle primitives, and how the obstacles move.

    ``obstacles`` are where they are at time 0; ``motions`` (one per
    obstacle, None for one that stands still; empty: none moves) displace
    them over time (:mod:`sephyr.motion`).  ``time`` is the clock at the
    trajectory's first sample: a re-plan at time t sees the obstacles where
    they are then.
    """

    start: np.ndarray
    goal: np.ndarray
    obstacles: list[Shape]
    dim: int
    info: dict = field(default_factory=dict)  # scenario metadata (seed, pair, ...)
    motions: list[Motion | None] = field(default_factory=list)
    time: float = 0.0

    @cached_property
    def obstacle_primitives(self) -> Primitives:
        return Primitives.from_shapes(self.obstacles)

    @property
    def moving(self) -> bool:
        return any(m is not None for m in self.motions)

    def displacements(self, times) -> np.ndarray:
        """(T, No, d): how far each obstacle has moved at the trajectory times ``times`` (from ``self.time``)."""
        t = self.time + np.atleast_1d(np.asarray(times, dtype=float))
        out = np.zeros((len(t), len(self.obstacles), self.dim))
        for l, motion in enumerate(self.motions):
            if motion is not None:
                out[:, l] = motion.displacement(t)
        return out

    def obstacle_vertices_at(self, times) -> np.ndarray:
        """(T, No, v, d): the obstacle primitives' vertices at the trajectory times ``times``."""
        return self.obstacle_primitives.vertices[None] + self.displacements(times)[:, :, None, :]

    def to_dict(self) -> dict:
        obstacles = [o.to_config() for o in self.obstacles]
        for table, motion in zip(obstacles, self.motions, strict=False):
            if motion is not None:
                table.update(motion.to_config())
        out = {
            "start": np.asarray(self.start).tolist(),
            "goal": np.asarray(self.goal).tolist(),
            "obstacles": obstacles,
            **self.info,
        }
        if self.time:
            out["time"] = float(self.time)
        return out


def check_scene_limits(scene: Scene) -> None:
    """Start, goal and obstacles finite and within the geometry layer's range (±1e6), at most MAX_OBSTACLES
    obstacles (a scene built in Python, not from a config, has been checked by nothing else)."""
    check_obstacle_count(len(scene.obstacles))
    for key in ("start", "goal"):
        value = endpoint(getattr(scene, key), f"scenario.{key}")
        if not np.all(np.isfinite(value)) or np.abs(value).max(initial=0.0) > MAX_COORDINATE:
            raise ConfigError(
                f"scenario.{key}",
                f"got {value.tolist()}",
                accepted=f"finite numbers within ±{MAX_COORDINATE:g} (metres, or the robot's joint units)",
            )
    for i, shape in enumerate(scene.obstacles):
        extent = np.abs(shape.vertices).max(initial=0.0) + shape.inflation
        if not math.isfinite(extent) or extent > MAX_COORDINATE:
            raise ConfigError(
                f"scenario.obstacles[{i}]",
                f"a {shape.kind} reaching {extent:.4g} m from the origin",
                accepted=f"obstacles within ±{MAX_COORDINATE:g} m",
            )


def endpoint(value, key: str) -> np.ndarray:
    """A start or goal as a vector of numbers, or a ConfigError naming ``key``."""
    try:
        arr = as_numbers(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(key, f"got {value!r:.60}: {exc}", accepted="a list of numbers") from None
    if arr.ndim != 1:
        raise ConfigError(key, f"got an array of shape {arr.shape}", accepted="a list of numbers")
    return arr


def check_obstacles(obstacles) -> list[Shape]:
    """``obstacles`` as a list of shapes, or a ConfigError naming the first that is not one."""
    if isinstance(obstacles, str | bytes | Mapping) or not isinstance(obstacles, Sequence):
        raise ConfigError("obstacles", f"got {type(obstacles).__name__}", accepted="a list of sephyr.shapes shapes")
    for i, shape in enumerate(obstacles):
        if not isinstance(shape, Shape):
            raise ConfigError(
                f"obstacles[{i}]",
                f"got {shape!r:.60}",
                accepted="a shape (sephyr.shapes.Circle, Box, Polygon, ...; or shape_from_config of a config table)",
            )
    dims = {shape.dim for shape in obstacles}
    if len(dims) > 1:
        raise ConfigError("obstacles", f"mixes dimensions {sorted(dims)}", accepted="obstacles of one dimension")
    return list(obstacles)


def scene_signature(scene: Scene) -> tuple:
    """What a built NLP fixes about a scene: sizes of start and goal, obstacle count, vertex layout and kinds."""
    o = scene.obstacle_primitives
    return (
        np.asarray(scene.start).shape,
        np.asarray(scene.goal).shape,
        scene.dim,
        o.vertices.shape,
        o.mask.tobytes(),
        o.cores,
        tuple(m is not None for m in scene.motions) if scene.moving else (),  # which obstacles move
    )
