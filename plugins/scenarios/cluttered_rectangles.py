"""Cluttered 2D scenes: ``obstacles`` rectangles, ``crossing`` of them on the straight start-goal line.

The paper's random environments leave the straight line mostly free; here
the straight-line initial guess runs through ``crossing`` rectangles (each
centred on the line, at fractions of its length spread over the middle
60 %), and the other rectangles fall anywhere in the workspace. Start and
goal are the paper's ten pairs (:func:`random_rectangles.start_goal`);
every rectangle keeps clear of both by the robot's radius plus ``margin``.
Seeded: same seed, pair and counts, same scene.
"""

from __future__ import annotations

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.options import Option, in_range
from sephyr.scene import MAX_OBSTACLES, Scene
from sephyr.shapes import Box, Circle, Primitives

from .random_rectangles import RandomRectangles, place_clear, start_goal


class ClutteredRectangles(Scenario):
    name = "cluttered_rectangles"
    summary = "m rectangles, c of them across the straight start-goal line (clutter for the initial guess), seeded"
    options = {
        "obstacles": Option(8, "int", "number of rectangles m", in_range(0, MAX_OBSTACLES)),
        "crossing": Option(3, "int", "how many of them the straight start-goal line crosses, c <= m", in_range(0, 50)),
        # the rest as the paper's environments declare them (the seed gives the whole scene here)
        **{
            key: RandomRectangles.options[key]
            for key in ("seed", "pair", "size_min", "size_max", "workspace", "margin", "max_tries")
        },
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.crossing > self.obstacles:
            raise ConfigError(
                "crossing", f"got {self.crossing} > obstacles = {self.obstacles}", accepted="crossing <= obstacles"
            )
        if not self.size_min <= self.size_max < self.workspace:
            raise ConfigError(
                "size_max",
                f"got size_min {self.size_min}, size_max {self.size_max}, workspace {self.workspace}",
                accepted="size_min <= size_max < workspace",
            )

    def rectangles(self, start: np.ndarray, goal: np.ndarray, clearance: float) -> list[Box]:
        rng = np.random.default_rng([self.seed, self.pair, self.obstacles, self.crossing])
        keep_out = Primitives.from_shapes([Circle(p, clearance + self.margin) for p in (start, goal)])
        line = np.linspace(0.2, 0.8, self.crossing + 2)[1:-1] if self.crossing else np.zeros(0)

        def propose(placed: int) -> Box:
            side = rng.uniform(self.size_min, self.size_max, size=2)
            if placed < self.crossing:  # on the line, jittered along it
                return Box(start + (line[placed] + rng.uniform(-0.05, 0.05)) * (goal - start), side)
            return Box(rng.uniform(side / 2, self.workspace - side / 2), side)

        return place_clear(self.obstacles, propose, keep_out, self.max_tries, "the start and goal")

    def build(self, robot: Robot) -> Scene:
        start, goal = start_goal(self.pair, self.workspace)
        info = {"seed": self.seed, "pair": self.pair, "n_obstacles": self.obstacles, "crossing": self.crossing}
        return Scene(start, goal, self.rectangles(start, goal, robot.clearance_radius()), 2, info)


@hookimpl
def sephyr_register_scenarios(register):
    register.add(ClutteredRectangles)
