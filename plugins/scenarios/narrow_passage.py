"""Two rooms joined by one door: a wall across a closed corridor, a gap in it, clutter on both sides.

The map is ``length`` x ``height`` m between two long walls (y = 0 and y = height); a wall of ``wall``
thickness stands across it at x = length / 2 with a door ``gap`` wide, its centre at a seeded height.  The
robot goes from (1, height / 2) to (length - 1, height / 2), so the straight line meets the wall unless the
door happens to be on it; ``clutter`` rectangles (sides in [size_min, size_max]) stand anywhere else, clear of
the start, the goal and the door's approach by the robot's radius plus ``margin``.  Seeded: the same options,
the same scene.  Any 2D robot: start and goal are positions.
"""

from __future__ import annotations

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.options import Option, in_range, non_negative, positive, positive_length
from sephyr.scene import Scene
from sephyr.shapes import Box, Circle, Primitives

from .random_rectangles import place_clear


class NarrowPassage(Scenario):
    name = "narrow_passage"
    summary = "two rooms joined by one door of a given width, seeded clutter: the straight line meets the wall"
    options = {
        "length": Option(20.0, "float", "the corridor's length along x (m)", positive_length),
        "height": Option(10.0, "float", "its width along y, between the two long walls (m)", positive_length),
        "gap": Option(1.2, "float", "the door's width (m)", positive_length),
        "wall": Option(0.3, "float", "the walls' thickness (m)", positive_length),
        "clutter": Option(6, "int", "rectangles standing in the rooms", in_range(0, 1000)),
        "size_min": Option(0.3, "float", "the clutter's smallest side (m)", positive),
        "size_max": Option(1.0, "float", "the clutter's largest side (m)", positive),
        "margin": Option(0.3, "float", "room kept around the start, the goal and the door", non_negative),
        "seed": Option(0, "int", "scene seed", in_range(0, 2**63 - 1)),
        "max_tries": Option(100000, "int", "rejection-sampling budget of the clutter", in_range(1, 10**7)),
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.gap + 2 * self.wall >= self.height:
            raise ConfigError(
                "scenario.gap",
                f"got {self.gap} m in a corridor {self.height} m wide",
                accepted="a door narrower than the corridor less two wall thicknesses",
            )
        if self.size_max < self.size_min:
            raise ConfigError(
                "scenario.size_max", f"got {self.size_max} < size_min {self.size_min}", accepted="size_max >= size_min"
            )

    def build(self, robot: Robot) -> Scene:
        rng = np.random.default_rng([self.seed, self.clutter])
        L, H, t = self.length, self.height, self.wall
        door = rng.uniform(t + self.gap / 2, H - t - self.gap / 2)
        below, above = door - self.gap / 2, door + self.gap / 2
        walls = [
            Box([L / 2, -t / 2], [L, t]),
            Box([L / 2, H + t / 2], [L, t]),
            Box([L / 2, below / 2], [t, below]),
            Box([L / 2, (above + H) / 2], [t, H - above]),
        ]
        start, goal = np.array([1.0, H / 2]), np.array([L - 1.0, H / 2])
        reach = robot.clearance_radius() + self.margin
        approach = [np.array([L / 2 + side * (t / 2 + reach), door]) for side in (-1.0, 1.0)]
        keep_out = Primitives.from_shapes([Circle(p, reach) for p in (start, goal, *approach)] + walls)

        def propose(_placed: int) -> Box:
            side = rng.uniform(self.size_min, self.size_max, size=2)
            return Box(rng.uniform(side / 2, [L - side[0] / 2, H - side[1] / 2]), side)

        clutter = place_clear(self.clutter, propose, keep_out, self.max_tries, "the start, the goal and the door")
        info = {"seed": self.seed, "door": float(door), "gap": self.gap, "n_obstacles": len(walls) + len(clutter)}
        return Scene(start, goal, walls + clutter, 2, info)


@hookimpl
def sephyr_register_scenarios(register):
    register.add(NarrowPassage)
