"""The straight line from the start to the goal: each robot's own guess (``Robot.initial_guess``)."""

from __future__ import annotations

import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import InitialGuesser, Robot
from sephyr.scene import Scene


class StraightLine(InitialGuesser):
    name = "straight_line"
    summary = "the straight line from start to goal (the robot's own guess): through obstacles as it may be"

    def states(self, robot: Robot, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        return robot.initial_guess(scene, fractions)


@hookimpl
def sephyr_register_initial_guesses(register):
    register.add(StraightLine)
