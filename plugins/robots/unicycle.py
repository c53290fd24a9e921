"""A differential-drive robot: state (x, y, θ), control (v, ω), a rectangular footprint that turns with θ."""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.hookspecs import hookimpl
from sephyr.options import Option, non_negative, positive

from .footprint import FOOTPRINT_OPTIONS, RectangleFootprint


class Unicycle(RectangleFootprint):
    name = "unicycle"
    summary = "differential drive: state (x, y, θ), control (v, ω), cost Σ v_k² + turn_weight ω_k², rotating rectangle"
    options = {
        **FOOTPRINT_OPTIONS,
        "max_speed": Option(float("inf"), "float", "bound on |v| (m/s; inf: none)", positive, allow_inf=True),
        "max_turn_rate": Option(float("inf"), "float", "bound on |ω| (rad/s; inf: none)", positive, allow_inf=True),
        "turn_weight": Option(0.1, "float", "weight of ω² against v² in the stage cost", non_negative),
    }
    nx = 3
    nu = 2

    def dynamics(self, x, u):
        return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])

    def stage_cost(self, x, u):
        return u[0] ** 2 + self.turn_weight * u[1] ** 2

    def chord_deviation(self, states, controls, durations):
        """``durations**2 / 8 * |ω| (|v| + |ω| ρ)``, ρ the farthest corner from the reference point.

        With (v, ω) held, a corner ``p = c + R(θ) l`` has ``p'' = v ω (−sin θ, cos θ) − ω² R(θ) l``.
        """
        v, w = np.abs(np.asarray(controls, dtype=float))
        bound = w * (v + w * self._reach)
        return (np.asarray(durations, dtype=float) ** 2 / 8.0 * bound)[:, None]

    def initial_controls(self, states: np.ndarray, dt: float) -> np.ndarray:
        step = np.diff(states, axis=1) / dt
        heading = states[2, :-1]
        v = step[0] * np.cos(heading) + step[1] * np.sin(heading)
        return np.vstack([v, step[2]])

    def turning_radius(self) -> float:
        """Half its width: it turns on the spot, but a global path of no radius spins it in place at every turn."""
        return self.width / 2

    def control_bounds(self):
        return -np.array([self.max_speed, self.max_turn_rate]), np.array([self.max_speed, self.max_turn_rate])


@hookimpl
def sephyr_register_robots(register):
    register.add(Unicycle)
