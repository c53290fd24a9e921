"""Rectangles that cross the robot's path at constant velocity: a scene for moving obstacles and re-planning.

The robot goes from (0, W/2) to (W, W/2).  ``obstacles`` axis-aligned
rectangles (sides uniform in [size_min, size_max]) sit at abscissae spread
along the path, clear of the start and goal by ``end_clearance``; each moves
perpendicular to the path, alternately up and down, at a speed uniform in
[speed_min, speed_max], timed to cross the straight line at a time uniform in
[cross_min, cross_max] seconds.  Seeded: the same options give the same scene.
"""

from __future__ import annotations

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.motion import Motion
from sephyr.options import Option, in_range, non_negative, positive
from sephyr.scene import MAX_OBSTACLES, Scene
from sephyr.shapes import Box

from .random_rectangles import RandomRectangles


class CrossingRectangles(Scenario):
    name = "crossing_rectangles"
    summary = "m rectangles crossing the straight path at constant velocity, seeded (moving obstacles)"
    options = {
        "obstacles": Option(4, "int", "number of rectangles m", in_range(0, MAX_OBSTACLES)),
        "seed": Option(0, "int", "scene seed", in_range(0, 2**63 - 1)),
        "workspace": Option(10.0, "float", "the path runs from (0, W/2) to (W, W/2)", positive),
        # the rectangles' sides as the paper's environments declare them
        **{key: RandomRectangles.options[key] for key in ("size_min", "size_max")},
        "speed_min": Option(0.2, "float", "slowest obstacle (m/s)", non_negative),
        "speed_max": Option(0.6, "float", "fastest obstacle (m/s)", non_negative),
        "cross_min": Option(1.0, "float", "earliest time an obstacle's centre crosses the path (s)", non_negative),
        "cross_max": Option(8.0, "float", "latest such time (s)", non_negative),
        "end_clearance": Option(
            1.5, "float", "no obstacle centre within this of the start's or goal's abscissa", positive
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        for low, high in (("size_min", "size_max"), ("speed_min", "speed_max"), ("cross_min", "cross_max")):
            if getattr(self, high) < getattr(self, low):
                raise ConfigError(
                    high, f"got {getattr(self, high)} < {low} = {getattr(self, low)}", accepted=f"{high} >= {low}"
                )
        if 2 * self.end_clearance >= self.workspace:
            raise ConfigError(
                "end_clearance",
                f"got {self.end_clearance} with workspace {self.workspace}",
                accepted="less than half the workspace",
            )

    def build(self, robot: Robot) -> Scene:
        rng = np.random.default_rng([self.seed, self.obstacles])
        W, m = self.workspace, self.obstacles
        lane = W / 2
        xs = np.linspace(self.end_clearance, W - self.end_clearance, m) if m > 1 else np.array([W / 2])
        shapes, motions = [], []
        for i, x in enumerate(xs):
            size = rng.uniform(self.size_min, self.size_max, 2)
            speed = rng.uniform(self.speed_min, self.speed_max)
            t_cross = rng.uniform(self.cross_min, self.cross_max)
            direction = 1.0 if i % 2 == 0 else -1.0  # alternately upwards and downwards
            shapes.append(Box([x, lane - direction * speed * t_cross], size))
            motions.append(Motion(velocity=np.array([0.0, direction * speed])))
        info = {"seed": self.seed, "n_obstacles": m}
        return Scene(np.array([0.0, lane]), np.array([W, lane]), shapes, 2, info, motions if m else [])


@hookimpl
def sephyr_register_scenarios(register):
    register.add(CrossingRectangles)
