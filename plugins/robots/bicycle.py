"""A kinematic car (bicycle model): pose (x, y, θ) of the rear axle's centre, a steering angle δ and a speed v,
each a state or a control as the user chooses, forward and reverse, and a rectangular footprint turning with θ."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.options import Option, non_negative, positive, positive_length

from .footprint import FOOTPRINT_OPTIONS, RectangleFootprint


def _steering_limit(value: float) -> str | None:
    return None if 0.0 < value < 1.5 else _steering_limit.accepted


_steering_limit.accepted = "an angle in (0, 1.5) rad (the turn rate v tan δ / L grows without bound near π/2)"


class Bicycle(RectangleFootprint):
    name = "bicycle"
    summary = (
        "kinematic car: pose (x, y, θ) of the rear axle, θ' = v tan δ / L; δ and v states or controls; forward "
        "and reverse; rotating rectangle"
    )
    options = {
        **FOOTPRINT_OPTIONS,
        "offset": Option(
            0.2,
            "float",
            "how far the footprint's centre lies ahead of the reference point, the rear axle's centre (m)",
        ),
        "wheelbase": Option(0.4, "float", "distance L from the rear axle to the front axle (m)", positive_length),
        "steering_as_state": Option(
            True,
            "bool",
            "δ a state driven by its rate δ' (a control, bounded by max_steering_rate); false: δ a control",
        ),
        "speed_as_state": Option(
            False, "bool", "v a state driven by the acceleration a (a control, bounded by max_acceleration)"
        ),
        "max_speed": Option(float("inf"), "float", "bound on the forward speed v (m/s)", positive, allow_inf=True),
        "max_reverse_speed": Option(
            float("inf"), "float", "bound on the reverse speed −v (m/s; 0: forward only)", non_negative, allow_inf=True
        ),
        "max_steering": Option(0.6, "float", "bound on |δ| (rad)", _steering_limit),
        "max_steering_rate": Option(
            float("inf"), "float", "bound on |δ'| (rad/s) when steering_as_state", positive, allow_inf=True
        ),
        "max_acceleration": Option(
            float("inf"), "float", "bound on |a| (m/s²) when speed_as_state", positive, allow_inf=True
        ),
        "steering_weight": Option(
            0.1, "float", "weight of δ'² (steering_as_state) or δ² (δ a control) in the stage cost", non_negative
        ),
        "acceleration_weight": Option(0.1, "float", "weight of a² in the stage cost when speed_as_state", non_negative),
    }
    nu = 2

    def __init__(self, **options):
        super().__init__(**options)
        for key, as_state, state in (
            ("max_steering_rate", self.steering_as_state, "steering_as_state"),
            ("max_acceleration", self.speed_as_state, "speed_as_state"),
        ):
            if math.isfinite(getattr(self, key)) and not as_state:
                raise ConfigError(
                    f"robot.{key}",
                    f"got {getattr(self, key):g} with {state} = false, where it bounds nothing",
                    accepted=f"inf, or {state} = true",
                )
        self.nx = 3 + self.steering_as_state + self.speed_as_state
        #: where δ and v are: ("x", index) or ("u", index)
        self._steering = ("x", 3) if self.steering_as_state else ("u", 1)
        self._speed = ("x", self.nx - 1) if self.speed_as_state else ("u", 0)

    def _pick(self, where, x, u):
        kind, i = where
        return x[i] if kind == "x" else u[i]

    def dynamics(self, x, u):
        v, delta = self._pick(self._speed, x, u), self._pick(self._steering, x, u)
        rows = [v * ca.cos(x[2]), v * ca.sin(x[2]), v * ca.tan(delta) / self.wheelbase]
        if self.steering_as_state:
            rows.append(u[1])
        if self.speed_as_state:
            rows.append(u[0])
        return ca.vertcat(*rows)

    def stage_cost(self, x, u):
        v = self._pick(self._speed, x, u)
        cost = v**2 + self.steering_weight * u[1] ** 2  # u[1] is δ' or δ
        if self.speed_as_state:
            cost = cost + self.acceleration_weight * u[0] ** 2
        return cost

    def terminal_constraint(self, x, goal):
        """The goal's pose or position; with speed_as_state also v = 0: the car stops there."""
        rows = super().terminal_constraint(x, goal)
        return ca.vertcat(rows, x[self.nx - 1]) if self.speed_as_state else rows

    def _speed_bounds(self):
        return -self.max_reverse_speed, self.max_speed

    def state_bounds(self):
        lb, ub = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        if self.steering_as_state:
            lb[3], ub[3] = -self.max_steering, self.max_steering
        if self.speed_as_state:
            lb[-1], ub[-1] = self._speed_bounds()
        return lb, ub

    def control_bounds(self):
        if self.speed_as_state:
            first = (-self.max_acceleration, self.max_acceleration)
        else:
            first = self._speed_bounds()
        second = self.max_steering_rate if self.steering_as_state else self.max_steering
        return np.array([first[0], -second]), np.array([first[1], second])

    def chord_deviation(self, states, controls, durations):
        """``durations**2 / 8 * (|a| + V Ω + (Θ'' + Ω²) ρ)``, ρ the farthest corner from the rear axle.

        A corner ``p = c + R(θ) l`` has ``p'' = a e(θ) + v θ' e⊥(θ) + θ'' R'(θ) l − θ'² R(θ) l`` with
        ``θ' = v tan δ / L`` and ``θ'' = (a tan δ + v δ' sec² δ) / L``.  Over a motion with the controls held,
        v and δ are constant or linear in time, so ``V = max |v|`` and ``τ = max |tan δ|`` are at its ends:
        ``Ω = V τ / L`` bounds |θ'| and ``Θ'' = (|a| τ + V |δ'| (1 + τ²)) / L`` bounds |θ''|.
        """
        states = np.asarray(states, dtype=float)
        controls = np.abs(np.asarray(controls, dtype=float))

        def at_ends(where):
            kind, i = where
            if kind == "u":
                return controls[i]
            return np.maximum(np.abs(states[i, :-1]), np.abs(states[i, 1:]))

        speed, steer = at_ends(self._speed), at_ends(self._steering)
        with np.errstate(invalid="ignore", over="ignore"):
            tau = np.where(steer < math.pi / 2, np.tan(steer), np.inf)  # δ beyond ±π/2: no bound
            accel = controls[0] if self.speed_as_state else 0.0
            rate = controls[1] if self.steering_as_state else 0.0
            turn = speed * tau / self.wheelbase
            turn_rate = (accel * tau + speed * rate * (1.0 + tau**2)) / self.wheelbase
            bound = accel + speed * turn + (turn_rate + turn**2) * self._reach
        bound = np.where(np.isnan(bound), np.inf, bound)  # 0 · inf: a steering angle the bound cannot take
        return (np.asarray(durations, dtype=float) ** 2 / 8.0 * bound)[:, None]

    def turning_radius(self) -> float:
        """The rear axle's at the steering limit: L / tan(max_steering)."""
        return self.wheelbase / math.tan(self.max_steering)

    def reverses(self) -> bool:
        return self.max_reverse_speed > 0.0

    def initial_controls(self, states: np.ndarray, dt: float) -> np.ndarray:
        """The speed along the heading and the steering that turns as the guess does (within its limits)."""
        step = np.diff(states, axis=1) / dt
        heading = states[2, :-1]
        v = step[0] * np.cos(heading) + step[1] * np.sin(heading)
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(np.abs(v) > 1e-9, np.arctan(step[2] * self.wheelbase / v), 0.0)
        delta = np.clip(delta, -self.max_steering, self.max_steering)
        first = step[-1] if self.speed_as_state else v
        second = step[3] if self.steering_as_state else delta
        return np.vstack([first, second])


@hookimpl
def sephyr_register_robots(register):
    register.add(Bicycle)
