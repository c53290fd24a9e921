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

import numpy as np

from .certify import EXACT_REACH, certify, check_endpoints, judge, planned_layout
from .config import Config, load_config
from .engine import HyperplaneEngine, active_hyperplanes
from .errors import INPUT_ERRORS, ConfigError, PluginFailure, as_config_error
from .manager import PluginManager, default_manager
from .nlp import SolverOutput
from .ocp import InitialGuess
from .pipeline import build, instantiate
from .result import Result, options_text
from .scene import Scene, check_obstacles, check_scene_limits, endpoint, scene_signature
from .shapes import Shape

#: the counts and times a result of several solves sums (besides iterations and wall time)
_SUMMED = ("build_time_s", "n_ls", "n_qp", "t_ls_s", "t_qp_s", "n_qp_fallback")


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
        self.ocp.path_guesser = lambda scene, fractions: pipe.initial_guess.states(robot, scene, fractions)
        #: the transcription's constraint rows (dynamics, start, goal): where they hold, the states are a motion
        self._motion_rows = self.ocp.nlp.n_constraints
        check_moving(self.scene, self.ocp)
        slots = pipe.formulation.slots(robot, self.scene)
        self.engine = HyperplaneEngine(
            planned_layout(robot.primitive_layout(), self.config.data["certify"]["margin"]),
            self.scene.obstacle_primitives,
            self.ocp.n_samples,
            pipe.in_collision,
            pipe.collision_free,
            pipe.broad_phase,
            pipe.filters,
            slots,
            slot_obstacles(slots, self.ocp) if self.scene.moving else None,
            self.ocp.fixed_samples,
        )
        pipe.formulation.apply(self.ocp, self.engine)
        self.solver = pipe.solver.build(self.ocp.nlp)
        self._real_time_solver = None  # built on first use (``real_time_solver``)
        self._warm_solver = None  # built on first use (``warm_solver``)
        self._swept: Planner | None = None  # built on first use (``_then_swept``)
        self._retries: dict[str, Planner] = {}  # a planner per retry's options, built on first use (``_retried``)
        #: whether a failed solve asks the formulation for a last one (:meth:`Formulation.fallback_options`); off
        #: on a second planner (``_sibling``): the planner that made it falls back once, after all its own tries
        self.falls_back = True
        self.signature = scene_signature(self.scene)
        #: the primal vector, the normals (slots, Nr, No, d) and the solver's multipliers (None: not kept) the last
        #: solve ended with: a re-plan's warm start (sephyr.mpc)
        self.final_x: np.ndarray | None = None
        self.final_normals: np.ndarray | None = None
        self.final_duals: dict | None = None
        self._horizon = self.ocp.horizon  # the config's: a solve with its own horizon does not keep it
        self._rest_from = self.ocp.rest_from  # the same for a rest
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
        rest_from: float | None = None,
        real_time: bool = False,
        progress: Callable[[dict], None] | None = None,
    ) -> Result:
        """Solve ``scene`` (default: the config's), with ``start``/``goal``/``obstacles`` replaced where given.

        ``config``: the resolved config to record in the result when ``scene``
        came from it (a study case); otherwise a scene other than the
        config's own is recorded as an ``explicit`` scenario.  ``horizon``:
        this solve's fixed horizon (s) instead of the config's (a shrinking
        horizon), recorded as ``transcription.horizon``; a transcription
        whose horizon is free or built in refuses it. ``rest_from``: this solve's
        ``transcription.rest_from``, zero controls from the first sample at or
        after this many seconds into the plan, so a robot that zero controls hold
        still is at the goal from then on (a receding horizon's arrival, then
        rest: ``sephyr mpc``); recorded in the result's config. ``real_time``: one
        iteration of :meth:`real_time_solver` from the warm start; its iterate is a
        success (status ``real_time_iterate``) when it is a motion (the
        transcription's constraints and the bounds hold to ``certify.tolerance``)
        and exact geometry certifies it as any plan (``sephyr mpc``'s
        ``mpc.real_time``); recorded as ``solver_stats["real_time"]``. A warm start's
        ``duals`` go to the solver's :meth:`warm_solver` (recorded as
        ``solver_stats["warm_duals"]``), or nowhere if it has none. ``progress``: called after
        each solver iteration with ``{"iteration", "objective", "infeasibility"}``
        (solvers that report iterations: Ipopt, sqpmethod). Concurrent calls wait
        for each other. With ``formulation.between_samples = "samples_then_swept"``
        (``auto``'s choice for a robot that turns), a plan that is not a success
        is solved again with swept hyperplanes on a second planner (built on first
        use), from the plan when it converged clear at the samples, and from the
        start where that fails; the result is the last solve's, with every solve's
        iterations and times, and its ``finish`` says so (``first_status``,
        ``then = "swept"``). A failed solve for which the formulation asks for
        another try (:meth:`Formulation.retry_options`: a decoupled plane budget
        that overflowed) is solved once more on a planner with those options, from
        the same start (``then = "retry"``). One that still failed after all that,
        for which the formulation asks for a last try
        (:meth:`Formulation.fallback_options`: ``formulation.budget_fallback``), is
        solved once more in the same way with those options.
        """
        with self._lock:  # CasADi's buffers and the engine's state are shared: two threads at once crashed
            guess = _initial_guess(warm_start)
            duals = guess.duals if guess is not None and not real_time else None
            if duals is not None and not isinstance(duals, Mapping):
                raise ConfigError(
                    "warm_start.duals", f"got a {type(duals).__name__}", accepted="a planner's final_duals (a dict)"
                )
            solver = self.real_time_solver() if real_time else self.warm_solver() if duals is not None else None
            if solver is None:  # no dual warm start to give, or no solver that takes one
                solver, duals = self.solver, None
            solver.watch = progress
            try:
                result = self._solve(scene, start, goal, obstacles, guess, config, horizon, rest_from, solver, duals)
            finally:
                solver.watch = None
            formulation = self.pipeline.formulation
            retry = None if real_time or result.success else formulation.retry_options(self.engine)
            if retry is not None:  # its planner goes on to swept hyperplanes itself where this one would
                result = self._retried(
                    result, retry, scene, start, goal, obstacles, guess, config, horizon, rest_from, progress
                )
            elif self.engine.slots.then_swept and not real_time and not result.success:
                result = self._then_swept(
                    result, scene, start, goal, obstacles, guess, config, horizon, rest_from, progress
                )
            last = (
                None
                if real_time or result.success or not self.falls_back
                else formulation.fallback_options(self.engine)
            )
            if last is not None:
                result = self._retried(
                    result, last, scene, start, goal, obstacles, guess, config, horizon, rest_from, progress
                )
            return result

    def _then_swept(self, first: Result, scene, start, goal, obstacles, guess, config, horizon, rest_from, progress):
        """``first`` (sample-wise hyperplanes) was not proved clear: solve again with swept ones on a second
        planner (built on first use), from ``first`` when it converged clear at the samples, and where that
        fails, or ``first`` did not converge, from this solve's own start.  The result is the last swept solve's,
        with every solve's counts and times and this planner's config; ``finish`` records the first's status
        and iterations (and the warm swept solve's status when a cold one followed it).

        Measured on the 18 of 60 UR5 scenes whose sample-wise plan cut (docs/between_samples.md): from that
        plan, 16 swept solves were proved; from the start 16 too, but not the same: one of the two the warm
        solve lost, the cold one proved.
        """
        if self._swept is None:
            self._swept = self._sibling({"between_samples": "swept"})
        own_start = _own_start(guess)

        def swept(warm):
            return self._swept.solve(
                scene,
                start=start,
                goal=goal,
                obstacles=obstacles,
                warm_start=warm,
                config=config,
                horizon=horizon,
                rest_from=rest_from,
                progress=progress,
            )

        solves = [first]
        finish = {"first_status": first.status, "first_iterations": first.iterations, "then": "swept"}
        if first.status == "inter_sample_collision":
            solves.append(swept(_initial_guess(first)))
            if not solves[-1].success:
                finish["warm_status"] = solves[-1].status
        if len(solves) == 1 or not solves[-1].success:
            solves.append(swept(own_start))
        last = solves[-1]
        if last.finish:
            finish["swept_finish"] = last.finish
        reason = last.reason and f"with sample-wise hyperplanes {first.status}; then with swept ones: {last.reason}"
        return self._combined(solves, finish, reason)

    def _retried(
        self, first: Result, retry: dict, scene, start, goal, obstacles, guess, config, horizon, rest_from, progress
    ):
        """``first`` failed, and the formulation asks for one more solve with ``retry``, its options on a second
        planner (the last two such ones are kept): the same problem from the same start
        (:meth:`Formulation.retry_options`: a decoupled plane budget that had too few rows;
        :meth:`Formulation.fallback_options`: one with every row, after all else failed).  The result is the
        second solve's with both solves' counts and times and this planner's config; ``finish`` records the
        first's status, iterations and own ``finish`` (``first_finish``) and the options (``then = "retry"``,
        ``retry``).

        Measured (docs/scaling.md): the huge maps of seed 11 from OMPL's path, whose budget of 2 rows overflowed,
        failed at m = 2 000, 10 000 and 20 000 with it and solve with the grown budget.
        """
        key = options_text(retry)
        if key not in self._retries:
            while len(self._retries) >= 2:  # a grown budget's and the fallback's: a map's NLP can be large
                del self._retries[next(iter(self._retries))]
            self._retries[key] = self._sibling(retry)
        second = self._retries[key].solve(
            scene,
            start=start,
            goal=goal,
            obstacles=obstacles,
            warm_start=_own_start(guess),
            config=config,
            horizon=horizon,
            rest_from=rest_from,
            progress=progress,
        )
        finish = {"first_status": first.status, "first_iterations": first.iterations, "then": "retry", "retry": retry}
        if first.finish:  # the first was itself more than one solve (swept hyperplanes, a grown budget)
            finish["first_finish"] = first.finish
        if second.finish:
            finish["retry_finish"] = second.finish
        reason = second.reason and f"{first.status}; then with formulation {options_text(retry)}: {second.reason}"
        return self._combined([first, second], finish, reason)

    def _sibling(self, formulation: dict) -> Planner:
        """A second planner of this config with these formulation options, sharing this one's initial guesser (the
        same robot and scenes, so a global path is searched once)."""
        data = self.config.to_dict()
        data["formulation"].update(formulation)
        sibling = Planner(data, plugins=self.plugins)
        sibling.pipeline.initial_guess = self.pipeline.initial_guess
        sibling.falls_back = False
        return sibling

    def _combined(self, solves: list[Result], finish: dict, reason: str) -> Result:
        """The last of ``solves`` (each from the same problem), with all their iterations, times and counts, the
        first's config and initial guess, and ``finish``."""
        first, last = solves[0], solves[-1]
        self.final_x = self.final_normals = self.final_duals = None  # another NLP's: no warm start for this one
        iterations, wall = sum(r.iterations for r in solves), sum(r.wall_time_s for r in solves)
        stats = dict(last.solver_stats)
        if "initial_guess" in first.solver_stats:  # the cold start all the solves came from
            stats.setdefault("initial_guess", first.solver_stats["initial_guess"])
        return dataclasses.replace(
            last,
            reason=reason,
            iterations=iterations,
            wall_time_s=wall,
            wall_per_iter_s=wall / max(iterations, 1),
            **{k: sum(getattr(r, k) for r in solves) for k in _SUMMED},
            config=first.config,
            finish=finish,
            solver_stats=stats,
        )

    def real_time_solver(self):
        """The solver plugin's real-time variant (:meth:`~sephyr.interfaces.NLPSolver.real_time`), built once on this
        planner's NLP; a ``ConfigError`` keyed ``solver.name`` when the plugin has none."""
        if self._real_time_solver is None:
            variant = self.pipeline.solver.real_time()
            if variant is None:
                raise ConfigError(
                    "solver.name",
                    f"{self.pipeline.solver.name!r} has no real-time iteration (one iteration per solve)",
                    accepted="a solver plugin whose real_time() gives one (docs/moving.md)",
                )
            self._real_time_solver = variant.build(self.ocp.nlp)
        return self._real_time_solver

    def warm_solver(self):
        """The solver plugin's variant that starts from given multipliers (:meth:`NLPSolver.warm_started`), built
        once on this planner's NLP (the plugin's own built solver when it is the plugin itself); None: none."""
        if self._warm_solver is None:
            variant = self.pipeline.solver.warm_started()
            if variant is None:
                return None
            self._warm_solver = self.solver if variant is self.pipeline.solver else variant.build(self.ocp.nlp)
        return self._warm_solver

    def _prepare_next(self, out: SolverOutput) -> SolverOutput:
        """The NLP's iteration hooks at a real-time iterate (the hyperplanes' update after its QP), run once the
        solve has returned: the preparation of the next re-plan, which the plan's recipient need not wait for
        (acados' preparation phase), timed as ``t_preparation_s`` and not in the solve's wall time."""
        t0 = time.perf_counter()
        failed = self.ocp.nlp.run_iteration_hooks(out)
        if failed is not None:
            return failed
        return dataclasses.replace(out, stats={**out.stats, "t_preparation_s": time.perf_counter() - t0})

    def _iterate_verdict(self, out: SolverOutput) -> SolverOutput:
        """A real-time iterate is a plan when its states are a motion: the transcription's rows and the variable
        bounds hold to ``certify.tolerance`` (the collision rows need not: exact geometry judges the plan)."""
        if out.success:
            return out  # it converged in one iteration
        bounds, n = self.ocp.nlp.bounds(), self._motion_rows
        g, x = np.asarray(out.g[:n], dtype=float), np.asarray(out.x, dtype=float)
        parts = (bounds["lbg"][:n] - g, g - bounds["ubg"][:n], bounds["lbx"] - x, x - bounds["ubx"])
        violation = max(float(np.max(p, initial=0.0)) for p in parts)
        if any(np.isnan(p).any() for p in parts):
            violation = math.nan
        stats = {**out.stats, "motion_violation": violation}
        if violation <= self.config["certify"]["tolerance"]:
            return dataclasses.replace(out, success=True, status="real_time_iterate", reason="", stats=stats)
        reason = f"the iterate is no motion: the transcription's constraints are violated by {violation:.3g}"
        return dataclasses.replace(out, reason=reason, stats=stats)

    def _solve(self, scene, start, goal, obstacles, guess, config, horizon, rest_from, solver, duals) -> Result:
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
        ocp.rest_from = self._rest_from if rest_from is None else self._check_rest(rest_from)
        ocp.scene = scene  # the slots' obstacles below are this scene's, at its sample times
        engine.reset(scene.obstacle_primitives, slot_obstacles(engine.slots, ocp) if scene.moving else None)
        try:
            ocp.load(scene, guess)  # the initial hyperplanes: plugins run here
        except PluginFailure as exc:
            failure = exc
        else:
            failure = None
        cert_options = self.config["certify"]
        tolerance = cert_options["tolerance"]
        if failure is None:  # a plugin that broke the load left the initial guess unset
            check_endpoints(ocp, pipe.certifier, tolerance, cert_options["screen"])
        build_time = time.perf_counter() - t0 + self._build_time
        self._build_time = 0.0
        # the result's and, for a given scene, its config's (11 ms per 1 000 boxes; a copy of them, 3)
        scene_record = scene.to_dict()
        if config is not None:
            resolved = self._recorded(config.to_dict())
        else:  # every result owns its config: the planner's stays as built
            resolved = copy.deepcopy(self._resolved)
            if not own:
                resolved["scenario"] = {
                    "name": "explicit",
                    **{k: copy.deepcopy(v) for k, v in scene_record.items() if k in ("start", "goal", "obstacles")},
                    "time": float(scene.time),
                }
        if horizon is not None:
            resolved["transcription"]["horizon"] = float(horizon)
        if rest_from is not None:
            resolved["transcription"]["rest_from"] = float(rest_from)
        real_time = solver is self._real_time_solver
        guessed = pipe.initial_guess.report() if guess is None else {}
        if failure is not None:
            out = _plugin_failure(ocp, failure)
        else:
            out = solver.solve() if duals is None else solver.solve(duals=duals)
            if duals is not None:
                out.stats["warm_duals"] = True
        if guessed:
            out.stats["initial_guess"] = guessed
        finish: dict = {}
        if failure is None and not real_time:
            out = self._reassigned(solver, out)
        if failure is None and real_time:
            out = self._prepare_next(self._iterate_verdict(out))
            out.stats["real_time"] = True
        elif failure is None and pipe.formulation.wants_frozen_finish(out, engine):
            out, finish = self._frozen_finish(out)
        self.final_x = out.x
        self.final_normals = pipe.formulation.final_normals(ocp, engine, out.x)
        self.final_duals = solver.last_duals if failure is None and not finish else None
        return self._result(scene_record, out, build_time, resolved, finish)

    def _check_rest(self, rest_from: float) -> float:
        ocp = self.ocp
        if not ocp.rests:
            raise ConfigError(
                "rest_from",
                "this transcription cannot rest the robot"
                + (" (its final time is free: transcription.free_time = true)" if ocp.time_block else ""),
                accepted="multiple_shooting with free_time = false",
            )
        if isinstance(rest_from, bool) or not (
            isinstance(rest_from, (int, float)) and 0 <= rest_from <= ocp.horizon * (1 + 1e-9)
        ):
            raise ConfigError(
                "rest_from", f"got {rest_from!r}", accepted=f"seconds in [0, the horizon: {ocp.horizon:g}]; 0: no rest"
            )
        return float(rest_from)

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

    def _reassigned(self, solver, first: SolverOutput) -> SolverOutput:
        """Solve again from the last solution while the formulation hands its fixed constraints to other obstacles
        there (:meth:`Formulation.reassigns`); iterations and wall time add up, ``stats["reassigned_solves"]``
        counts the solves after the first."""
        out, solves = first, 0
        while out.x is not None and self.pipeline.formulation.reassigns(self.ocp, self.engine, np.asarray(out.x)):
            second = solver.solve()
            solves += 1
            kept = {k: out.stats[k] for k in ("initial_guess", "warm_duals") if k in out.stats}  # the cold start's
            out = dataclasses.replace(
                second,
                iterations=out.iterations + second.iterations,
                wall_time_s=out.wall_time_s + second.wall_time_s,
                stats={**second.stats, **kept},
            )
        if solves:
            out.stats["reassigned_solves"] = solves
        return out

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

    def _result(self, scene_record: dict, out, build_time: float, resolved: dict, finish: dict) -> Result:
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
        success, status, reason = judge(out, cert, cert_options["between_samples"])
        threshold = max(pipe.filters.broad_phase_ls, pipe.filters.broad_phase_qp)  # the pairs whose planes matter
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
            scene=scene_record,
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
                if not engine.slots.swept and threshold <= max(EXACT_REACH, cert_options["screen"])
                else engine.distances(ocp.sample_vertices(ocp.state_values(out.x))),  # exact within the threshold
                threshold,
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


def _own_start(guess: InitialGuess | None) -> InitialGuess | None:
    """This solve's own start for another NLP: its states and controls, not this NLP's normals or multipliers."""
    return None if guess is None else dataclasses.replace(guess, normals=None, duals=None)
