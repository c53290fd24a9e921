"""A holonomic point robot with a circular footprint (paper Table II, left)."""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import PathSpace, Robot
from sephyr.options import Option, positive, positive_length
from sephyr.scene import Scene
from sephyr.shapes import Circle, Primitives


class Holonomic2D(Robot):
    name = "holonomic2d"
    summary = "2D holonomic robot: state p, control v, ṗ = v, cost Σ‖v_k‖², circular footprint"
    options = {
        "radius": Option(
            0.2, "float", "footprint radius (the inflation D of its hyperplane constraints)", positive_length
        ),
        "max_speed": Option(
            float("inf"), "float", "bound on each velocity component |v_x|, |v_y| (inf: none)", positive, allow_inf=True
        ),
    }
    dim = 2
    nx = 2
    nu = 2
    moves_straight = True  # ṗ = v with v held over an interval

    def __init__(self, **options):
        super().__init__(**options)
        self._layout = Primitives.from_shapes([Circle([0.0, 0.0], self.radius)])

    def dynamics(self, x, u):
        return u

    def stage_cost(self, x, u):
        return ca.sumsqr(u)

    def primitive_layout(self) -> Primitives:
        return self._layout

    def vertices(self, x):
        return ca.reshape(x, 1, 2)

    def initial_state(self, scene: Scene) -> np.ndarray:
        return np.asarray(scene.start, dtype=float)

    def terminal_constraint(self, x, goal):
        return x - goal

    def initial_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        start, goal = np.asarray(scene.start, float), np.asarray(scene.goal, float)
        return start[:, None] + (goal - start)[:, None] * fractions[None, :]

    def initial_controls(self, states: np.ndarray, dt: float) -> np.ndarray:
        return np.diff(states, axis=1) / dt

    def control_bounds(self):
        return np.full(2, -self.max_speed), np.full(2, self.max_speed)

    def chord_deviation(self, states, controls, durations):
        """Zero: with ṗ = v held over a motion, the robot moves along its chord exactly."""
        return np.zeros((states.shape[1] - 1, 1))

    def clearance_radius(self) -> float:
        return self.radius

    def path_space(self) -> PathSpace:
        return PathSpace("position")

    def check_scene(self, scene: Scene) -> None:
        for key in ("start", "goal"):
            value = np.asarray(getattr(scene, key), dtype=float)
            if value.shape != (2,):
                raise ConfigError(f"scenario.{key}", f"got {value.tolist()}", accepted="[x, y] for robot 'holonomic2d'")
        if scene.dim != 2:
            raise ConfigError(
                "scenario.obstacles",
                f"got {scene.dim}D obstacles",
                accepted="2D shapes (circle, box, polygon, capsule) for robot 'holonomic2d'",
            )


@hookimpl
def sephyr_register_robots(register):
    register.add(Holonomic2D)
