"""The environment a robot plans in."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from sephyr.shapes import Primitives, Shape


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
