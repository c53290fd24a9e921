"""Start, goal and obstacles written out in the config."""

from __future__ import annotations

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.motion import MOTION_KEYS, motion_from_config
from sephyr.options import Option
from sephyr.scene import Scene, check_obstacle_count
from sephyr.shapes import shape_from_config


class ExplicitScenario(Scenario):
    name = "explicit"
    summary = "start, goal and a list of obstacle shapes given in the TOML"
    options = {
        "start": Option(type="vector", doc="start of the robot (for holonomic2d: [x, y])"),
        "goal": Option(type="vector", doc="goal of the robot (for holonomic2d: [x, y])"),
        "obstacles": Option(
            [],
            "list",
            "obstacle tables: {shape = 'box'|'circle'|'polygon'|'capsule'|'sphere'|'polytope', ...}, where they are "
            "at time 0; a moving one adds velocity = [vx, vy] (m/s) or waypoints = [[t, dx, dy], ...] "
            "(displacements, linear between the times: docs/moving.md)",
        ),
        "time": Option(0.0, "float", "the clock at the trajectory's first sample (a re-plan's: where obstacles are)"),
    }

    def __init__(self, **options):
        super().__init__(**options)
        self.start = np.asarray(self.start, dtype=float)
        self.goal = np.asarray(self.goal, dtype=float)
        check_obstacle_count(len(self.obstacles))  # before reading them: a huge list must fail at once
        self.shapes, self.motions = [], []
        for i, table in enumerate(self.obstacles):
            key = f"scenario.obstacles[{i}]"
            shape_table = {k: v for k, v in table.items() if k not in MOTION_KEYS} if isinstance(table, dict) else table
            shape = shape_from_config(shape_table, key)
            self.shapes.append(shape)
            self.motions.append(motion_from_config(table, key, shape.dim))
        dims = {s.dim for s in self.shapes}
        if len(dims) > 1:
            raise ConfigError(
                "scenario.obstacles", f"mixes {sorted(dims)}-dimensional shapes", accepted="shapes of one dimension"
            )

    def build(self, robot: Robot) -> Scene:
        dim = self.shapes[0].dim if self.shapes else robot.dim
        motions = list(self.motions) if any(m is not None for m in self.motions) else []
        return Scene(self.start, self.goal, list(self.shapes), dim, motions=motions, time=self.time)


@hookimpl
def sephyr_register_scenarios(register):
    register.add(ExplicitScenario)
