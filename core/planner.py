"""Build once, solve many: a planner for one problem structure.

Constructing an NLP and its solver (CasADi expressions, derivatives, Ipopt's
set-up) costs far more than a 2D solve.  A :class:`Planner` builds them once
for a *structure* — robot, transcription and N, formulation, backends, the
obstacle count and each obstacle's vertex count — and takes what changes
between solves as data: start and goal (NLP parameters), obstacles (NLP
parameters of the coupled formulation, hyperplane-engine inputs of the
decoupled one) and the initial guess (a straight line, or a warm start).
A solve of a reused planner is the same computation as a solve of a fresh
one: same NLP, same numbers in, same result out.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .certify import certification_backend, certify, distances
from .config import Config, load_config
from .errors import INPUT_ERRORS, ConfigError, PluginFailure, as_config_error
from .hyperplanes import Filters, HyperplaneEngine
from .interfaces import (
    BroadPhaseBackend,
    Formulation,
    HyperplaneBackend,
    NLPSolver,
    Plugin,
    Robot,
    Scenario,
    Transcription,
)
from .manager import PluginManager, default_manager
from .nlp import SolverOutput
from .ocp import InitialGuess
from .result import Result
from .scene import Scene, check_obstacle_count
from .shapes import Shape
from .shapes.shapes import MAX_COORDINATE, as_numbers


@dataclass
class Pipeline:
    """Every configured plugin, instantiated."""

    config: Config
    robot: Robot
    scenario: Scenario
    transcription: Transcription
    formulation: Formulation
    in_collision: HyperplaneBackend
    collision_free: HyperplaneBackend
    broad_phase: BroadPhaseBackend
    solver: NLPSolver
    filters: Filters
    certifier: BroadPhaseBackend


def instantiate(plugins: PluginManager, kind: str, section: str, table: Mapping[str, Any], selector: str) -> Plugin:
    cls = plugins.get(kind, table[selector], key=f"{section}.{selector}")
    options = {k: v for k, v in table.items() if k != selector}
    try:
        return cls(**options)
    except INPUT_ERRORS as error:
        exc = as_config_error(error)
        if (
            exc.key == section
            or exc.key.startswith(section.split(".")[0] + ".")
            or exc.key.startswith(section.split(".")[0] + "[")
        ):
            raise exc from None
        # plugins name their own option; the full key path is added here
        raise exc.with_key(f"{section}.{exc.key}") from None


def build(config: Config | Mapping | str, plugins: PluginManager | None = None) -> Pipeline:
    plugins = plugins or default_manager()
    cfg = load_config(config, plugins=plugins)
    d = cfg.data
    make = lambda kind, section, selector="name": instantiate(plugins, kind, section, _section(d, section), selector)  # noqa: E731
    return Pipeline(
        config=cfg,
        robot=make("robot", "robot"),
        scenario=make("scenario", "scenario"),
        transcription=make("transcription", "transcription"),
        formulation=make("formulation", "formulation"),
        in_collision=make("hyperplane", "hyperplanes.in_collision", "backend"),
        collision_free=make("hyperplane", "hyperplanes.collision_free", "backend"),
        broad_phase=make("broad_phase", "broad_phase", "backend"),
        solver=make("nlp_solver", "solver"),
        filters=Filters(**d["filters"]),
        certifier=certification_backend(d["certify"]["backend"], plugins),
    )


def _section(data: dict, dotted: str) -> dict:
    node = data
    for part in dotted.split("."):
        node = node[part]
    return node


def check_scene_limits(scene: Scene) -> None:
    """Start, goal and obstacles finite and within the geometry layer's range (±1e6), at most MAX_OBSTACLES
    obstacles (a scene built in Python, not from a config, has been checked by nothing else)."""
    check_obstacle_count(len(scene.obstacles))
    for key in ("start", "goal"):
        value = endpoint(getattr(scene, key), f"scenario.{key}")
        if not np.all(np.isfinite(value)) or np.abs(value).max(initial=0.0) > MAX_COORDINATE:
            raise ConfigError(
                f"scenario.{key}",
                f"got {value.tolist()}",
                accepted=f"finite numbers within ±{MAX_COORDINATE:g} (metres, or the robot's joint units)",
            )
    for i, shape in enumerate(scene.obstacles):
        extent = np.abs(shape.vertices).max(initial=0.0) + shape.inflation
        if not math.isfinite(extent) or extent > MAX_COORDINATE:
            raise ConfigError(
                f"scenario.obstacles[{i}]",
                f"a {shape.kind} reaching {extent:.4g} m from the origin",
                accepted=f"obstacles within ±{MAX_COORDINATE:g} m",
            )


def endpoint(value, key: str) -> np.ndarray:
    """A start or goal as a vector of numbers, or a ConfigError naming ``key``."""
    try:
        arr = as_numbers(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(key, f"got {value!r:.60}: {exc}", accepted="a list of numbers") from None
    if arr.ndim != 1:
        raise ConfigError(key, f"got an array of shape {arr.shape}", accepted="a list of numbers")
    return arr


def check_obstacles(obstacles) -> list[Shape]:
    """``obstacles`` as a list of shapes, or a ConfigError naming the first that is not one."""
    if isinstance(obstacles, str | bytes | Mapping) or not isinstance(obstacles, Sequence):
        raise ConfigError("obstacles", f"got {type(obstacles).__name__}", accepted="a list of sephyr.shapes shapes")
    for i, shape in enumerate(obstacles):
        if not isinstance(shape, Shape):
            raise ConfigError(
                f"obstacles[{i}]",
                f"got {shape!r:.60}",
                accepted="a shape (sephyr.shapes.Circle, Box, Polygon, ...; or shape_from_config of a config table)",
            )
    dims = {shape.dim for shape in obstacles}
    if len(dims) > 1:
        raise ConfigError("obstacles", f"mixes dimensions {sorted(dims)}", accepted="obstacles of one dimension")
    return list(obstacles)


def check_endpoints(ocp, backend: BroadPhaseBackend, tolerance: float, screen: float) -> None:
    """Start or goal inside an obstacle is bad input, not a solver failure (exact distances, screened as certified)."""
    states = ocp.state_values(ocp.nlp.bounds()["x0"])
    dist = distances(ocp, states[:, [0, -1]], backend, screen, np.array([0.0, ocp.horizon]))
    for key, row in (("scenario.start", dist[0]), ("scenario.goal", dist[-1])):
        if row.size and row.min() < -tolerance:
            j, l = np.unravel_index(int(np.argmin(row)), row.shape)
            raise ConfigError(
                key,
                f"the robot there overlaps obstacle {l} (signed distance {row[j, l]:.4g} m)",
                accepted="a start and goal where the robot is collision-free",
            )


def scene_signature(scene: Scene) -> tuple:
    """What a built NLP fixes about a scene: sizes of start and goal, obstacle count, vertex layout and kinds."""
    o = scene.obstacle_primitives
    return (
        np.asarray(scene.start).shape,
        np.asarray(scene.goal).shape,
        scene.dim,
        o.vertices.shape,
        o.mask.tobytes(),
        o.cores,
        tuple(m is not None for m in scene.motions) if scene.moving else (),  # which obstacles move
    )


class Planner:
    """One built NLP and solver for a config's structure; :meth:`solve` as often as needed.

    ``Planner(config)`` builds the plugins, the config's scene, the
    transcription, the formulation and the solver.  ``planner.solve()``
    solves that scene; ``planner.solve(start=..., goal=..., obstacles=...)``
    or ``planner.solve(scene)`` solves another one of the same structure
    (same obstacle count and vertex counts), and ``warm_start`` (a previous
    :class:`~sephyr.result.Result` or an :class:`~sephyr.ocp.InitialGuess`)
    replaces the straight-line initial guess.

    A planner solves one problem at a time: its NLP, solver and hyperplane
    engine are one set of buffers, so calls from several threads wait for
    each other (a lock); for solves in parallel, one planner per thread or
    per process.
    """

    def __init__(self, config: Config | Mapping | str, *, plugins: PluginManager | None = None):
        t0 = time.perf_counter()
        self._lock = threading.Lock()
        self.plugins = plugins or default_manager()
        pipe = build(config, self.plugins)
        self.pipeline = pipe
        self.config = pipe.config
        robot = pipe.robot
        self.robot = robot
        self.scene = self.scene_from(self.config)
        self.ocp = pipe.transcription.transcribe(robot, self.scene)
        check_moving(self.scene, self.ocp)
        slots = pipe.formulation.slots(robot)
        self.engine = HyperplaneEngine(
            robot.primitive_layout(),
            self.scene.obstacle_primitives,
            self.ocp.n_samples,
            pipe.in_collision,
            pipe.collision_free,
            pipe.broad_phase,
            pipe.filters,
            slots,
            slot_obstacles(slots, self.ocp) if self.scene.moving else None,
        )
        pipe.formulation.apply(self.ocp, self.engine)
        self.solver = pipe.solver.build(self.ocp.nlp)
        self.signature = scene_signature(self.scene)
        #: the primal vector and the normals (slots, Nr, No, d) the last solve ended with: a re-plan's (sephyr.mpc)
        self.final_x: np.ndarray | None = None
        self.final_normals: np.ndarray | None = None
        self._horizon = self.ocp.horizon  # the config's: a solve with its own horizon does not keep it
        self._build_time = time.perf_counter() - t0  # charged to the first solve
        self._resolved = self._recorded(self.config.to_dict())

    def _recorded(self, data: dict) -> dict:
        """A resolved config as results record it: the robot's options as it resolved them (e.g. its URDF file)."""
        data["robot"].update(copy.deepcopy(self.robot.config))  # results never share the robot's lists
        return data

    def scene_from(self, config: Config) -> Scene:
        """The scene of ``config``'s scenario section, for this planner's robot."""
        scenario = instantiate(self.plugins, "scenario", "scenario", config.data["scenario"], "name")
        try:
            scene = scenario.build(self.robot)
            check_scene_limits(scene)
            self.robot.check_scene(scene)
        except INPUT_ERRORS as exc:
            raise as_config_error(exc) from None
        return scene

    def accepts(self, scene: Scene) -> bool:
        return scene_signature(scene) == self.signature

    def solve(
        self,
        scene: Scene | None = None,
        *,
        start: Sequence[float] | None = None,
        goal: Sequence[float] | None = None,
        obstacles: Sequence[Shape] | None = None,
        warm_start: Result | InitialGuess | None = None,
        config: Config | None = None,
        horizon: float | None = None,
        progress: Callable[[dict], None] | None = None,
    ) -> Result:
        """Solve ``scene`` (default: the config's), with ``start``/``goal``/``obstacles`` replaced where given.

        ``config``: the resolved config to record in the result when ``scene``
        came from it (a study case); otherwise a scene other than the
        config's own is recorded as an ``explicit`` scenario.  ``horizon``:
        this solve's fixed horizon (s) instead of the config's (a shrinking
        horizon), recorded as ``transcription.horizon``; a transcription
        whose horizon is free or built in refuses it. ``progress``: called after
        each solver iteration with ``{"iteration", "objective", "infeasibility"}``
        (solvers that report iterations: Ipopt, sqpmethod). Concurrent calls wait
        for each other.
        """
        with self._lock:  # CasADi's buffers and the engine's state are shared: two threads at once crashed
            self.solver.watch = progress
            try:
                return self._solve(scene, start, goal, obstacles, warm_start, config, horizon)
            finally:
                self.solver.watch = None

    def _solve(self, scene, start, goal, obstacles, warm_start, config, horizon) -> Result:
        t0 = time.perf_counter()
        own = scene is None and start is None and goal is None and obstacles is None
        if scene is not None and not isinstance(scene, Scene):
            raise ConfigError("scene", f"got {type(scene).__name__}", accepted="a sephyr.scene.Scene, or None")
        scene = scene or self.scene
        if obstacles is not None:
            obstacles = check_obstacles(obstacles)
        if start is not None or goal is not None or obstacles is not None:
            scene = Scene(
                scene.start if start is None else endpoint(start, "start"),
                scene.goal if goal is None else endpoint(goal, "goal"),
                list(scene.obstacles if obstacles is None else obstacles),
                scene.dim if obstacles is None or not obstacles else obstacles[0].dim,
                {} if obstacles is not None else dict(scene.info),
                list(scene.motions) if obstacles is None else [],  # new obstacles: standing still
                scene.time,
            )
        if not own:
            check_scene_limits(scene)
            self.robot.check_scene(scene)
            if not self.accepts(scene):
                raise ConfigError(
                    "scene",
                    f"start {np.shape(scene.start)}, goal {np.shape(scene.goal)}, obstacles "
                    f"{scene.obstacle_primitives.vertices.shape[:2]} does not match the built structure "
                    f"(start {self.signature[0]}, goal {self.signature[1]}, obstacles {self.signature[3][:2]}, cores "
                    f"{self.signature[5]})",
                    accepted="the same number of obstacles, each with the same vertex count and kind, or a new Planner",
                )
        pipe, ocp, engine = self.pipeline, self.ocp, self.engine
        ocp.horizon = self._horizon if horizon is None else self._check_horizon(horizon)
        ocp.scene = scene  # the slots' obstacles below are this scene's, at its sample times
        engine.reset(scene.obstacle_primitives, slot_obstacles(engine.slots, ocp) if scene.moving else None)
        try:
            ocp.load(scene, _initial_guess(warm_start))  # the initial hyperplanes: plugins run here
        except PluginFailure as exc:
            failure = exc
        else:
            failure = None
        cert_options = self.config["certify"]
        tolerance = cert_options["tolerance"]
        check_endpoints(ocp, pipe.certifier, tolerance, cert_options["screen"])
        build_time = time.perf_counter() - t0 + self._build_time
        self._build_time = 0.0
        if config is not None:
            resolved = self._recorded(config.to_dict())
        else:  # every result owns its config: the planner's stays as built
            resolved = copy.deepcopy(self._resolved)
            if not own:
                resolved["scenario"] = {
                    "name": "explicit",
                    **{k: v for k, v in scene.to_dict().items() if k in ("start", "goal", "obstacles")},
                    "time": float(scene.time),
                }
        if horizon is not None:
            resolved["transcription"]["horizon"] = float(horizon)
        out = self.solver.solve() if failure is None else _plugin_failure(ocp, failure)
        finish: dict = {}
        if failure is None and pipe.formulation.wants_frozen_finish(out, engine):
            out, finish = self._frozen_finish(out)
        self.final_x = out.x
        self.final_normals = pipe.formulation.final_normals(ocp, engine, out.x)
        return self._result(scene, out, build_time, resolved, finish)

    def _check_horizon(self, horizon: float) -> float:
        if self.ocp.horizon_parameter is None:
            raise ConfigError(
                "horizon",
                "this transcription's horizon cannot change between solves"
                + (" (it is free: transcription.free_time = true)" if self.ocp.time_block else ""),
                accepted="multiple_shooting with free_time = false, or a new Planner",
            )
        if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
            raise ConfigError("horizon", f"got {horizon!r}", accepted="a finite number of seconds > 0")
        return float(horizon)

    def _frozen_finish(self, first: SolverOutput) -> tuple[SolverOutput, dict]:
        """Solve again from ``first``'s last iterate with the hyperplanes frozen: a fixed, linearly constrained NLP."""
        self.ocp.nlp.set_initial_vector(first.x)
        self.engine.frozen = True
        try:
            second = self.solver.solve()
        finally:
            self.engine.frozen = False
        reason = second.reason
        if not second.success:
            reason = f"{first.status}, then with the hyperplanes frozen {second.status}" + (
                f" ({second.reason})" if second.reason else ""
            )
        out = dataclasses.replace(
            second,
            iterations=first.iterations + second.iterations,
            wall_time_s=first.wall_time_s + second.wall_time_s,
            reason=reason,
        )
        return out, {"first_status": first.status, "first_iterations": first.iterations}  # the second: solver_status

    def _result(self, scene: Scene, out, build_time: float, resolved: dict, finish: dict) -> Result:
        pipe, ocp, engine = self.pipeline, self.ocp, self.engine
        cert_options = self.config["certify"]
        cert, sample_distances = certify(
            ocp,
            out.x,
            pipe.certifier,
            refine=cert_options["refine"],
            margin=cert_options["margin"],
            tolerance=cert_options["tolerance"],
            screen=cert_options["screen"],
        )
        success = out.success and cert.collision_free
        status, reason = out.status, out.reason
        if out.success and not cert.collision_free:
            status = "collision"
            w = cert.worst_pair
            reason = (
                f"the solver converged ({out.status}) but the trajectory collides: "
                f"clearance {cert.min_clearance:.3g} m at sample {w['sample']} (obstacle {w['obstacle']})"
            )
        elif success and cert.inter_sample_collision and cert_options["between_samples"] == "fail":
            success, status = False, "inter_sample_collision"
            w = cert.worst_pair_continuous
            reason = (
                f"the solver converged ({out.status}) and the samples are clear, but between samples "
                f"{w['interval']} and {w['interval'] + 1} (t = {w['time']:.3g} s) the robot penetrates obstacle "
                f"{w['obstacle']} by {-w['distance']:.3g} m; formulation.between_samples = 'swept' keeps whole "
                "intervals clear, certify.between_samples = 'warn' accepts it"
            )
        elif success and cert.unproven_between_samples and cert_options["between_samples"] == "fail":
            success, status = False, "unproven_between_samples"
            w = cert.between_samples["worst"]
            reason = (
                f"the solver converged ({out.status}) and the samples and sub-steps are clear, but between samples "
                f"{w['interval']} and {w['interval'] + 1} the clearance of robot primitive {w['robot_primitive']} "
                f"from obstacle {w['obstacle']} is proved only >= {w['bound']:.3g} m; formulation.between_samples = "
                "'swept' keeps whole intervals clear, certify.between_samples = 'warn' accepts it"
            )
        s = engine.stats
        n_ls, n_qp = s.n_ls, s.n_qp
        if pipe.formulation.counts_initialisation:
            n_ls, n_qp = n_ls + s.n_ls_init, n_qp + s.n_qp_init
        return Result(
            success=bool(success),
            status=status,
            reason=reason,
            iterations=out.iterations,
            wall_time_s=out.wall_time_s,
            wall_per_iter_s=out.wall_time_s / max(out.iterations, 1),
            build_time_s=build_time,
            objective=out.objective,
            n_ls=n_ls,
            n_qp=n_qp,
            t_ls_s=s.t_ls_s,
            t_qp_s=s.t_qp_s,
            min_clearance=cert.min_clearance,
            min_clearance_continuous=cert.min_clearance_continuous,
            collision_free=cert.collision_free,
            inter_sample_collision=cert.inter_sample_collision,
            solver_status=out.status,
            n_qp_fallback=s.n_qp_fallback,
            trajectory=ocp.state_values(out.x).T.tolist(),
            controls=ocp.control_values(out.x).T.tolist(),
            times=ocp.sample_times(out.x).tolist(),
            final_time_s=ocp.final_time(out.x) if ocp.time_block else None,
            scene=scene.to_dict(),
            config=resolved,
            hyperplanes=s.summary(),
            solver_stats=out.stats,
            worst_pair=cert.worst_pair,
            certificate=cert.to_dict(),
            finish=finish,
            proven_clearance=cert.between_samples.get("proven_clearance", math.nan),
            between_samples=cert.between_samples.get("method", ""),
            active_hyperplanes=active_hyperplanes(
                engine,
                sample_distances
                if not engine.slots.swept
                else engine.distances(ocp.sample_vertices(ocp.state_values(out.x))),
                max(pipe.filters.broad_phase_ls, pipe.filters.broad_phase_qp),
            ),
        )


def check_moving(scene: Scene, ocp) -> None:
    """Moving obstacles are placed at the samples' times, which a free final time would make unknown."""
    if scene.moving and ocp.time_block:
        raise ConfigError(
            "transcription.free_time",
            "moving obstacles need the samples' times, and a free final time leaves them open",
            accepted="free_time = false (a fixed horizon) with moving obstacles",
        )


def slot_obstacles(slots, ocp):
    """Each slot's obstacles, for a scene whose obstacles move (fixed horizon: the sample times are known)."""
    try:
        return slots.moving_obstacles(ocp.scene, ocp.horizon_sample_times())
    except INPUT_ERRORS as exc:
        raise as_config_error(exc) from None


def _plugin_failure(ocp, exc: PluginFailure) -> SolverOutput:
    """The result of a solve a plugin broke before the solver started: the initial guess, not solved."""
    x0 = ocp.nlp.bounds()["x0"]
    return SolverOutput(x0, math.nan, np.full(ocp.nlp.n_constraints, np.nan), False, "plugin_error", 0, 0.0, str(exc))


def _initial_guess(warm_start: Result | InitialGuess | None) -> InitialGuess | None:
    if warm_start is None or isinstance(warm_start, InitialGuess):
        return warm_start
    if isinstance(warm_start, Result):
        return InitialGuess(
            np.asarray(warm_start.trajectory, dtype=float).T,
            np.asarray(warm_start.controls, dtype=float).T,
            warm_start.final_time_s,
        )
    raise ConfigError(
        "warm_start",
        f"got a {type(warm_start).__name__}",
        accepted="a sephyr Result or a sephyr.InitialGuess(states, controls, final_time)",
    )


def active_hyperplanes(engine: HyperplaneEngine, dist: np.ndarray, threshold: float) -> list[dict]:
    """The final hyperplanes of the pairs that matter (within the broad-phase threshold)."""
    if dist.size == 0:
        return []
    rows = []
    for k, j, l in zip(*np.nonzero(dist <= threshold), strict=True):
        rows.append(
            {
                "sample": int(k),  # the slot: its sample, or in swept mode the first of its interval's two
                "samples": list(engine.slots.samples(int(k))),
                "robot_primitive": int(j),
                "obstacle": int(l),
                "normal": engine.w[k, j, l].tolist(),
                "offset": float(engine.offset[k, j, l]),
            }
        )
    return rows


class PlannerCache:
    """Planners kept by structure, so cases that differ only in scene data share one build.

    A config's structure is everything but its ``scenario`` section, plus
    the signature of the scene that section makes (obstacle count, vertex
    counts, kinds).  At most ``size`` planners are kept, least recently used
    dropped first.
    """

    def __init__(self, plugins: PluginManager | None = None, size: int = 8):
        self.plugins = plugins or default_manager()
        self.size = size
        self._planners: OrderedDict[tuple, Planner] = OrderedDict()
        self._lock = threading.Lock()
        self.builds = 0  # planners built: how well the cache serves

    def solve(self, config: Config | Mapping | str) -> Result:
        cfg = load_config(config, plugins=self.plugins)
        with self._lock:  # threads may share a cache: its planners' own locks keep their solves apart
            planner, scene = self._planner_for(cfg)
        return planner.solve(scene, config=cfg)

    def _planner_for(self, cfg: Config) -> tuple[Planner, Scene | None]:
        """The planner of ``cfg``'s structure (built if there is none) and its scene (None: the planner's own)."""
        family = json.dumps({k: v for k, v in cfg.data.items() if k != "scenario"}, sort_keys=True, default=str)
        donor = next((p for (f, _), p in self._planners.items() if f == family), None)
        if donor is not None:  # its robot makes this case's scene; a planner of that layout may exist
            scene = donor.scene_from(cfg)
            key = (family, scene_signature(scene))
            if key in self._planners:
                self._planners.move_to_end(key)
                return self._planners[key], scene
        planner = Planner(cfg, plugins=self.plugins)
        self.builds += 1
        self._planners[(family, planner.signature)] = planner
        while len(self._planners) > self.size:
            self._planners.popitem(last=False)
        return planner, None
