"""Base classes of the plugin kinds.

A plugin class sets a stable ``name`` (its id in TOML configs), a one-line
``summary``, and an ``options`` schema; it is constructed with the resolved
options as keyword arguments.  ``requires`` lists importable modules it needs;
``install_hint`` says how to get them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .options import Option, resolve_options
from .slots import SampleSlots, Slots

if TYPE_CHECKING:  # pragma: no cover - typing only
    import casadi as ca

    from .engine import HyperplaneEngine
    from .nlp import NLP, SolverOutput
    from .ocp import OCP
    from .scene import Scene
    from .shapes import Primitives


class Plugin(ABC):
    name: ClassVar[str]
    summary: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    requires: ClassVar[tuple[str, ...]] = ()
    install_hint: ClassVar[str] = ""

    def __init__(self, **options: Any):
        """Validate ``options`` against :attr:`options` (defaults filled) and bind each as an attribute.

        The schema is the one declaration of a plugin's options: a plugin
        with no logic of its own needs no ``__init__``; one that has some
        calls ``super().__init__(**options)`` first and reads the
        attributes. An option named like a class attribute (e.g. Ipopt's
        ``options`` table) is not bound; read it from :attr:`config`.
        """
        resolved = resolve_options(type(self).options, options, "")
        #: the options as the plugin resolved them: results record these (e.g. the URDF file actually used)
        self.config = resolved
        for name, value in resolved.items():
            if not hasattr(type(self), name):
                setattr(self, name, value)


class HyperplaneBackend(Plugin):
    """Computes separating hyperplanes for a batch of (robot, obstacle) vertex sets.

    Labels: robot vertices are class +1, obstacle vertices class -1, so that
    ``w·p + b > 0`` on the robot side.
    """

    #: True when the classifier still returns a hyperplane for overlapping sets (LS-SVM).
    allows_penetration: ClassVar[bool] = False

    @abstractmethod
    def solve(
        self,
        robot_vertices: np.ndarray,  # (P, nr, d)
        robot_mask: np.ndarray,  # (P, nr) bool, False marks padding
        obstacle_vertices: np.ndarray,  # (P, no, d)
        obstacle_mask: np.ndarray,  # (P, no)
    ) -> HyperplaneBatch:
        """Return one (unnormalised) hyperplane per pair and whether it is trustworthy."""


class HyperplaneBatch:
    """Result of a backend call: ``w`` (P, d), ``b`` (P,), ``ok`` (P,) and diagnostics."""

    __slots__ = ("b", "ok", "reasons", "w")

    def __init__(self, w: np.ndarray, b: np.ndarray, ok: np.ndarray | None = None, reasons: list[str] | None = None):
        self.w = w
        self.b = b
        self.ok = np.ones(len(b), dtype=bool) if ok is None else ok
        self.reasons = reasons or []


class BroadPhaseBackend(Plugin):
    """Exact signed distance between posed robot primitives and obstacle primitives.

    Sign convention: positive = separated (Euclidean distance between the
    shapes), zero = touching, negative = penetrating (minus the penetration depth).
    """

    #: how closely its distances agree with the exact ones (metres): backend metadata for tests
    tolerance: ClassVar[float] = 1e-6
    #: preference of ``certify.backend = "auto"`` among the installed backends, highest first:
    #: an independent geometry library ranks above sephyr's own kernels
    certification_rank: ClassVar[int] = 0

    @abstractmethod
    def distances(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        """``robot.vertices`` is (K, Nr, v, d); return (K, Nr, No) signed distances."""

    def distances_of(
        self, robot: Primitives, obstacles: Primitives, pairs: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> np.ndarray:
        """Signed distances of the listed pairs only: index arrays (k, j, l) in C order, one value each.

        The default computes every pair and picks; a backend that pays per
        pair (a Python loop over a geometry library) computes just these.
        """
        return self.distances(robot, obstacles)[pairs]

    def distances_of_every_pair(self, robot: Primitives, obstacles: Primitives) -> np.ndarray:
        """:meth:`distances` through :meth:`distances_of` on every pair, for a backend whose kernel is per pair."""
        lead = robot.vertices.shape[:-3]
        flat = robot.with_vertices(robot.vertices.reshape((-1,) + robot.vertices.shape[-3:]))
        every = np.nonzero(np.ones((flat.vertices.shape[0], robot.n, obstacles.n), dtype=bool))
        return self.distances_of(flat, obstacles, every).reshape(lead + (robot.n, obstacles.n))


class Robot(Plugin):
    """Dynamics, cost, bounds and collision primitives of one robot."""

    dim: int  # workspace dimension (2 or 3)
    nx: int
    nu: int
    #: True when, with a control held over an interval, every primitive moves along a straight line
    #: (no rotation): the hull of its two ends then contains its whole motion (swept hyperplanes, sephyr.slots)
    moves_straight: ClassVar[bool] = False

    @abstractmethod
    def dynamics(self, x: ca.SX, u: ca.SX) -> ca.SX:
        """Continuous-time state derivative."""

    @abstractmethod
    def stage_cost(self, x: ca.SX, u: ca.SX) -> ca.SX:
        """Cost of one control interval (summed over the grid)."""

    @abstractmethod
    def primitive_layout(self) -> Primitives:
        """Masks, inflations and kinds of the robot primitives (vertices unused)."""

    @abstractmethod
    def vertices(self, x: ca.SX) -> ca.SX:
        """World positions of every robot primitive vertex, (Nr * v, d), padding included."""

    @cached_property
    def vertex_function(self) -> ca.Function:
        """state -> :meth:`vertices` flattened row-major (vertex by vertex), compiled once per robot."""
        import casadi as ca

        x = ca.SX.sym("x", self.nx)
        return ca.Function("robot_vertices", [x], [ca.vec(self.vertices(x).T)])

    def posed_vertices(self, states: np.ndarray) -> np.ndarray:
        """The primitives' vertices (K, Nr, v, d), padding included, at states (K, nx) given as numbers (a plot's
        trajectory, a scenario's pose, a global planner's configuration; the states a configuration leaves out
        at zero)."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        layout = self.primitive_layout()
        flat = np.asarray(self.vertex_function.map(len(states))(states.T)).T
        return flat.reshape((len(states),) + layout.vertices.shape)

    def zonotopes(self, x: ca.SX) -> list[tuple[ca.SX, ca.SX] | None] | None:
        """Each robot primitive as a zonotope at state ``x``, or None: ``(centre (1, d), generators (g, d))``.

        The primitive's vertices (:meth:`vertices`, padding aside) must be
        exactly the points ``centre ± generators[0] ± … ± generators[g-1]``
        at every state: a rectangle is its centre and its two half-side
        vectors.  Then its distance to a plane is one term,
        ``w·centre − Σ |w·generator|``, and the decoupled formulation keeps
        one row per plane instead of one per vertex
        (``formulation.zonotope_smoothing``, docs/between_samples.md).
        An entry None: that primitive is not a zonotope.  Default None: no primitive is.
        """
        return None

    @abstractmethod
    def initial_state(self, scene: Scene) -> np.ndarray: ...

    @abstractmethod
    def terminal_constraint(self, x: ca.SX, goal: ca.SX) -> ca.SX:
        """Expression that must equal zero at the final state.

        ``goal`` is a *symbolic* parameter with as many entries as the scene's
        goal (the NLP is built once and solved for many goals): use it in
        CasADi arithmetic, never convert it to numbers.
        """

    @abstractmethod
    def initial_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        """States (nx, K) at the given fractions of the horizon (straight line)."""

    def initial_controls(self, states: np.ndarray, dt: float) -> np.ndarray:
        """Controls (nu, K - 1) consistent with the state guess; zero by default."""
        return np.zeros((self.nu, states.shape[1] - 1))

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(self.nx, -np.inf), np.full(self.nx, np.inf)

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(self.nu, -np.inf), np.full(self.nu, np.inf)

    def clearance_radius(self) -> float:
        """Radius of a ball around the start/goal reference point that holds the robot."""
        return 0.0

    def chord_deviation(self, states: np.ndarray, controls: np.ndarray, durations: np.ndarray) -> np.ndarray | None:
        """An upper bound (S, Nr) on how far robot primitive ``j`` strays from its chords over motion ``s``.

        Motion ``s`` starts at ``states[:, s]`` and ends at ``states[:, s + 1]``
        (states (nx, S + 1)) with ``controls[:, s]`` held for ``durations[s]``
        seconds.  Every vertex ``p_v(t)`` of the primitive must stay within
        the bound of its chord, the point at the same fraction of time on the
        straight segment from ``p_v`` at the start to ``p_v`` at the end:
        then the primitive stays inside the hull of its two end poses grown
        by the bound, which is what certifies (and constrains) the robot for
        every instant between samples (docs/between_samples.md).  The usual
        bound is ``durations**2 / 8 * max |p_v''|`` over the motion.

        Default None: no bound is known, and the certificate between samples
        falls back to sampling (and says so).
        """
        return None

    def path_space(self) -> PathSpace | None:
        """How a global planner may search this robot's paths (``[initial_guess] name = "ompl"``), or None: it
        cannot (the default)."""
        return None

    def tool_point(self, state: np.ndarray) -> np.ndarray | None:
        """The point the goal refers to at ``state`` (an arm: its end effector), for plots; None if none."""
        return None

    def check_scene(self, scene: Scene) -> None:
        """Raise ConfigError when the scene does not fit this robot (wrong dimension...)."""


@dataclass(frozen=True)
class PathSpace:
    """The configurations a global planner searches for a robot, and the state they stand for.

    ``kind``: ``"position"`` (the state is a point in the plane or in space, moving in any direction: the
    holonomic robot), ``"pose"`` (the state starts with a planar pose x, y, θ of a body that drives along its
    heading: a vehicle), ``"configuration"`` (the state's first ``size`` entries, within the robot's state
    bounds, posed by :meth:`Robot.vertices`: an arm's joints; the ends are those of the robot's own guess, its
    goal configuration included).  For a pose, ``turning_radius`` is the tightest turn (m) and ``reverse``
    whether it can back up: Reeds–Shepp curves if it can, Dubins curves if not.
    """

    kind: str
    turning_radius: float = 0.0
    reverse: bool = True
    size: int = 0


class Scenario(Plugin):
    """Start, goal and obstacles."""

    @abstractmethod
    def build(self, robot: Robot) -> Scene: ...


class InitialGuesser(Plugin):
    """Where a solve without a warm start begins: the states at the samples of the motion (``[initial_guess]``).

    A warm start (``Planner.solve(warm_start=...)``, every re-plan of ``sephyr mpc``) replaces it.  The
    hyperplanes are then classified at these states, as at any initial guess.
    """

    @abstractmethod
    def states(self, robot: Robot, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        """States (nx, len(fractions)) at these fractions of the motion, 0 the start and 1 the goal (a fraction
        repeats 1 where the robot rests at the goal), for ``robot`` in ``scene`` as it stands at ``scene.time``.

        Raise :class:`~sephyr.errors.PluginFailure` when no guess can be made (the solve is then a
        ``plugin_error`` result, never a traceback), :class:`~sephyr.errors.ConfigError` when the robot or the
        scene does not suit this guesser."""

    def report(self) -> dict:
        """What the last :meth:`states` did (status, time, path length...), recorded in the result as
        ``solver_stats["initial_guess"]``; default: nothing."""
        return {}


class Transcription(Plugin):
    """Turns the continuous OCP into an NLP over sample states."""

    @abstractmethod
    def transcribe(self, robot: Robot, scene: Scene) -> OCP: ...


class Formulation(Plugin):
    """Adds the collision-avoidance constraints (and variables) to the NLP."""

    #: True when the hyperplane solves of the initialisation are all there is
    #: (reported as n_ls/n_qp), as for a formulation that never updates them.
    counts_initialisation: ClassVar[bool] = False

    @abstractmethod
    def apply(self, ocp: OCP, engine: HyperplaneEngine) -> None: ...

    def wants_frozen_finish(self, out: SolverOutput, engine: HyperplaneEngine) -> bool:
        """Whether a failed solve is to be re-solved once, from its last iterate, with the hyperplanes frozen.

        The planner then solves the NLP again with the engine's updates off
        (a fixed problem with linear collision constraints) and reports both
        statuses. Default: never.
        """
        return False

    def reassigns(self, ocp: OCP, engine: HyperplaneEngine, x: np.ndarray) -> bool:
        """After a solve that ended at ``x``: whether the formulation handed what its fixed constraints stand for
        to other obstacles (a coupled plane budget's planes, to the obstacles nearest ``x``), so that the planner
        solves again; it has then set the NLP's initial vector from ``x`` and its own parameters and variables.
        The planner asks again after each such solve, until the answer is no. Default: never."""
        return False

    def retry_options(self, engine: HyperplaneEngine) -> dict | None:
        """After a solve that failed: this formulation's options for one more solve of the same problem, from the
        same start, on a second planner built with them (on first use), or None for none (the default).  The
        decoupled plane budget asks for as many rows as obstacles came within reach when it had too few."""
        return None

    def fallback_options(self, engine: HyperplaneEngine) -> dict | None:
        """After a solve that failed and every other try of its planner (:meth:`retry_options`, swept hyperplanes)
        failed too: this formulation's options for a last solve of the same problem, from the same start, on a
        second planner, or None for none (the default). Asked once, by the planner the user called, not by its
        second planners. The decoupled plane budget asks for every row when ``budget_fallback`` is set."""
        return None

    def final_normals(self, ocp: OCP, engine: HyperplaneEngine, x: np.ndarray) -> np.ndarray:
        """The hyperplane normals (slots, Nr, No, d) a solve ended with, for a warm start of the next.

        Default: the engine's (a formulation that keeps them as parameters);
        one that makes them NLP variables reads them from ``x``.
        """
        return engine.w.copy()

    def slots(self, robot: Robot, scene: Scene) -> Slots:
        """Which samples each hyperplane constrains (:mod:`sephyr.slots`), for ``robot`` in ``scene`` (the
        planner's own; other scenes it solves share its structure, moving obstacles included): by default one
        slot per sample."""
        return SampleSlots()

    def check_motion(self, ocp: OCP, engine: HyperplaneEngine, scene: Scene, sample_times: np.ndarray) -> None:
        """Refuse (``ConfigError``) obstacle motions that this built formulation cannot take at these sample times
        (seconds from ``scene.time``), before any solve meets them: ``sephyr mpc`` asks it for every re-plan's
        grid when the loop starts. Default: it takes any."""


class NLPSolver(Plugin):
    """Solves an :class:`~sephyr.nlp.NLP`; failures come back as results.

    ``build`` constructs the solver once (the costly part); the returned
    :class:`BuiltSolver` solves the NLP as its data stand at each call
    (initial guess, bounds, parameter values), as often as asked.
    """

    #: the hyperplanes a warm-started re-plan solved to convergence starts from under ``mpc.warm_planes = "auto"``
    #: (the default): ``"classified"`` afresh along the shifted plan, or the previous plan's, ``"shifted"``, for a
    #: solver whose dual warm start holds the previous rows' multipliers, which fit those rows' planes only
    warm_planes: str = "classified"

    @abstractmethod
    def build(self, nlp: NLP) -> BuiltSolver: ...

    def solve(self, nlp: NLP) -> SolverOutput:
        """Build and solve once."""
        return self.build(nlp).solve()

    def warm_started(self) -> NLPSolver | None:
        """This solver set to start from an earlier solve's multipliers (its built solver's ``solve(duals=...)``),
        for warm-started re-plans (``mpc.warm_duals``); None: it takes none (the default)."""
        return None

    def real_time(self) -> NLPSolver | None:
        """This solver set to stop after one iteration per solve (a real-time iteration, as acados' RTI: one QP
        from the warm start), for ``sephyr mpc``'s ``mpc.real_time``; None: it has none (the default).

        Its built solver need not run the NLP's iteration hooks after that iteration: the planner runs them at
        the iterate once the solve has returned, as the preparation of the next re-plan (acados' preparation
        phase), timed as ``solver_stats["t_preparation_s"]``, not as the solve's."""
        return None


class BuiltSolver(ABC):
    """A constructed solver for one NLP structure.

    ``watch``, when set, is called after each iteration of a solve with ``{"iteration", "objective",
    "infeasibility"}`` (the largest constraint violation), by solvers that report their iterations (those
    of CasADi's ``iteration_callback``: Ipopt, sqpmethod); others leave it uncalled.
    """

    watch: Callable[[dict], None] | None = None
    #: the multipliers the last solve ended with, in the solver's own order (None: not kept), which a solver
    #: built from :meth:`NLPSolver.warm_started` takes back as ``solve(duals=...)``
    last_duals: dict | None = None

    @abstractmethod
    def solve(self) -> SolverOutput:
        """Solve from the NLP's current initial guess, bounds and parameter values (a solver built from
        :meth:`NLPSolver.warm_started` also takes ``duals``: an earlier solve's :attr:`last_duals`)."""


class Executor(Plugin):
    """Runs study cases somewhere and streams their rows back to the driver.

    ``fn(config) -> row`` is picklable (``sephyr.studies.run_case``); payloads
    are ``(key, config)`` with plain-dict configs.  ``record(key, row)`` must be
    called in the driver's process, once per payload, as each case finishes —
    the driver alone writes the results table.  A case that kills its worker
    gets ``record(key, crashed_row(reason))`` (:func:`crashed_row`, in this module).
    """

    @abstractmethod
    def run(
        self, fn: Callable[[dict], dict], payloads: list[tuple[str, dict]], record: Callable[[str, dict], None]
    ) -> None: ...


def crashed_row(reason: str = "the worker process died while solving this case (segfault or out of memory)") -> dict:
    """The row an executor records for a case that killed its worker: part of the executor contract."""
    return {"success": False, "status": "crashed", "error": reason}


KINDS: dict[str, tuple[str, type[Plugin]]] = {
    # kind id: (hook name, base class)
    "hyperplane": ("sephyr_register_hyperplane_backends", HyperplaneBackend),
    "broad_phase": ("sephyr_register_broad_phase_backends", BroadPhaseBackend),
    "transcription": ("sephyr_register_transcriptions", Transcription),
    "formulation": ("sephyr_register_formulations", Formulation),
    "nlp_solver": ("sephyr_register_nlp_solvers", NLPSolver),
    "robot": ("sephyr_register_robots", Robot),
    "initial_guess": ("sephyr_register_initial_guesses", InitialGuesser),
    "scenario": ("sephyr_register_scenarios", Scenario),
    "executor": ("sephyr_register_executors", Executor),
}
