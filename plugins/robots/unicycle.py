"""A differential-drive robot: state (x, y, θ), control (v, ω), a rectangular footprint that turns with θ."""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot
from sephyr.options import Option, non_negative, positive, positive_length
from sephyr.scene import Scene
from sephyr.shapes import Polygon, Primitives


class Unicycle(Robot):
    name = "unicycle"
    summary = "differential drive: state (x, y, θ), control (v, ω), cost Σ v_k² + turn_weight ω_k², rotating rectangle"
    options = {
        "length": Option(0.6, "float", "footprint length along the heading (m)", positive_length),
        "width": Option(0.4, "float", "footprint width across the heading (m)", positive_length),
        "offset": Option(
            0.0,
            "float",
            "how far the footprint's centre lies ahead of the reference point (x, y), e.g. the wheel axle (m)",
        ),
        "max_speed": Option(float("inf"), "float", "bound on |v| (m/s; inf: none)", positive, allow_inf=True),
        "max_turn_rate": Option(float("inf"), "float", "bound on |ω| (rad/s; inf: none)", positive, allow_inf=True),
        "turn_weight": Option(0.1, "float", "weight of ω² against v² in the stage cost", non_negative),
    }
    dim = 2
    nx = 3
    nu = 2

    def __init__(self, **options):
        super().__init__(**options)
        if abs(self.offset) > 1e3:
            raise ConfigError("robot.offset", f"got {self.offset}", accepted="a distance within ±1000 m")
        hl, hw = self.length / 2, self.width / 2
        corners = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]]) + [self.offset, 0.0]
        self._layout = Primitives.from_shapes([Polygon(corners, key="robot")])
        self._local = self._layout.vertices[0]  # the hull's order, which the posed vertices keep
        self._reach = float(np.sqrt((self._local**2).sum(axis=1)).max())

    def dynamics(self, x, u):
        return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])

    def stage_cost(self, x, u):
        return u[0] ** 2 + self.turn_weight * u[1] ** 2

    def primitive_layout(self) -> Primitives:
        return self._layout

    def vertices(self, x):
        c, s = ca.cos(x[2]), ca.sin(x[2])
        rows = [ca.horzcat(x[0] + c * a - s * b, x[1] + s * a + c * b) for a, b in self._local]
        return ca.vertcat(*rows)

    def zonotopes(self, x):
        """The footprint as its centre and half-side vectors (a rectangle is a zonotope): one plane row, not four."""
        c, s = ca.cos(x[2]), ca.sin(x[2])
        hl, hw = self.length / 2, self.width / 2
        centre = ca.horzcat(x[0] + c * self.offset, x[1] + s * self.offset)
        return [(centre, ca.vertcat(ca.horzcat(c * hl, s * hl), ca.horzcat(-s * hw, c * hw)))]

    def chord_deviation(self, states, controls, durations):
        """``durations**2 / 8 * |ω| (|v| + |ω| ρ)``, ρ the farthest corner from the reference point.

        With (v, ω) held, a corner ``p = c + R(θ) l`` has ``p'' = v ω (−sin θ, cos θ) − ω² R(θ) l``.
        """
        v, w = np.abs(np.asarray(controls, dtype=float))
        bound = w * (v + w * self._reach)
        return (np.asarray(durations, dtype=float) ** 2 / 8.0 * bound)[:, None]

    def initial_state(self, scene: Scene) -> np.ndarray:
        """``scenario.start`` as a pose; a position [x, y] faces the goal (so that 2D scenarios serve as they are)."""
        start = np.asarray(scene.start, dtype=float)
        if start.size == 3:
            return start
        to_goal = np.asarray(scene.goal, dtype=float)[:2] - start
        return np.append(start, np.arctan2(to_goal[1], to_goal[0]))

    def terminal_constraint(self, x, goal):
        return x[: goal.numel()] - goal  # a position, or a pose (x, y, θ) without wrapping θ

    def initial_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        start, goal = self.initial_state(scene), np.asarray(scene.goal, float)
        end = np.concatenate([goal[:2], goal[2:] if goal.size == 3 else start[2:]])
        return start[:, None] + (end - start)[:, None] * fractions[None, :]

    def initial_controls(self, states: np.ndarray, dt: float) -> np.ndarray:
        step = np.diff(states, axis=1) / dt
        heading = states[2, :-1]
        v = step[0] * np.cos(heading) + step[1] * np.sin(heading)
        return np.vstack([v, step[2]])

    def control_bounds(self):
        return -np.array([self.max_speed, self.max_turn_rate]), np.array([self.max_speed, self.max_turn_rate])

    def clearance_radius(self) -> float:
        return self._reach

    def tool_point(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state, dtype=float)[:2]

    def check_scene(self, scene: Scene) -> None:
        start, goal = np.asarray(scene.start, dtype=float), np.asarray(scene.goal, dtype=float)
        if start.shape not in ((2,), (3,)):
            raise ConfigError(
                "scenario.start", f"got {start.tolist()}", accepted="[x, y] (facing the goal) or [x, y, θ]"
            )
        if goal.shape not in ((2,), (3,)):
            raise ConfigError(
                "scenario.goal", f"got {goal.tolist()}", accepted="[x, y] or a pose [x, y, θ] for robot 'unicycle'"
            )
        if scene.dim != 2:
            raise ConfigError(
                "scenario.obstacles",
                f"got {scene.dim}D obstacles",
                accepted="2D shapes (circle, box, polygon, capsule) for robot 'unicycle'",
            )


@hookimpl
def sephyr_register_robots(register):
    register.add(Unicycle)
