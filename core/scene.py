"""The environment a robot plans in."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from sephyr.shapes import Primitives, Shape

from .errors import ConfigError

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
    """Start, goal (in the robot's terms) and obstacle primitives."""

    start: np.ndarray
    goal: np.ndarray
    obstacles: list[Shape]
    dim: int
    info: dict = field(default_factory=dict)  # scenario metadata (seed, pair, ...)

    @cached_property
    def obstacle_primitives(self) -> Primitives:
        return Primitives.from_shapes(self.obstacles)

    def to_dict(self) -> dict:
        return {
            "start": np.asarray(self.start).tolist(),
            "goal": np.asarray(self.goal).tolist(),
            "obstacles": [o.to_config() for o in self.obstacles],
            **self.info,
        }
