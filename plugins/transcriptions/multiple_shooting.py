"""Multiple shooting with a fixed horizon and an explicit Runge-Kutta integrator."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Transcription
from sephyr.nlp import NLP, StageLayout
from sephyr.ocp import OCP, InitialGuess
from sephyr.options import Option, horizon_length, in_range, non_negative, positive
from sephyr.scene import Scene


def integrator_step(robot: Robot, method: str, steps: int) -> ca.Function:
    """F(x, u, dt) -> x after ``dt`` with ``steps`` sub-steps of ``method``."""
    x = ca.SX.sym("x", robot.nx)
    u = ca.SX.sym("u", robot.nu)
    dt = ca.SX.sym("dt")
    h = dt / steps
    xk = x
    for _ in range(steps):
        if method == "rk4":
            k1 = robot.dynamics(xk, u)
            k2 = robot.dynamics(xk + h / 2 * k1, u)
            k3 = robot.dynamics(xk + h / 2 * k2, u)
            k4 = robot.dynamics(xk + h * k3, u)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:  # euler
            xk = xk + h * robot.dynamics(xk, u)
    return ca.Function("F", [x, u, dt], [xk])


def substep_ends(robot: Robot, step: ca.Function, refine: int, count: int) -> ca.Function:
    """(x, u, dt) -> the states after each of the first ``count`` of ``refine`` equal sub-steps of ``step``."""
    x = ca.SX.sym("x", robot.nx)
    u = ca.SX.sym("u", robot.nu)
    dt = ca.SX.sym("dt")
    points, xj = [], x
    for _ in range(count):
        xj = step(xj, u, dt / refine)
        points.append(xj)
    return ca.Function("substeps", [x, u, dt], [ca.horzcat(*points)])


def integrates_exactly(robot: Robot) -> bool:
    """Whether RK4 is the robot's exact motion under a held control: ẋ = A x + B u with A⁵ = 0 and A⁴ B = 0.

    RK4 reproduces ``exp(A h) x + ∫ exp(A s) B u ds`` through the fourth powers of ``A h``, so nothing is left
    where the higher ones vanish (the holonomic robot, the arms' double integrator).  Anything else (a
    unicycle's cos θ) has an integration error, which the proof between samples estimates and adds.
    """
    x = ca.SX.sym("x", robot.nx)
    u = ca.SX.sym("u", robot.nu)
    f = robot.dynamics(x, u)
    xu = ca.vertcat(x, u)
    if not ca.is_linear(f, xu):
        return False
    A = np.asarray(ca.evalf(ca.jacobian(f, x)), dtype=float)
    B = np.asarray(ca.evalf(ca.jacobian(f, u)), dtype=float)
    A4 = np.linalg.matrix_power(A, 4)
    return bool(np.all(A4 @ A == 0.0) and np.all(A4 @ B == 0.0))


class MultipleShooting(Transcription):
    name = "multiple_shooting"
    summary = "multiple shooting: states and controls at N intervals, RK4 (or Euler) continuity constraints"
    options = {
        "N": Option(30, "int", "number of control intervals (N + 1 samples)", in_range(1, 10000)),
        "integrator": Option("rk4", "str", "integration scheme on each interval", choices=("rk4", "euler")),
        "steps": Option(1, "int", "integrator sub-steps per interval", in_range(1, 100)),
        "horizon": Option(
            10.0, "float", "horizon T in seconds (with free_time: the initial guess of T)", horizon_length
        ),
        "free_time": Option(False, "bool", "make T a decision variable and add time_weight * T to the objective"),
        "time_weight": Option(1.0, "float", "weight of T in the objective when free_time", non_negative),
        "rest_from": Option(
            0.0,
            "float",
            "zero controls from the first sample at or after this time (s) to the horizon's end: the robot rests, "
            "at the goal for a robot that zero controls hold still; 0: never (sephyr mpc's receding horizon sets "
            "it per re-plan)",
            non_negative,
        ),
        "min_horizon": Option(0.01, "float", "lower bound on T when free_time", positive),
        "max_horizon": Option(1000.0, "float", "upper bound on T when free_time", positive),
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.rest_from and (self.free_time or self.rest_from > self.horizon):
            raise ConfigError(
                "rest_from",
                f"got {self.rest_from:g} s with "
                + ("a free final time" if self.free_time else f"a horizon of {self.horizon:g} s"),
                accepted="a time within the fixed horizon (free_time = false), or 0",
            )
        if self.free_time and not self.min_horizon <= self.horizon <= self.max_horizon:
            raise ConfigError(
                "horizon",
                f"got {self.horizon}, outside [min_horizon, max_horizon] = [{self.min_horizon}, {self.max_horizon}]",
                accepted="an initial guess within the bounds",
            )

    def transcribe(self, robot: Robot, scene: Scene) -> OCP:
        N = self.N
        nlp = NLP()
        xlb, xub = robot.state_bounds()
        ulb, uub = robot.control_bounds()
        X = nlp.variable("X", robot.nx, N + 1, lb=xlb, ub=xub)
        U = nlp.variable("U", robot.nu, N, lb=ulb, ub=uub)
        if self.free_time:
            T = nlp.variable("T", 1, 1, lb=self.min_horizon, ub=self.max_horizon, init=self.horizon)
        else:  # a parameter: a solve may shorten it (a shrinking horizon), the NLP stays the same
            T = nlp.parameter("horizon", 1)[0]
        start = nlp.parameter("start", robot.nx)
        goal = nlp.parameter("goal", np.asarray(scene.goal).size)
        F = integrator_step(robot, self.integrator, self.steps).map(N)
        nlp.constraint("dynamics", X[:, 1:] - F(X[:, :-1], U, T / N))
        nlp.constraint("start", X[:, 0] - start)
        nlp.constraint("goal", robot.terminal_constraint(X[:, N], goal))
        nlp.objective = sum(robot.stage_cost(X[:, k], U[:, k]) for k in range(N))
        if self.free_time:
            nlp.objective = nlp.objective + self.time_weight * T
        ocp = OCP(
            nlp,
            robot,
            scene,
            N,
            X,
            U,
            self.horizon,
            time_block="T" if self.free_time else None,
            info={"integrator": self.integrator},
            horizon_parameter=None if self.free_time else "horizon",
            rest_from=self.rest_from,
            rests=not self.free_time,
            fixed_samples=(0,),  # X[:, 0] = start
        )
        nlp.stages = self._stages(nlp, robot)
        ocp.interpolator = self._interpolator(ocp, robot)
        if not (self.integrator == "rk4" and integrates_exactly(robot)):
            ocp.ode_states = self._ode_states(ocp, robot)
        ocp.state_evaluator = self._state_evaluator(ocp, robot)
        ocp.scene_loader = self._loader(ocp, robot)
        return ocp

    def _stages(self, nlp: NLP, robot: Robot) -> StageLayout:
        """Stage k: the states X[:, k] and controls U[:, k]; gap k: the dynamics rows of interval k; T: global."""
        nx, nu, N = robot.nx, robot.nu, self.N
        X, U, gaps = nlp.variable_blocks["X"], nlp.variable_blocks["U"], nlp.constraint_blocks["dynamics"]
        return StageLayout(
            N=N,
            states=[X.start + k * nx + np.arange(nx) for k in range(N + 1)],
            controls=[U.start + k * nu + np.arange(nu) for k in range(N)],
            gaps=[gaps.start + k * nx + np.arange(nx) for k in range(N)],
            globals=np.array([nlp.variable_blocks["T"].start]) if self.free_time else np.zeros(0, dtype=int),
        )

    def _loader(self, ocp: OCP, robot: Robot):
        """Per solve: start, goal (and fixed horizon) parameters, and the initial guess (straight line, or warm)."""
        nlp = ocp.nlp
        control_bounds = nlp.variable_bounds("U")

        def load(scene: Scene, guess: InitialGuess | None) -> None:
            nlp.set_parameter("start", robot.initial_state(scene))
            nlp.set_parameter("goal", scene.goal)
            if not self.free_time:
                nlp.set_parameter("horizon", ocp.horizon)
            T0 = ocp.horizon
            # the rest: zero controls from its first sample on (bounds are per-solve data: the NLP stays);
            # states stay free: pinned as well, they over-determined the stages, which Fatrop refuses
            rest = self.N
            if ocp.rest_from:
                rest = min(math.ceil(ocp.rest_from / (ocp.horizon / self.N) - 1e-9), self.N)
            lb, ub = (bound.copy() for bound in control_bounds)
            lb[rest * robot.nu :] = ub[rest * robot.nu :] = 0.0
            nlp.set_variable_bounds("U", lb, ub)
            if guess is None:  # the [initial_guess] path, arriving when the rest begins (Fatrop failed from a full one)
                states = ocp.path_guess(scene, np.minimum(np.arange(self.N + 1) / max(rest, 1), 1.0))
                controls = robot.initial_controls(states, T0 / self.N)
            else:
                states = np.asarray(guess.states, dtype=float)
                if states.shape != (robot.nx, self.N + 1):
                    raise ConfigError(
                        "warm_start",
                        f"states of shape {states.shape}",
                        accepted=f"({robot.nx}, {self.N + 1}): one column per sample of this transcription",
                    )
                if self.free_time and guess.final_time is not None:
                    T0 = float(np.clip(guess.final_time, self.min_horizon, self.max_horizon))
                controls = (
                    robot.initial_controls(states, T0 / self.N)
                    if guess.controls is None
                    else np.asarray(guess.controls, dtype=float)
                )
                if controls.shape != (robot.nu, self.N):
                    raise ConfigError(
                        "warm_start",
                        f"controls of shape {controls.shape}",
                        accepted=f"({robot.nu}, {self.N}): one column per interval",
                    )
            controls = np.array(controls, dtype=float)
            controls[:, rest:] = 0.0  # solvers that do not project the initial guess into its bounds start there
            nlp.set_initial("X", states)
            nlp.set_initial("U", controls)
            if self.free_time:
                nlp.set_initial("T", T0)

        return load

    def _interpolator(self, ocp: OCP, robot: Robot):
        """Between samples: the same integrator, run in sub-steps from each sample with its control."""
        step = integrator_step(robot, self.integrator, self.steps)
        cache: dict[int, ca.Function] = {}

        def interpolate(z: np.ndarray, refine: int) -> tuple[np.ndarray, np.ndarray]:
            if refine not in cache:
                cache[refine] = substep_ends(robot, step, refine, refine - 1).map(self.N)
            X, U = ocp.state_values(z), ocp.control_values(z)
            T = ocp.final_time(z)
            inner = np.asarray(cache[refine](X[:, :-1], U, T / self.N))  # (nx, N * (refine - 1)), interval-major
            inner = inner.reshape(robot.nx, self.N, refine - 1)
            fine = np.concatenate([X[:, :-1, None], inner], axis=2).reshape(robot.nx, self.N * refine)
            fine = np.concatenate([fine, X[:, -1:]], axis=1)
            return fine, np.linspace(0.0, T, self.N * refine + 1)

        return interpolate

    def _ode_states(self, ocp: OCP, robot: Robot):
        """The robot's ODE from each sample with its control held, at the ends of each interval's sub-steps."""
        cache: dict[tuple[int, int], ca.Function] = {}

        def ode_states(z: np.ndarray, refine: int, steps: int) -> np.ndarray:
            if (refine, steps) not in cache:
                step = integrator_step(robot, "rk4", steps)
                cache[refine, steps] = substep_ends(robot, step, refine, refine).map(self.N)
            X, U = ocp.state_values(z), ocp.control_values(z)
            ends = np.asarray(cache[refine, steps](X[:, :-1], U, ocp.final_time(z) / self.N))
            return ends.reshape(robot.nx, self.N * refine)  # interval-major, as the interpolator's columns 1..

        return ode_states

    def _state_evaluator(self, ocp: OCP, robot: Robot):
        """At any time: the integrator run from the interval's first sample with its control for the time since.

        A time within 1e-9 of an interval (relative) is that sample itself, so that executing a plan for whole
        intervals lands on its samples exactly."""
        step = integrator_step(robot, self.integrator, self.steps)
        N = self.N

        def states_at(z: np.ndarray, times: np.ndarray) -> np.ndarray:
            X, U = ocp.state_values(z), ocp.control_values(z)
            position = times / (ocp.final_time(z) / N)  # in intervals
            nearest = np.rint(position)
            on_sample = np.abs(position - nearest) <= 1e-9 * np.maximum(1.0, nearest)
            k = np.minimum(np.floor(position), N - 1).astype(int)
            tau = (position - k) * (ocp.final_time(z) / N)
            out = np.asarray(step.map(len(times))(X[:, k], U[:, k], tau)).reshape(robot.nx, len(times))
            out[:, on_sample] = X[:, nearest[on_sample].astype(int)]
            return out

        return states_at


@hookimpl
def sephyr_register_transcriptions(register):
    register.add(MultipleShooting)
