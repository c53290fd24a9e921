"""Decoupled separating hyperplanes in a CasADi ``Opti`` problem the user wrote.

:class:`OptiBridge` reads the user's problem (variables, parameters,
objective, constraints and their bounds) and the robot's vertices at each
sample as expressions of it, expands them to SX and builds a sephyr
:class:`~sephyr.nlp.NLP` of them: the same problem, variable for variable and
row for row, followed by the decoupled rows ``w·p + b ≥ D`` of
:func:`sephyr.slots.plane_rows`.  The planes are live parameters that the
:class:`~sephyr.engine.HyperplaneEngine` updates between the solver's
iterations (Algorithms 1-3: the classifiers, filters, broad phase and swept
slots of sephyr's own NLP), and solver plugins solve it as they solve sephyr's
own (Ipopt, or sqpmethod in rounds).

The user's ``Opti`` is read, never changed: ``opti.solve()`` still solves the
problem without obstacles.  :meth:`OptiBridge.solve` solves it with them, from
the initial guess and parameter values set in the ``Opti`` at that moment, and
returns a :class:`BridgeSolution` whose :meth:`~BridgeSolution.value` reads the
user's expressions as ``OptiSol.value`` does.  Success needs the solver's
convergence *and* exact distances at every sample (``certify``); between
samples the bridge knows nothing of the user's motion, so it checks the
sub-steps it is given (sampled, never proved) or says it did not check.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..casadi_bridge import first_line
from ..certify import Certificate, certification_backend, judge, planned_layout, posed_distances, worst_of
from ..config import resolve_bridge
from ..engine import Filters, HyperplaneEngine
from ..errors import ConfigError
from ..manager import PluginManager, default_manager
from ..motion import Motion
from ..nlp import NLP, SolverOutput, evaluator
from ..pipeline import instantiate, section_of
from ..scene import Scene, check_obstacles, check_scene_limits
from ..shapes import Primitives, Shape
from ..slots import SampleSlots, SweptSlots, plane_rows

#: what ``between_samples`` accepts in a bridge: the swept hull needs a body of circles or spheres (a segment's
#: hull of both ends), which keeps the motion clear only if it is straight within an interval (the user's to say)
BRIDGE_BETWEEN_SAMPLES = ("samples", "swept")
#: what a bridged solve's reason suggests against a cut between samples
BRIDGE_REMEDY = (
    "between_samples = 'swept' keeps whole intervals clear for a robot of circles or spheres that moves straight; "
    "for a body that turns, a clearance gives its corners room (the sub-steps check it)"
)


@dataclass
class BridgeSolution:
    """A bridged solve: the user's variables at the solution, and what sephyr found of it.

    ``success``: the solver converged and exact geometry finds every sample
    and every given sub-step clear.  ``status``: the solver's, or
    ``collision`` / ``inter_sample_collision`` when geometry overrules it, or
    ``unchecked_between_samples`` when no sub-steps were given (with
    ``certify.between_samples = 'warn'`` both of the last are successes).
    """

    success: bool
    status: str
    reason: str
    solver_status: str
    iterations: int
    objective: float
    wall_time_s: float
    x: np.ndarray  # the Opti's decision vector (opti.x) at the solution
    p: np.ndarray  # the Opti's parameter values (opti.p) it was solved with
    certificate: Certificate
    hyperplanes: dict = field(default_factory=dict)  # the engine's statistics of this solve
    solver_stats: dict = field(default_factory=dict)
    _opti: ca.Opti | None = field(default=None, repr=False)
    _values: dict = field(default_factory=dict, repr=False)

    def value(self, expr):
        """``expr`` (an expression of the Opti's variables and parameters) at the solution, as ``OptiSol.value``
        gives it: a float for a scalar, a 1-D array for a column, else a 2-D array."""
        key = id(expr)
        if key not in self._values:
            opti = self._opti
            try:
                self._values[key] = (expr, ca.Function("value", [opti.x, opti.p], [ca.MX(expr)]))
            except RuntimeError as exc:
                raise ValueError(
                    f"cannot evaluate {str(expr)[:60]!r} at the bridged solution: {first_line(exc)} (an expression "
                    "of the Opti's variables and parameters that appear in its problem)"
                ) from None
        value = np.array(self._values[key][1](self.x, self.p))
        if value.size == 1:
            return float(value.reshape(-1)[0])
        return value[:, 0] if value.shape[1] == 1 else value


@dataclass(frozen=True)
class UniformMargin:
    """The same extra clearance for every row (:func:`sephyr.slots.plane_rows`' margins)."""

    value: float

    def margin(self, slot: int, j: int) -> float:
        return self.value


class OptiBridge:
    """sephyr's decoupled collision constraints on the user's ``casadi.Opti``.

    ``vertices``: the robot's vertices at each of its K samples, each an
    expression of the Opti's variables of shape (Nr * v, d), rows ordered as
    ``robot`` lays its primitives out (primitive by primitive, v rows each;
    a circle is one row, its centre).  ``robot``: the primitive layout, as
    sephyr shapes (their kinds, vertex counts and radii count; their
    positions do not) or a :class:`~sephyr.shapes.Primitives`.
    ``obstacles``: sephyr shapes, where they are at time 0; ``motions``: one
    :class:`~sephyr.motion.Motion` or None per obstacle; ``times``: the
    samples' times (K,), which moving obstacles and sub-steps need (numbers,
    or with static obstacles an expression of the Opti's variables: a free
    final time).  ``between_samples``:
    ``'samples'`` (the paper) or ``'swept'`` (each interval's hull of a robot
    of circles or spheres: exact when the robot moves straight within an
    interval).  ``substeps``/``substep_times``: robot vertices at instants
    between the samples (expressions, as ``vertices``), checked by the
    certificate; ``clearance``: what the rows keep beyond each primitive's
    radius D (m), e.g. for the corners of a body that turns between samples
    (the sub-steps tell whether it sufficed).  ``config``: the ``[broad_phase]``, ``[solver]``,
    ``[hyperplanes]``, ``[filters]`` and ``[certify]`` sections of a sephyr
    config, as a mapping (docs/configuration.md); ``update = False`` keeps
    the initial planes (an ablation).
    """

    def __init__(
        self,
        opti: ca.Opti,
        vertices: Sequence,
        robot: Primitives | Sequence[Shape],
        obstacles: Sequence[Shape] = (),
        *,
        motions: Sequence[Motion | None] = (),
        times: Sequence[float] | ca.MX | None = None,
        between_samples: str = "samples",
        substeps: Sequence = (),
        substep_times: Sequence[float] | ca.MX | None = None,
        clearance: float = 0.0,
        update: bool = True,
        config: Mapping | None = None,
        plugins: PluginManager | None = None,
    ):
        t0 = time.perf_counter()
        if not (isinstance(clearance, int | float) and not isinstance(clearance, bool) and 0 <= clearance < 1e6):
            raise ConfigError("clearance", f"got {clearance!r}", accepted="a distance in metres, >= 0")
        if not isinstance(opti, ca.Opti):
            raise ConfigError("opti", f"got {type(opti).__name__}", accepted="a casadi.Opti")
        plugins = plugins or default_manager()
        self.opti = opti
        self.config = resolve_bridge(config or {}, plugins)
        layout = robot_layout(robot)
        self.layout = layout
        self.scene = _scene(obstacles, motions, layout.dim)
        check_between_samples(between_samples, layout)
        self.between_samples = between_samples
        n_rows = layout.n * layout.vertices.shape[-2]
        K = len(vertices)
        self.n_samples = K
        if K < (2 if between_samples == "swept" else 1):
            raise ConfigError("vertices", f"{K} samples", accepted="one expression per sample (two or more to sweep)")
        self.times = _times(times, K, "times", required=self.scene.moving)
        self.substep_times = _times(substep_times, len(substeps), "substep_times", required=len(substeps) > 0)
        if len(substeps) and self.times is None:
            raise ConfigError("times", "substeps are given without the samples' times", accepted="the K sample times")
        if self.scene.moving and isinstance(self.times, ca.MX):
            raise ConfigError(
                "times",
                "are expressions of the Opti's variables (a free final time), and moving obstacles need them fixed",
                accepted="K numbers: a fixed horizon",
            )
        slots = SweptSlots() if between_samples == "swept" else SampleSlots()
        cfg = self.config
        make = lambda kind, section, selector: instantiate(plugins, kind, section, section_of(cfg, section), selector)  # noqa: E731
        self.engine = HyperplaneEngine(
            planned_layout(layout, cfg["certify"]["margin"]),
            self.scene.obstacle_primitives,
            K,
            make("hyperplane", "hyperplanes.in_collision", "backend"),
            make("hyperplane", "hyperplanes.collision_free", "backend"),
            make("broad_phase", "broad_phase", "backend"),
            Filters(**cfg["filters"]),
            slots,
            self._slot_obstacles(slots),
        )
        self.certifier = certification_backend(cfg["certify"]["backend"], plugins)
        self.nlp = NLP()
        nlp = self.nlp
        z = nlp.variable("x", opti.nx)
        p = nlp.parameter("p", opti.np)
        flat = _flat_vertices(vertices, n_rows, layout.dim, "vertices")
        fine = _flat_vertices(substeps, n_rows, layout.dim, "substeps")
        try:
            clock = ca.vertcat(_as_column(self.times), _as_column(self.substep_times))
            user = ca.Function("opti_problem", [opti.x, opti.p], [opti.f, opti.g, flat, fine, clock]).expand()
            self._bounds = ca.Function("opti_bounds", [opti.p], [opti.lbg, opti.ubg])
        except RuntimeError as exc:
            raise ConfigError(
                "opti",
                f"its problem cannot be read: {first_line(exc)}",
                accepted="an Opti with an objective, whose expressions are CasADi operations (no Callback or "
                "external function) and whose vertices depend on variables of its problem",
            ) from None
        f, g, flat_sx, fine_sx, clock_sx = user(z, p)
        self._clock = ca.Function("bridge_times", [z, p], [clock_sx])  # read once per solve, by the certificate
        nlp.objective = f
        nlp.constraint("opti", g, -np.inf, np.inf)  # the user's bounds, set per solve (they may hold parameters)
        shape = (layout.n, layout.vertices.shape[-2], layout.dim)
        self._vertices_at = evaluator(nlp.x, flat_sx, (K, *shape))
        self._substeps_at = evaluator(nlp.x, fine_sx, (len(substeps), *shape))
        engine = self.engine
        if engine.shape[2]:
            planes = nlp.live_parameter("hyperplanes", engine.values().size, engine.values)
            per_sample = [
                ca.reshape(flat_sx[k * n_rows * layout.dim : (k + 1) * n_rows * layout.dim], layout.dim, n_rows).T
                for k in range(K)
            ]
            rows = plane_rows(engine, per_sample, planes, UniformMargin(float(clearance)))
            nlp.constraint("collision", rows, 0.0, np.inf)
            if update:
                nlp.on_iteration(lambda x: engine.update(self._vertices_at(x)))
        self.solver = make("nlp_solver", "solver", "name").build(nlp)
        self.build_time_s = time.perf_counter() - t0

    def _slot_obstacles(self, slots) -> Primitives | None:
        if not self.scene.moving:
            return None
        try:
            return slots.moving_obstacles(self.scene, self.times)
        except ConfigError as exc:
            raise exc.with_key("motions") from None

    def solve(self, warm_start: BridgeSolution | None = None) -> BridgeSolution:
        """Solve the user's problem with the obstacles, from the Opti's initial guess (or ``warm_start``'s
        solution) and with its parameter values as they are set now."""
        opti, nlp, engine = self.opti, self.nlp, self.engine
        t0 = time.perf_counter()
        try:
            p = np.asarray(opti.value(opti.p), dtype=float).reshape(-1)
        except RuntimeError as exc:
            raise ConfigError(
                "opti", f"a parameter has no value: {first_line(exc)}", accepted="opti.set_value for every parameter"
            ) from None
        x0 = (
            warm_start.x
            if warm_start is not None
            else np.asarray(opti.debug.value(opti.x, opti.initial()), float).reshape(-1)
        )
        lbg, ubg = (np.asarray(b, dtype=float).reshape(-1) for b in self._bounds(p))
        if p.size:
            nlp.set_parameter("p", p)
        nlp.set_initial("x", x0)
        nlp.set_constraint_bounds("opti", lbg, ubg)
        engine.reset(self.scene.obstacle_primitives, self._slot_obstacles(engine.slots))
        vertices0 = self._vertices_at(x0)
        if engine.shape[2]:
            engine.initialise(vertices0, engine.paper_initial(vertices0))
        build = time.perf_counter() - t0
        out: SolverOutput = self.solver.solve()
        certificate = self.certify(out.x)
        policy = self.config["certify"]["between_samples"]
        success, status, reason = judge(out, certificate, policy, BRIDGE_REMEDY)
        unchecked = certificate.between_samples["method"] == "not_checked" and not certificate.between_samples["proved"]
        if success and policy == "fail" and unchecked:
            success, status = False, "unchecked_between_samples"
            reason = (
                f"the solver converged ({out.status}) and the samples are clear, but nothing was checked between "
                "them: give the bridge substeps (the robot's vertices between samples, as the OCP moves it), or "
                "certify.between_samples = 'warn' to accept a plan clear at its samples (the paper's view)"
            )
        return BridgeSolution(
            success=bool(success),
            status=status,
            reason=reason,
            solver_status=out.status,
            iterations=out.iterations,
            objective=out.objective,
            wall_time_s=out.wall_time_s,
            x=out.x,
            p=p,
            certificate=certificate,
            hyperplanes={**engine.stats.summary(), "t_load_s": build},
            solver_stats=out.stats,
            _opti=opti,
        )

    def certify(self, x: np.ndarray) -> Certificate:
        """Exact distances at every sample and given sub-step of the Opti's decision vector ``x``."""
        options = self.config["certify"]
        margin, tolerance, screen = options["margin"], options["tolerance"], options["screen"]
        if self.scene.obstacle_primitives.n == 0:
            nothing = {"method": "not_checked", "proved": True, "reason": "no obstacles"}
            return Certificate(math.inf, math.inf, True, False, self.certifier.name, between_samples=nothing)
        clock = np.asarray(self._clock(x, self.nlp.parameter_values()), dtype=float).reshape(-1)
        K = self.n_samples
        sample_times = clock[:K] if self.times is not None else np.arange(K, dtype=float)
        at_samples = self._distances(self._vertices_at(x), sample_times, screen)
        clearance = float(at_samples.min())
        free = clearance >= margin - tolerance
        worst = {**worst_of(at_samples, sample_times), "sample": int(np.argmin(at_samples.min(axis=(1, 2))))}
        between = {"method": "not_checked", "proved": False, "reason": "no substeps given"}
        continuous, worst_between = clearance, {**worst, "interval": worst["sample"]}
        if self.substep_times is not None:
            step_times = clock[K:]
            fine = self._distances(self._substeps_at(x), step_times, screen)
            between = {
                "method": "sampled",
                "proved": False,
                "substeps": int(fine.shape[0]),
                "reason": "sub-steps sample the motion between samples; the bridge has no bound on it",
            }
            if fine.min() < continuous:
                continuous = float(fine.min())
                worst_between = worst_of(fine, step_times)
                interval = np.searchsorted(sample_times, worst_between["time"], side="right") - 1
                worst_between["interval"] = int(np.clip(interval, 0, len(sample_times) - 2))
        return Certificate(
            min_clearance=clearance,
            min_clearance_continuous=continuous,
            collision_free=bool(free),
            inter_sample_collision=bool(free and continuous < margin - tolerance),
            backend=self.certifier.name,
            worst_pair=worst,
            worst_pair_continuous=worst_between,
            between_samples=between,
        )

    def _distances(self, vertices: np.ndarray, times: np.ndarray | None, screen: float) -> np.ndarray:
        return posed_distances(self.layout.with_vertices(vertices), self.scene, self.certifier, screen, times)[0]


def check_between_samples(between_samples: str, layout: Primitives) -> None:
    """A ConfigError unless ``between_samples`` is one of :data:`BRIDGE_BETWEEN_SAMPLES` and the robot can sweep."""
    if between_samples not in BRIDGE_BETWEEN_SAMPLES:
        raise ConfigError(
            "between_samples", f"got {between_samples!r}", accepted=" or ".join(map(repr, BRIDGE_BETWEEN_SAMPLES))
        )
    if between_samples == "swept" and any(core != "point" for core in layout.cores):
        raise ConfigError(
            "between_samples",
            f"'swept' needs a robot of circles or spheres, got primitives {list(layout.cores)}",
            accepted="'samples' (then sub-steps check between the samples)",
        )


def robot_layout(robot) -> Primitives:
    if isinstance(robot, Primitives):
        return robot
    if isinstance(robot, Shape):
        robot = [robot]
    try:
        shapes = check_obstacles(robot)
    except ConfigError as exc:
        raise exc.with_key(exc.key.replace("obstacles", "robot")) from None
    if not shapes:
        raise ConfigError("robot", "no primitives", accepted="the robot's primitives as sephyr shapes")
    return Primitives.from_shapes(shapes)


def _scene(obstacles, motions, dim: int) -> Scene:
    """The obstacles as a :class:`~sephyr.scene.Scene` (start and goal are the user's OCP's, not sephyr's)."""
    obstacles = check_obstacles(obstacles)
    if obstacles and obstacles[0].dim != dim:
        raise ConfigError("obstacles", f"{obstacles[0].dim}D obstacles for a {dim}D robot", accepted=f"{dim}D shapes")
    motions = list(motions)
    if motions and len(motions) != len(obstacles):
        raise ConfigError("motions", f"{len(motions)} for {len(obstacles)} obstacles", accepted="one per obstacle")
    for i, motion in enumerate(motions):
        if motion is not None and (not isinstance(motion, Motion) or motion.dim != dim):
            raise ConfigError(f"motions[{i}]", f"got {motion!r:.60}", accepted=f"a {dim}D sephyr.motion.Motion or None")
    scene = Scene(np.zeros(0), np.zeros(0), obstacles, dim, {}, motions, 0.0)
    check_scene_limits(scene)
    return scene


def _times(times, count: int, key: str, *, required: bool) -> np.ndarray | ca.MX | None:
    """Times in seconds: numbers, or an MX column of the Opti's (a free final time's), or None when not given."""
    if times is None:
        if required:
            raise ConfigError(
                key, "missing", accepted=f"{count} increasing times in seconds (moving obstacles need them)"
            )
        return None
    if isinstance(times, ca.MX):
        if times.numel() != count:
            raise ConfigError(key, f"has {times.numel()} entries", accepted=f"{count} times in seconds")
        try:
            times = ca.evalf(times)
        except RuntimeError:  # depends on variables: evaluated at the solution
            return ca.vec(times)
    values = np.asarray(times, dtype=float).reshape(-1)
    if values.size != count or not np.all(np.isfinite(values)) or np.any(np.diff(values) < 0):
        raise ConfigError(key, f"got {values.size} values", accepted=f"{count} finite, non-decreasing times in seconds")
    return values


def _as_column(times) -> ca.MX:
    return ca.MX(0, 1) if times is None else ca.MX(times) if isinstance(times, ca.MX) else ca.MX(ca.DM(times))


def _flat_vertices(vertices: Sequence, rows: int, dim: int, key: str) -> ca.MX:
    """The vertices of every sample, each (rows, dim) flattened row by row, in one column."""
    parts = []
    for k, v in enumerate(vertices):
        v = ca.MX(v) if not isinstance(v, ca.MX) else v
        if v.shape != (rows, dim):
            raise ConfigError(
                f"{key}[{k}]", f"of shape {v.shape}", accepted=f"({rows}, {dim}): the robot's vertices, one per row"
            )
        parts.append(ca.vec(v.T))
    return ca.vertcat(*parts) if parts else ca.MX(0, 1)
