"""Receding-horizon re-planning: solve, apply the first control(s), advance robot and obstacles, solve again.

:class:`RecedingHorizon` runs the closed loop on one built
:class:`~sephyr.planner.Planner`: every re-solve changes data only (the
start, the scene's clock, the warm start).  A step:

1. solve the scene as it stands at time t (moving obstacles where their
   motion puts them), warm-started from the previous plan shifted by the
   time executed (``mpc.warm_start``), with its hyperplanes or with planes
   classified afresh along it (``mpc.warm_planes``);
2. if the plan is a success (certified collision-free by exact geometry),
   follow it; if not, keep following the last successful plan, which was
   certified against the obstacle motion as predicted then (the true one,
   unless ``mpc.prediction`` extrapolates); with none left, stop;
3. execute the plan for one control period (``mpc.period``, default the
   first plan's interval): the robot moves as the transcription integrates
   it, across or within the plan's intervals, and that executed motion is
   checked again, on ``mpc.refine`` sub-steps per period, against the
   obstacles where they are at each instant;
4. stop at the goal (within ``mpc.goal_tolerance``), or after ``mpc.steps``.

The robot's ``start`` must be its whole state (the holonomic robot), or a
start the robot completes to its whole state and takes back as one (a
vehicle's pose, steering and speed at rest: the loop then plans the scene as
an explicit scenario from that state); an arm in motion has a velocity that a
scene's start cannot express.  Each re-plan's
horizon is, by default, what is left of the first (``mpc.horizon =
"shrinking"``, down to one period or ``mpc.min_horizon``), so the robot
arrives when first planned; ``"receding"`` keeps the full horizon, but each
re-plan must reach the goal by the same time and rest there to the end of
its horizon (``Planner.solve(rest_from=...)``), so the robot arrives when first
planned as well and every plan shows that it can stay.  ``mpc.state_noise``, ``mpc.prediction``
and ``mpc.obstacle_walk`` make the world depart from the plans; the executed
motion is then checked against the true obstacles.  ``mpc.real_time`` makes
every re-plan after the first one iteration of the solver from the shifted
plan (sqpmethod: one QP, as acados' real-time iterations), followed under the
same rule as any plan: only when it is a motion and certified.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .certify import checked_distances
from .config import CERTIFY_OPTIONS, MPC_OPTIONS, Config, load_config
from .errors import ConfigError, PluginError
from .files import write_text_atomically
from .manager import PluginManager
from .motion import Motion
from .ocp import InitialGuess
from .options import resolve_options
from .planner import Planner
from .result import Result, json_safe
from .scene import Scene


@dataclass
class MPCResult:
    """The closed loop: what the robot did, step by step, and whether it reached the goal safely."""

    success: bool  # goal reached, every executed step collision-free by exact geometry
    #: goal_reached | step_budget_exhausted | no_safe_plan | no_safe_action | collision | interrupted | error;
    #: "running" in the file ``run(out=...)`` rewrites after every step, until the loop ends
    status: str
    reason: str
    states: list  # executed states (the start first): at each plan sample passed and each period's end
    times: list  # their times (s)
    controls: list  # the controls applied, one row per piece between two executed states
    min_clearance: float  # exact geometry at the executed motion's sub-steps (mpc.refine per period)
    steps: list = field(default_factory=list)  # one dict per re-plan (see RecedingHorizon.run)
    config: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)  # the scene at time 0
    #: the obstacles as they really moved (``scene`` with each moving obstacle's true motion: a random walk's
    #: waypoints under ``mpc.obstacle_walk``), which the executed motion was certified against
    world: dict = field(default_factory=dict)
    #: a lower bound on the clearance at every instant of the executed motion: the least of the proven clearances
    #: of the plans followed (each covers its whole horizon, the executed part included); NaN where one was sampled
    proven_clearance: float = math.nan
    #: what the loop can promise (``RecedingHorizon.safety``): the disturbances' law and the bound on how far
    #: they move the robot from a plan, or an obstacle from its prediction, within a period; the margin the plans
    #: keep; ``guaranteed``: whether that margin covers the bound, so that every executed motion is clear
    safety: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return json_safe({**dataclasses.asdict(self), "timing": self.timing()})

    def write(self, path: str | Path) -> None:
        write_text_atomically(path, self.to_json())

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def timing(self) -> dict:
        """Median and 99th percentile of the re-solves' solver time, and their median iterations."""
        solves = [s for s in self.steps if s["index"] > 0]  # the first solve starts cold
        if not solves:
            return {}
        wall = np.array([s["solve_time_s"] for s in solves])
        return {
            "resolves": len(solves),
            "median_solve_ms": 1e3 * float(np.median(wall)),
            "p99_solve_ms": 1e3 * float(np.percentile(wall, 99)),
            "max_solve_ms": 1e3 * float(wall.max()),
            "median_iterations": float(statistics.median(s["iterations"] for s in solves)),
            "median_preparation_ms": 1e3 * float(np.median([s.get("preparation_time_s", 0.0) for s in solves])),
            "median_step_ms": 1e3 * float(np.median([s["step_time_s"] for s in solves])),
            "plans_failed": sum(not s["success"] for s in self.steps),
        }

    def summary(self) -> str:
        t = self.timing()
        lines = [
            f"{'success' if self.success else 'FAILED'}: {self.status}" + (f" ({self.reason})" if self.reason else ""),
            f"  {len(self.steps)} plans, {len(self.controls)} pieces executed (one per plan interval crossed), "
            f"t = {self.times[-1]:.3g} s",
            "  executed motion: none"
            if not self.controls
            else f"  executed motion: min clearance {self.min_clearance:.4g} m at sub-steps (exact geometry), "
            + (
                "not proved at every instant (a plan followed was only sampled between samples, or the motion "
                "executed departs from the plans: noise or mispredicted obstacles)"
                if math.isnan(self.proven_clearance)
                else f">= {self.proven_clearance:.4g} m at every instant (proved for every plan followed)"
                if self.proven_clearance
                >= -self.config.get("certify", {}).get("tolerance", CERTIFY_OPTIONS["tolerance"].default)
                else f"NOT proved clear at every instant (a plan followed was proved only >= "
                f"{self.proven_clearance:.4g} m: certify.between_samples = 'warn')"
            ),
        ]
        if self.safety.get("guaranteed") and self.safety.get("bound", 0.0) > 0:
            lines.append(
                f"  disturbances bounded by {self.safety['bound']:.4g} m a period, within the planned margin "
                f"{self.safety['margin']:.4g} m: every motion executed is clear of the true obstacles at every "
                "instant (docs/moving.md)"
            )
        if t:
            lines.append(
                f"  re-solves: median {t['median_solve_ms']:.2f} ms, p99 {t['p99_solve_ms']:.2f} ms, "
                f"median {t['median_iterations']:g} iterations; {t['plans_failed']} plans failed"
                + (
                    f"; then a median {t['median_preparation_ms']:.2f} ms preparing the next (real-time iterations)"
                    if t["median_preparation_ms"]
                    else ""
                )
            )
        return "\n".join(lines)

    def plot(self, path: str | Path) -> None:
        """The executed motion, footprints and moving obstacles coloured by time (``sephyr mpc --plot``)."""
        from .plotting import plot_mpc

        plot_mpc(self, Path(path))

    def animate(self, path: str | Path, fps: int = 10) -> None:
        """A GIF of the loop, one frame per plan: the robot, the obstacles then, the plan it follows."""
        from .plotting import animate_mpc

        animate_mpc(self, Path(path), fps)


def _whole_state_planner(planner: Planner, plugins: PluginManager | None) -> Planner:
    """``planner``, or where its scene's start is not the robot's whole state but the robot takes its whole state
    as a start (a vehicle's pose, its steering and speed at rest), a planner of the same config whose scenario is
    the scene itself, explicit, starting from that state: every re-plan starts from where the robot is."""
    robot, scene = planner.robot, planner.scene
    start = np.asarray(scene.start, dtype=float)
    state = np.asarray(robot.initial_state(scene), dtype=float)
    if start.size == robot.nx and np.allclose(state, start):
        return planner
    try:
        takes_state = np.allclose(robot.initial_state(dataclasses.replace(scene, start=state)), state)
    except (ConfigError, ValueError, IndexError):
        takes_state = False
    if not takes_state:
        raise ConfigError(
            "mpc",
            f"robot {robot.name!r} has a state of {robot.nx} entries, its start {start.size}, and it does not take "
            "its whole state as a start: a re-plan could not start from where the robot is, moving",
            accepted="a robot whose start is, or may be, its whole state (holonomic2d, unicycle, bicycle)",
        )
    data = planner.config.to_dict()
    explicit = {k: v for k, v in scene.to_dict().items() if k in ("start", "goal", "obstacles")}
    data["scenario"] = {"name": "explicit", **explicit, "start": state.tolist(), "time": float(scene.time)}
    return Planner(data, plugins=plugins)


class RecedingHorizon:
    """The closed loop of a config (its ``[mpc]`` section; defaults in :data:`sephyr.config.MPC_OPTIONS`)."""

    def __init__(self, config: Config | Mapping | str, *, plugins: PluginManager | None = None):
        self.planner = _whole_state_planner(Planner(config, plugins=plugins), plugins)
        cfg = self.planner.config
        self.options = resolve_options(MPC_OPTIONS, cfg.data.get("mpc", {}), "mpc")
        self.config = cfg
        robot, scene, ocp = self.planner.robot, self.planner.scene, self.planner.ocp
        if ocp.time_block:
            raise ConfigError(
                "transcription.free_time", "a receding horizon is a fixed one", accepted="free_time = false with mpc"
            )
        if self.planner.engine.slots.then_swept:
            raise ConfigError(
                "formulation.between_samples",
                "a closed loop warm-starts every re-plan on one NLP, and 'samples_then_swept' solves on two",
                accepted="'swept', 'samples' or 'auto' with mpc",
            )
        self.first_horizon = ocp.horizon  # transcription.horizon: the first plan's
        #: seconds of a plan executed per step
        self.period = self.options["period"] or self.options["apply"] * ocp.horizon / ocp.N
        if self.period > ocp.horizon:
            key = "mpc.period" if self.options["period"] else "mpc.apply"
            raise ConfigError(
                key,
                f"a period of {self.period:g} s is longer than the plan (transcription.horizon = {ocp.horizon:g} s)",
                accepted="a period within the first plan's horizon",
            )
        #: the obstacles as they really move (the config's motion, or it and a seeded random walk)
        self.world = self._true_world()
        self._check_grids()
        o = self.options
        #: the robot executes its plans exactly, among obstacles that move as planned (a random walk known exactly
        #: included): the plans' proofs hold
        self.executes_plans_exactly = o["state_noise"] == 0 and o["prediction"] == "exact"
        if self.options["horizon"] == "receding":
            self._check_rest(robot, scene)
        #: zero controls hold the robot where it is: with no safe plan to follow, it can stand still for a period
        self.can_hold = self._holds_still(robot, scene)
        self.safety = self._safety()
        self.keeps_planes = self._keeps_planes()
        if self.options["real_time"]:
            if not self.options["warm_start"]:
                raise ConfigError(
                    "mpc.real_time",
                    "a real-time iteration is one step from the previous plan, which mpc.warm_start = false drops",
                    accepted="mpc.warm_start = true with real_time",
                )
            self.planner.real_time_solver()  # built now: a solver without one is refused before the first step
        x, goal = ca.SX.sym("x", robot.nx), ca.SX.sym("goal", np.asarray(scene.goal).size)
        self._goal_error = ca.Function("goal_error", [x, goal], [robot.terminal_constraint(x, goal)])
        away = self._goal_distance(np.asarray(scene.start, dtype=float))
        if self.options["goal_tolerance"] >= away:
            raise ConfigError(
                "mpc.goal_tolerance",
                f"got {self.options['goal_tolerance']:g}, but the start is only {away:.4g} from the goal (the "
                "terminal constraint's residual): the loop would end at once, 'goal reached' without moving",
                accepted=f"a tolerance below {away:.4g}",
            )

    def _safety(self) -> dict:
        """What the loop can promise, as :attr:`MPCResult.safety` records it.

        With ``mpc.disturbance = "bounded"`` a period's execution noise moves
        the robot (a state that is its position) at most ``state_noise·√nx``
        from the plan it follows, and a walk changes an obstacle's velocity by
        at most ``obstacle_walk`` per axis once a period, so an extrapolation
        from a re-plan's time is off by at most ``obstacle_walk·√d·period``
        within the period (0 when the prediction is exact). A plan certified
        with ``certify.margin`` at least their sum, or a fallback whose
        predicted clearance is, therefore executes clear; the loop stops
        before a period where neither exists (plans proved at every instant:
        ``certify.between_samples = "fail"``; obstacles extrapolated only where
        the config moves them at constant velocity). Normal disturbances have
        no bound.
        """
        o, scene = self.options, self.planner.scene
        margin = self.config["certify"]["margin"]
        proved = self.config["certify"]["between_samples"] == "fail"  # a plan only sampled between samples: none
        if o["disturbance"] != "bounded":
            unbounded = o["state_noise"] > 0 or (o["obstacle_walk"] > 0 and o["prediction"] != "exact")
            return {"disturbance": "normal", "bound": math.inf if unbounded else 0.0, "margin": margin,
                    "guaranteed": proved and not unbounded}  # fmt: skip
        walk = 0.0 if o["prediction"] == "exact" else o["obstacle_walk"] * math.sqrt(scene.dim) * self.period
        bound = o["state_noise"] * math.sqrt(self.planner.robot.nx) + walk
        # a config's own bends inside a period are a prediction error the bound does not count
        bends = o["prediction"] != "exact" and any(m is not None and len(m.breakpoints()) for m in scene.motions)
        guaranteed = proved and not bends and margin >= bound
        return {"disturbance": "bounded", "bound": bound, "margin": margin, "guaranteed": guaranteed}

    def _drift(self, rng: np.random.Generator, scale: float, size) -> np.ndarray:
        """One draw of a disturbance of ``scale`` (a standard deviation, or a bound) under ``mpc.disturbance``."""
        if self.options["disturbance"] == "bounded":
            return rng.uniform(-scale, scale, size)
        return rng.normal(0.0, scale, size)

    def _check_grids(self) -> None:
        """What a re-plan's grid would refuse is refused now, not at step k: the formulation checks the obstacle
        motions (as each re-plan will see them) at the sample times of every step's horizon (a shrinking one
        moves its grid off waypoints that lay on the first)."""
        planner = self.planner
        ocp, formulation = planner.ocp, planner.pipeline.formulation
        start = np.asarray(planner.scene.start, dtype=float)
        for index in range(self.options["steps"]):
            t = index * self.period
            grid = np.linspace(0.0, self._horizon(t), ocp.N + 1)
            try:
                formulation.check_motion(ocp, planner.engine, self._predicted(start, t), grid)
            except ConfigError as exc:
                raise ConfigError(
                    exc.key,
                    f"the re-plan at t = {t:g} s (step {index}): {exc.problem}",
                    accepted=exc.accepted,
                    suggestion=exc.suggestion,
                ) from None

    @staticmethod
    def _holds_still(robot, scene: Scene) -> bool:
        """Whether zero controls are allowed and hold the robot still (checked at the start: holonomic2d's dynamics
        are its controls)."""
        ulb, uub = (np.broadcast_to(np.asarray(b, dtype=float), (robot.nu,)) for b in robot.control_bounds())
        zero = np.zeros(robot.nu)
        drift = np.asarray(ca.Function("f", [], [robot.dynamics(ca.DM(scene.start), ca.DM(zero))])()["o0"]).ravel()
        return not (np.any(ulb > 0) or np.any(uub < 0) or not np.allclose(drift, 0.0))

    @classmethod
    def _check_rest(cls, robot, scene: Scene) -> None:
        """A receding re-plan rests the robot at the goal with zero controls: they must be allowed and hold it
        still."""
        if not cls._holds_still(robot, scene):
            raise ConfigError(
                "mpc.horizon",
                f"robot {robot.name!r} cannot rest at its goal with zero controls, which a receding re-plan holds "
                "it to after its arrival",
                accepted="'shrinking' for this robot",
            )

    def _rest_from(self, t: float) -> float | None:
        """When a receding re-plan at ``t`` rests at the goal (seconds into it): once what is left of the first
        horizon has passed (at least min_horizon and a period; the first plan's end for the first plan); None when
        shrinking."""
        if self.options["horizon"] != "receding":
            return None
        first = self.first_horizon
        floor = min(max(self.options["min_horizon"], self.period), first)
        return max(first - t, floor)

    def _goal_distance(self, state: np.ndarray) -> float:
        """The residual of the robot's terminal constraint at ``state``: how far from the goal it is."""
        return float(np.linalg.norm(np.asarray(self._goal_error(state, self.planner.scene.goal)).ravel()))

    def run(
        self,
        *,
        out: str | Path | None = None,
        progress: Callable[[dict], None] | None = None,
        stop: Callable[[], bool] | None = None,
    ) -> MPCResult:
        """Run the loop; with ``out``, the result so far is written after every step (an interrupt loses nothing).

        ``stop``: asked before every step; True ends the loop as an interrupt does (``sephyr mpc`` asks it
        whether SIGINT or SIGTERM arrived, so the loop stops between steps, never inside CasADi).

        Each step's record: ``index``, ``time``, ``status`` and ``success`` of
        its solve, ``iterations``, ``rounds``, ``solve_time_s`` (the solver
        call), ``preparation_time_s`` (a real-time iteration's hyperplane
        update after its QP, for the next re-plan; 0 otherwise),
        ``step_time_s`` (the whole re-plan: loading, solve, preparation,
        certification), ``objective``, ``followed`` ("new plan", "previous
        plan", or "hold": standing still for a period, :meth:`_fallback`; the
        last record of a stopped loop: "none", no plan to follow, or "unsafe",
        no action that keeps a bounded disturbance's bound),
        ``clearance`` (exact, at the sub-steps of the motion it executed),
        ``proven_clearance`` (the followed plan's: a lower bound at every instant; NaN for a hold),
        ``plan`` (the states of the plan followed, from where the robot was),
        ``horizon`` (this re-plan's) and ``rest_from`` (when a receding re-plan
        had the robot at rest at the goal; NaN otherwise), ``real_time``
        (whether it was a real-time iteration) and ``warm_duals`` (whether the
        solver started from the previous plan's multipliers).
        """
        planner, opts = self.planner, self.options
        scene0 = planner.scene
        tolerance = self.config["certify"]["tolerance"]
        state = np.asarray(scene0.start, dtype=float)
        states, times, controls, steps = [state.tolist()], [0.0], [], []
        plan: _Plan | None = None
        clearance, t = math.inf, 0.0
        status, reason = "step_budget_exhausted", f"the goal was not reached in {opts['steps']} steps"
        noise = np.random.default_rng(np.random.SeedSequence([opts["seed"], 0]))  # execution noise
        try:
            for index in range(opts["steps"]):
                if stop is not None and stop():
                    raise KeyboardInterrupt
                scene = self._predicted(state, t)
                horizon = self._horizon(t)
                real_time = opts["real_time"] and opts["warm_start"] and plan is not None  # the first plan converges
                guess = self._shifted(plan, horizon, real_time) if opts["warm_start"] and plan else None
                t0 = time.perf_counter()
                rest_from = self._rest_from(t)
                solved = self._solve(index, scene, guess, horizon, rest_from, real_time)
                step_time = time.perf_counter() - t0
                if solved.success:
                    plan = _Plan(solved, planner.final_x, planner.final_normals, t, horizon, planner.final_duals)
                    followed = "new plan"
                else:
                    followed = self._fallback(index, plan, scene, state)
                    if followed in ("none", "unsafe"):
                        status = "no_safe_plan" if followed == "none" else "no_safe_action"
                        reason = (
                            f"step {index}: {solved.status} ({solved.reason}), none to follow"
                            if followed == "none"
                            else f"step {index}: {solved.status} ({solved.reason}); neither the previous plan nor "
                            f"a hold keeps the disturbances' bound ({self.safety['bound']:.3g} m) as predicted: "
                            "stopped before the period"
                        )
                        steps.append(self._record(index, t, solved, step_time, followed, math.nan))
                        break
                if followed == "hold":
                    plan, followed_plan = None, [state.tolist()]  # a plan's clock does not survive a halt
                    seg_clearance, drift = self._hold(states, times, controls, noise)
                else:
                    followed_plan = self._remaining(plan)  # from where the robot is
                    seg_clearance, drift = self._execute(plan, states, times, controls, noise)
                clearance = min(clearance, seg_clearance)
                state, t = np.asarray(states[-1]), times[-1]
                record = self._record(index, scene.time, solved, step_time, followed, seg_clearance)
                record["plan"], record["horizon"] = followed_plan, horizon
                record["rest_from"] = math.nan if rest_from is None else scene.time + rest_from
                record["real_time"] = real_time
                record["warm_duals"] = bool(solved.solver_stats.get("warm_duals", False))
                record["proven_clearance"] = math.nan if plan is None else plan.result.proven_clearance
                record["drift"] = drift
                steps.append(record)
                if progress:
                    progress(record)
                if seg_clearance < -tolerance:
                    status, reason = "collision", f"step {index}: the motion executed penetrates {-seg_clearance:.3g} m"
                    break
                if self._goal_distance(state) <= opts["goal_tolerance"]:
                    status, reason = "goal_reached", ""
                    break
                if out is not None:  # not an outcome yet: a reader of the file (or a killed run's) must see that
                    running = f"the loop is running: {len(steps)} steps done, the file is rewritten after each"
                    self._result("running", running, states, times, controls, clearance, steps).write(out)
        except KeyboardInterrupt:  # Ctrl-C, and SIGTERM under `sephyr mpc`
            status, reason = "interrupted", f"interrupted after {len(steps)} steps"
        except BaseException as exc:  # what was executed is still written, then the error goes on
            if out is not None:
                failed = f"stopped after {len(steps)} steps by {type(exc).__name__}: {exc}"
                with contextlib.suppress(OSError):  # a full disk must not hide the error itself
                    self._result("error", failed, states, times, controls, clearance, steps).write(out)
            raise
        result = self._result(status, reason, states, times, controls, clearance, steps)
        if out is not None:
            result.write(out)
        return result

    def _solve(self, index: int, scene: Scene, guess, horizon: float, rest_from: float | None, real_time: bool):
        """A re-plan; one whose start or goal the robot cannot stand on (an obstacle there, as predicted or
        reached by noise) is a failed plan, not bad input, once the loop runs, or from the first plan on when
        the planner does not see the config's scene (obstacles only predicted, or on a walk it knows)."""
        try:
            return self.planner.solve(
                scene, warm_start=guess, horizon=horizon, rest_from=rest_from, real_time=real_time
            )
        except ConfigError as exc:
            own_scene = self.options["prediction"] == "exact" and self.world is self.planner.scene
            if exc.key not in ("scenario.start", "scenario.goal") or (index == 0 and own_scene):
                raise
            return _Refused("endpoint_in_collision", f"{exc.key}: {exc.problem}")

    def _horizon(self, t: float) -> float:
        """This re-plan's horizon: what is left of the first, down to ``mpc.min_horizon`` and one period
        (shrinking), or all of it. What is left within rounding of a period is that period (k periods of
        floating-point time need not add up to the first horizon exactly)."""
        first = self.first_horizon
        if self.options["horizon"] == "receding":
            return first
        floor = min(max(self.options["min_horizon"], self.period), first)
        left = first - t
        return max(left, floor) if abs(left - floor) > 1e-9 * first else floor

    def _fallback(self, index: int, plan: _Plan | None, scene: Scene, state: np.ndarray) -> str:
        """What the robot does when a re-plan fails: "previous plan", "hold" or "none" (the loop stops).

        The last certified plan, while it lasts. It was certified against the
        obstacles as predicted then, which are the truth when the robot executes
        exactly among obstacles it knows: it is followed, and without one the
        loop stops. Otherwise the world may have left that prediction (noise,
        obstacles on a walk), so the plan's next period is checked first
        against the obstacles as predicted now, from where the robot is. If it
        would meet one, or no plan is left, the robot holds still for the period
        (zero controls, for a robot they hold still), unless holding would meet
        an obstacle sooner than the plan; either is executed and certified
        against the true obstacles as any motion is (measured: 8 of the 10
        collisions of the 40 mispredicted loops happened while following a stale
        plan). A loop whose first plan fails stops, as before.
        """
        usable = plan is not None and plan.elapsed + self.period <= plan.horizon * (1 + 1e-9)
        if self.executes_plans_exactly or index == 0:
            return "previous plan" if usable else "none"
        tolerance = self.config["certify"]["tolerance"]
        bounded = self.options["disturbance"] == "bounded"
        need = self.safety["bound"] - tolerance if bounded else -tolerance  # the predicted clearance that is safe
        follow = -math.inf
        if usable:
            fine, at = self._period_motion(plan, state)
            follow = self._clearance(fine, at - scene.time, scene)
            if follow >= need or not self.can_hold:
                return "previous plan" if follow >= need or not bounded else "unsafe"
        elif not self.can_hold:
            return "none"
        t = plan.start_time + plan.elapsed if plan is not None else scene.time
        fine, at = self._held_motion(t, state)  # absolute: the scene's clock below
        hold = self._clearance(fine, at - scene.time, scene)
        if bounded:
            return "hold" if hold >= need else "unsafe"
        return "hold" if hold >= follow else "previous plan"

    def _period_motion(self, plan: _Plan, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The plan's motion over the next period from ``state`` (shifted there, no noise): states (nx, refine + 1)
        and absolute times."""
        ocp = self.planner.ocp
        ocp.horizon = plan.horizon
        end = min(plan.elapsed + self.period, plan.horizon)
        fine_t = np.linspace(plan.elapsed, end, self.options["refine"] + 1)
        planned = ocp.states_at(plan.x, fine_t)
        return planned + (np.asarray(state, dtype=float) - planned[:, 0])[:, None], plan.start_time + fine_t

    def _held_motion(self, t: float, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Standing still at ``state`` for the next period from absolute time ``t``."""
        fine_t = t + np.linspace(0.0, self.period, self.options["refine"] + 1)
        return np.repeat(np.asarray(state, dtype=float)[:, None], len(fine_t), axis=1), fine_t

    def _clearance(self, fine: np.ndarray, times: np.ndarray, scene: Scene) -> float:
        """The least exact distance of the states ``fine`` from the obstacles of ``scene`` at ``times`` on the
        scene's own clock: the true world's starts at 0, a re-plan's prediction at its ``time``."""
        ocp = self.planner.ocp
        ocp.scene = scene
        dist, _ = checked_distances(ocp, fine, self.planner.pipeline.certifier, self.config["certify"]["screen"], times)
        return float(dist.min()) if dist.size else math.inf

    def _hold(self, states: list, times: list, controls: list, noise) -> tuple[float, float]:
        """Stand still for one period (zero controls, execution noise drifting as in :meth:`_execute`); the exact
        clearance of that from the true obstacles, and the drift."""
        refine = self.options["refine"]
        state, t = np.asarray(states[-1], dtype=float), times[-1]
        sigma = self.options["state_noise"]
        drift = self._drift(noise, sigma, state.shape[0]) if sigma > 0 else np.zeros(state.shape[0])
        held, fine_t = self._held_motion(t, state)
        fine = held + drift[:, None] * np.linspace(0.0, 1.0, refine + 1)[None, :]
        clearance = self._clearance(fine, fine_t, self.world)  # the true obstacles: absolute times
        controls.append(np.zeros(self.planner.robot.nu).tolist())
        states.append(fine[:, -1].tolist())
        times.append(float(fine_t[-1]))
        return clearance, float(np.linalg.norm(drift))

    def _execute(self, plan: _Plan, states: list, times: list, controls: list, noise) -> tuple[float, float]:
        """Execute ``plan`` for one period from where the robot is (appended to the lists); the exact clearance
        of that motion from the true obstacles, and how far execution noise moved the robot off the plan.

        Where the robot is off the plan (noise in an earlier period, then a failed re-plan), the plan's motion
        is executed from where it is: shifted by the offset, which is the motion of the plan's controls for a
        robot whose dynamics do not depend on its position (holonomic2d). ``mpc.state_noise`` adds a seeded
        normal drift that grows linearly over the period.

        The motion is the transcription's own (``OCP.states_at``: within an interval as it integrates it),
        checked on ``mpc.refine`` sub-steps of the period against the obstacles where they are at each instant.
        Recorded: a state at each of the plan's samples passed and at the period's end, and the control held
        up to each.
        """
        ocp, refine = self.planner.ocp, self.options["refine"]
        ocp.horizon = plan.horizon  # the plan's own, not the last re-plan's: it sets the plan's time steps
        end = min(plan.elapsed + self.period, plan.horizon)
        fine_t = np.linspace(plan.elapsed, end, refine + 1)
        planned = ocp.states_at(plan.x, fine_t)
        offset = np.asarray(states[-1], dtype=float) - planned[:, 0]
        sigma = self.options["state_noise"]
        drift = self._drift(noise, sigma, planned.shape[0]) if sigma > 0 else np.zeros(planned.shape[0])

        def executed(at: np.ndarray, plan_states: np.ndarray) -> np.ndarray:
            ramp = (at - plan.elapsed) / (end - plan.elapsed) if end > plan.elapsed else np.zeros_like(at)
            return plan_states + offset[:, None] + drift[:, None] * ramp[None, :]

        clearance = self._clearance(executed(fine_t, planned), plan.start_time + fine_t, self.world)  # absolute
        # the pieces executed: up to each of the plan's samples inside the period, then to its end
        dt = plan.horizon / ocp.N
        inside = dt * np.arange(1, ocp.N)
        inside = inside[(inside > plan.elapsed * (1 + 1e-9) + 1e-12) & (inside < end * (1 - 1e-9))]
        breaks = np.append(inside, end)
        ends = executed(breaks, ocp.states_at(plan.x, breaks))
        starts = np.concatenate([[plan.elapsed], breaks[:-1]])
        for i, (start, stop) in enumerate(zip(starts, breaks, strict=True)):
            controls.append(self._control_at(plan, float(start)).tolist())
            states.append(ends[:, i].tolist())
            times.append(plan.start_time + float(stop))
        plan.elapsed = float(end)
        return clearance, float(np.linalg.norm(drift))

    def _true_world(self) -> Scene:
        """The scene as it really moves: the config's, its moving obstacles each on a seeded random walk
        (``mpc.obstacle_walk``: a normal velocity change per period) over the loop's whole time."""
        scene, opts = self.planner.scene, self.options
        if not opts["obstacle_walk"] or not scene.moving:
            return scene
        walk = np.random.default_rng(np.random.SeedSequence([opts["seed"], 1]))
        span = opts["steps"] * self.period + self.first_horizon
        grid = self.period * np.arange(math.ceil(span / self.period) + 1)
        motions: list[Motion | None] = []
        for motion in scene.motions:
            if motion is None:
                motions.append(None)
                continue
            velocity = np.cumsum(self._drift(walk, opts["obstacle_walk"], (len(grid) - 1, scene.dim)), axis=0)
            offsets = np.concatenate([np.zeros((1, scene.dim)), np.cumsum(velocity * self.period, axis=0)])
            bends = motion.breakpoints()
            times = np.union1d(grid, bends[(bends > 0) & (bends < grid[-1])])
            walked = np.column_stack([np.interp(times, grid, offsets[:, i]) for i in range(scene.dim)])
            motions.append(Motion(waypoint_times=times, waypoint_offsets=motion.displacement(times) + walked))
        return dataclasses.replace(scene, motions=motions, info=dict(scene.info))

    def _predicted(self, state: np.ndarray, t: float) -> Scene:
        """The scene a re-plan at time ``t`` solves: the robot where it is, the obstacles as ``mpc.prediction``
        sees them (the true motion, or each obstacle's pose and velocity now, extrapolated)."""
        scene0 = self.planner.scene
        motions = self.world.motions
        if self.options["prediction"] == "constant_velocity":
            motions = [None if m is None else self._extrapolated(m, t) for m in motions]
        return dataclasses.replace(scene0, start=state, time=t, info=dict(scene0.info), motions=list(motions))

    def _extrapolated(self, motion: Motion, t: float) -> Motion:
        """``motion`` as seen at ``t``: its displacement then, moving on at its velocity then (the one it has
        just after ``t``), beyond any plan's end."""
        here = motion.displacement([t])[0]
        step = 1e-6 * self.period
        velocity = (motion.displacement([t + step])[0] - here) / step
        reach = self.first_horizon + self.period
        return Motion(
            waypoint_times=np.array([t, t + reach]), waypoint_offsets=np.stack([here, here + reach * velocity])
        )

    @staticmethod
    def _control_at(plan: _Plan, elapsed) -> np.ndarray:
        """The plan's controls held at plan times ``elapsed`` (zero beyond its horizon: the robot rests)."""
        controls = np.asarray(plan.result.controls, dtype=float)
        N = controls.shape[0]
        position = np.atleast_1d(np.asarray(elapsed, dtype=float)) / (plan.horizon / N)
        k = np.minimum(np.floor(position + 1e-9), N - 1).astype(int)
        held = controls[k] * (position < N - 1e-9)[:, None]
        return held[0] if np.ndim(elapsed) == 0 else held

    def _remaining(self, plan: _Plan) -> list:
        """The states of the plan followed from where the robot is on it: that point, then the samples after it."""
        ocp = self.planner.ocp
        ocp.horizon = plan.horizon  # the plan's time steps
        here = ocp.states_at(plan.x, [plan.elapsed])[:, 0]
        sample_times = np.asarray(plan.result.times, dtype=float)
        later = np.asarray(plan.result.trajectory)[sample_times > plan.elapsed + 1e-9 * plan.horizon]
        return [here.tolist(), *later.tolist()]

    def _result(self, status, reason, states, times, controls, clearance, steps) -> MPCResult:
        proven = [s["proven_clearance"] for s in steps if "proven_clearance" in s]
        if not self.executes_plans_exactly:  # the plans' proofs cover their own motion, not the one executed
            proven = [math.nan]
        return MPCResult(
            proven_clearance=min(proven) if proven and not any(math.isnan(p) for p in proven) else math.nan,
            success=status == "goal_reached",
            status=status,
            reason=reason,
            states=list(states),
            times=list(times),
            controls=list(controls),
            min_clearance=clearance,
            steps=list(steps),
            config=self.config.to_dict(),
            scene=self.planner.scene.to_dict(),
            world=self.world.to_dict(),
            safety=dict(self.safety),
        )

    @staticmethod
    def _record(index: int, t: float, solved: Result, step_time: float, followed: str, clearance: float) -> dict:
        return {
            "index": index,
            "time": t,
            "status": solved.status,
            "success": solved.success,
            "iterations": solved.iterations,
            "rounds": solved.solver_stats.get("rounds", 1),
            "solve_time_s": solved.wall_time_s,
            "preparation_time_s": solved.solver_stats.get("t_preparation_s", 0.0),
            "step_time_s": step_time,
            "objective": solved.objective,
            "followed": followed,
            "clearance": clearance,
        }

    def _keeps_planes(self) -> bool:
        """Whether a warm re-plan solved to convergence starts from the previous plan's hyperplanes:
        ``mpc.warm_planes``, under "auto" the solver plugin's ``NLPSolver.warm_planes`` (checked here, once)."""
        choice = self.options["warm_planes"]
        if choice == "auto":
            solver = self.planner.pipeline.solver
            choice = solver.warm_planes
            if choice not in ("classified", "shifted"):
                raise PluginError(
                    f"solver plugin {solver.name!r}: NLPSolver.warm_planes is {choice!r}; "
                    "it must be 'classified' or 'shifted'"
                )
        return choice == "shifted"

    def _shifted(self, plan: _Plan, horizon: float, real_time: bool) -> InitialGuess:
        """The plan from where the robot is on it, on the new plan's grid (``horizon``), and its hyperplanes,
        shifted by the time elapsed; past the plan's end the robot rests at its goal. The controls are the
        plan's, held at each new interval's start (measured: sqpmethod's warm re-plans took a median 2
        iterations with them, 3 with the robot's own controls for the shifted states, the same as cold).

        The hyperplanes come along for a real-time iteration (its preparation moved them for this re-plan) and
        where ``mpc.warm_planes`` (or, under "auto", the solver plugin) says "shifted"; else the re-plan
        classifies its own along the shifted plan (measured over 20 crossing scenes: Fatrop's re-plans 14 -> 7
        iterations, 3.3 -> 1.6 ms median: a shrinking plan's intervals cover other times than the last plan's,
        and planes classified along the guess agree with it)."""
        ocp = self.planner.ocp
        N = ocp.N
        grid = plan.elapsed + np.linspace(0.0, horizon, N + 1)
        ocp.horizon = plan.horizon
        states = ocp.states_at(plan.x, grid)
        normals = plan.normals if real_time or self.keeps_planes else None
        if normals is not None:
            slot = np.floor(grid[: normals.shape[0]] / (plan.horizon / N) + 1e-9).astype(int)
            normals = normals[np.minimum(slot, normals.shape[0] - 1)]
        duals = plan.duals if self.options["warm_duals"] else None  # as they are: same NLP, same rows
        return InitialGuess(states, self._control_at(plan, grid[:-1]).T, None, normals, duals)


@dataclass
class _Refused:
    """A re-plan refused before solving, recorded as a failed plan."""

    status: str
    reason: str
    success: bool = False
    iterations: int = 0
    wall_time_s: float = 0.0
    objective: float = math.nan
    solver_stats: dict = field(default_factory=dict)


@dataclass
class _Plan:
    """The plan being followed: its result, primal vector, final normals, start time, horizon, multipliers, time
    executed."""

    result: Result
    x: np.ndarray
    normals: np.ndarray | None
    start_time: float
    horizon: float  # its fixed horizon (a shrinking horizon changes between plans)
    duals: dict | None = None  # the solver's multipliers at its end (unshifted: a dual warm start's)
    elapsed: float = 0.0  # seconds of it executed


def run_mpc(config: Config | Mapping | str, **kwargs) -> MPCResult:
    """Build the loop of ``config`` and run it (keywords: :meth:`RecedingHorizon.run`'s)."""
    return RecedingHorizon(load_config(config) if not isinstance(config, Config) else config).run(**kwargs)


def print_progress(record: dict, stream=sys.stderr) -> None:
    print(
        f"step {record['index']:3d}  t = {record['time']:6.2f} s  {record['status']:24s} "
        f"{record['iterations']:3d} it  {1e3 * record['solve_time_s']:7.2f} ms  {record['followed']:13s} "
        f"clearance {record['clearance']:.3g} m",
        file=stream,
        flush=True,
    )


__all__ = ["MPCResult", "RecedingHorizon", "run_mpc"]
