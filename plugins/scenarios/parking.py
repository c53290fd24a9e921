"""Parking a vehicle: a free slot in a row of parked cars, parallel to the lane or perpendicular to it.

The row stands along the x axis, its cars' backs on a curb at y = 0 (a thin box); the lane (the aisle) runs
above it, ``aisle_width`` wide, closed on its far side by another curb.  The slot is centred at x = 0 between
``cars`` parked cars on each side.  The robot starts in the lane and ends in the slot, its footprint centred
there, heading along the row (parallel) or across it (perpendicular), entering nose first (``entry =
"forward"``) or backing in (``"reverse"``).  Start and goal are poses of the robot's reference point (a car's
rear axle), placed from the robot's own footprint so that its centre is where the scene means it to be.

``seed`` 0 is the nominal scene; any other seed shifts each parked car away from the slot along the row by up
to ``jitter`` and across it by up to a third of that, turns it by up to 3°, and moves the start along the lane
by up to 4 ``jitter`` and turns it by up to 0.1 rad.  Only a turned car's corner can reach into the slot (by
its half-depth times sin 3°, 0.12 m for the default cars); the robot's room at the goal is checked either way.
"""

from __future__ import annotations

import math

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.options import Option, in_range, non_negative, positive, positive_length
from sephyr.scene import Scene
from sephyr.shapes import Box, Polygon, Primitives
from sephyr.shapes.distance import pairwise

CURB = 0.3  # the curbs' depth (m)
CURB_GAP = 0.2  # between a parked car and the curb behind it (m)
CLEARANCE = 0.05  # the least room the robot's footprint must have at its start and in the slot (m)


class Parking(Scenario):
    name = "parking"
    summary = "park a vehicle in a free slot between parked cars, parallel or perpendicular, forward or reverse"
    options = {
        "slot": Option(
            "parallel", "str", "the row's cars along the lane or across it", choices=("parallel", "perpendicular")
        ),
        "entry": Option("reverse", "str", "into the slot backing in or nose first", choices=("reverse", "forward")),
        "car_length": Option(4.5, "float", "the parked cars' length (m)", positive_length),
        "car_width": Option(1.8, "float", "the parked cars' width (m)", positive_length),
        "slot_length": Option(
            0.0,
            "float",
            "the free slot's extent along the row (m); 0: 1.5 car lengths (parallel) or 1.6 car widths (perpendicular)",
            non_negative,
        ),
        "aisle_width": Option(
            0.0, "float", "the lane's width above the row (m); 0: 3.5 (parallel) or 6 (perpendicular)", non_negative
        ),
        "cars": Option(2, "int", "parked cars on each side of the slot", in_range(0, 50)),
        "car_gap": Option(1.0, "float", "between neighbouring parked cars (m)", non_negative),
        "start_distance": Option(
            0.0,
            "float",
            "how far along the lane from the slot's centre the robot starts (m), positive ahead of the slot in the "
            "direction of travel when backing in and behind it when entering forward; 0: 1.2 slot lengths + a car "
            "length",
            non_negative,
        ),
        "seed": Option(0, "int", "0: the nominal scene; others: seeded variations", in_range(0, 2**63 - 1)),
        "jitter": Option(0.3, "float", "how far a seed moves the parked cars (m)", positive),
    }

    def __init__(self, **options):
        super().__init__(**options)
        parallel = self.slot == "parallel"
        self._along = self.car_length if parallel else self.car_width  # a parked car's extent along the row
        self._depth = self.car_width if parallel else self.car_length  # and across it
        self._slot = self.slot_length or (1.5 * self.car_length if parallel else 1.6 * self.car_width)
        self._aisle = self.aisle_width or (3.5 if parallel else 6.0)

    def build(self, robot: Robot) -> Scene:
        rng = np.random.default_rng([self.seed]) if self.seed else None
        row_top = CURB_GAP + self._depth
        span = self._slot / 2 + self.cars * (self._along + self.car_gap) + self._along  # the curbs' half-length
        obstacles = [
            Box([0.0, -CURB / 2], [2 * span, CURB]),
            Box([0.0, row_top + self._aisle + CURB / 2], [2 * span, CURB]),
        ]
        names = ["the curb", "the far curb"]
        for side in (-1.0, 1.0):
            for i in range(self.cars):
                x = side * (self._slot / 2 + self.car_gap * i + self._along * (i + 0.5))
                y, turn = CURB_GAP + self._depth / 2, 0.0
                if rng is not None:
                    x += side * rng.uniform(0.0, self.jitter)
                    y += rng.uniform(-1.0, 1.0) * self.jitter / 3
                    turn = rng.uniform(-3.0, 3.0)
                obstacles.append(Box([x, y], [self._along, self._depth], turn))
                names.append(f"parked car at x = {x:.2f} m")
        goal = self._pose(robot, [0.0, CURB_GAP + self._depth / 2], self._goal_heading())
        distance = self.start_distance or 1.2 * self._slot + self.car_length
        start_x = distance if self.entry == "reverse" else -distance
        start_heading = 0.0
        if rng is not None:
            start_x += rng.uniform(-1.0, 1.0) * 4 * self.jitter
            start_heading = rng.uniform(-0.1, 0.1)
        start = self._pose(robot, [start_x, row_top + self._aisle / 2], start_heading)
        for key, pose in (("start", start), ("goal", goal)):
            self._check_room(robot, pose, obstacles, names, key)
        info = {"slot": self.slot, "entry": self.entry, "seed": self.seed, "n_obstacles": len(obstacles)}
        return Scene(start, goal, obstacles, 2, info)

    def _goal_heading(self) -> float:
        """Along the row, the lane's direction of travel (+x); across it, nose in (down) or backed in (up)."""
        if self.slot == "parallel":
            return 0.0
        return -math.pi / 2 if self.entry == "forward" else math.pi / 2

    @staticmethod
    def _footprint(robot: Robot, pose: np.ndarray) -> np.ndarray:
        state = np.zeros(robot.nx)
        state[:3] = pose
        return robot.posed_vertices(state)[0][robot.primitive_layout().mask]

    def _pose(self, robot: Robot, centre, heading: float) -> np.ndarray:
        """The reference point's pose at which the robot's footprint is centred at ``centre`` with ``heading``."""
        space = robot.path_space()
        if space is None or space.kind != "pose":  # the robot's own word that its state starts with x, y, θ
            raise ConfigError(
                "robot.name",
                f"got {robot.name!r}, which has no planar pose (x, y, θ)",
                accepted="a vehicle: 'unicycle' or 'bicycle' (or a robot whose path_space() is a 'pose')",
            )
        at_origin = self._footprint(robot, np.array([0.0, 0.0, heading]))
        offset = (at_origin.min(axis=0) + at_origin.max(axis=0)) / 2  # the footprint's centre from the reference
        return np.array([*(np.asarray(centre, dtype=float) - offset), heading])

    def _check_room(self, robot: Robot, pose: np.ndarray, obstacles: list, names: list[str], key: str) -> None:
        footprint = Primitives.from_shapes([Polygon(self._footprint(robot, pose))])
        clearance = pairwise(footprint, Primitives.from_shapes(obstacles))[0]
        if clearance.min() < CLEARANCE:
            raise ConfigError(
                "scenario.slot_length" if key == "goal" else "scenario.start_distance",
                f"the robot's footprint at the {key} pose {np.round(pose, 3).tolist()} is {clearance.min():.3g} m "
                f"from {names[int(np.argmin(clearance))]}",
                accepted=f"a {key} with at least {CLEARANCE} m of room: a longer slot, a wider aisle, or a smaller "
                "robot",
            )


@hookimpl
def sephyr_register_scenarios(register):
    register.add(Parking)
