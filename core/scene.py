"""The environment a robot plans in."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from sephyr.shapes import Primitives, Shape

from .errors import ConfigError
from .motion import Motion

MAX_OBSTACLES = 2000
"""Most obstacles a scene may have. Building the NLP is linear in them (measured: 1 000 circles build in
6 s with N = 30, 10 000 took 77 s); beyond this a solve is better served by a scenario that keeps only the
obstacles near the path."""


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
