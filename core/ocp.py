"""A transcribed optimal control problem: the NLP plus the handles formulations need."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .nlp import NLP, evaluator

if TYPE_CHECKING:  # pragma: no cover
    from .interfaces import Robot
    from .scene import Scene


@dataclass
class InitialGuess:
    """A warm start: states (nx, N + 1), optionally controls (nu, N), the final time and hyperplane normals.

    ``normals`` (slots, Nr, No, d): the hyperplanes to start from (e.g. a
    previous solve's, shifted) instead of classifying the initial guess; the
    offsets follow from the obstacles as they are in the scene solved.
    ``duals``: the multipliers of an earlier solve of the same planner (its
    ``final_duals``), for solvers that start from them
    (:meth:`~sephyr.interfaces.NLPSolver.warm_started`; others ignore them).
    """

    states: np.ndarray
    controls: np.ndarray | None = None
    final_time: float | None = None
    normals: np.ndarray | None = None
    duals: dict | None = None


@dataclass
class OCP:
    nlp: NLP
    robot: Robot
    scene: Scene
    N: int
    states: ca.SX  # (nx, N + 1) decision variables, one column per sample
    controls: ca.SX  # (nu, N)
    horizon: float  # the fixed horizon of the current solve (free time: the initial guess of T)
    state_block: str = "X"
    control_block: str = "U"
    time_block: str | None = None  # the variable holding T when the final time is free
    info: dict = field(default_factory=dict)
    guess: InitialGuess | None = None  # the warm start of the current solve, if any
    #: the NLP parameter holding a fixed horizon, so that a solve may change it (``Planner.solve(horizon=...)``);
    #: None: the horizon is built into the NLP, or free
    horizon_parameter: str | None = None
    #: the current solve's rest: zero controls from the first sample at or after this time (s), 0: none
    rest_from: float = 0.0
    #: whether the transcription honours ``rest_from`` (``Planner.solve(rest_from=...)``)
    rests: bool = False
    #: the samples whose states the transcription fixes (the start): no iterate moves their robot vertices
    fixed_samples: tuple[int, ...] = ()
    #: (z, refine) -> (states (nx, N*refine + 1), times): the trajectory between
    #: samples as the transcription defines it, sample k exactly at column
    #: k * refine (certification reads the samples from it); set by the transcription.
    interpolator: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]] | None = None
    #: (z, refine, steps) -> states (nx, N*refine): where the robot's own ODE, its control held, takes each
    #: interval's first sample by the end of every one of its ``refine`` sub-steps (RK4 in ``steps`` steps a
    #: sub-step: a reference for the integration error of :attr:`interpolator`'s states, which the proof between
    #: samples adds to its bound); None where the interpolated states are the ODE's own (RK4 on dynamics it
    #: integrates exactly) or the transcription does not say.  Set by the transcription.
    ode_states: Callable[[np.ndarray, int, int], np.ndarray] | None = None
    #: (z, times) -> states (nx, len(times)): the trajectory at any times in [0, T] as the transcription defines it
    #: (a sample exactly at its own time); set by the transcription (None: piecewise linear between samples).
    state_evaluator: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    #: (scene, guess) -> None: the transcription's part of :meth:`load` (parameters, initial guess).
    scene_loader: Callable[[Scene, InitialGuess | None], None] | None = None
    #: scene -> None, run after the transcription's loader (formulations: initial hyperplanes, obstacle parameters).
    scene_hooks: list[Callable[[Scene], None]] = field(default_factory=list)
    #: (scene, fractions) -> states (nx, K): where a cold solve starts, at these fractions of the motion from the
    #: start (0) to the goal (1); a transcription's loader calls :meth:`path_guess`, the planner sets this from
    #: its ``[initial_guess]`` plugin (None: the robot's straight line, ``Robot.initial_guess``)
    path_guesser: Callable[[Scene, np.ndarray], np.ndarray] | None = None

    def path_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        """The states (nx, len(fractions)) a solve without a warm start begins from (:attr:`path_guesser`)."""
        if self.path_guesser is None:
            return self.robot.initial_guess(scene, fractions)
        return self.path_guesser(scene, fractions)

    def load(self, scene: Scene, guess: InitialGuess | None = None) -> None:
        """Make the NLP describe ``scene`` (same structure as the one it was built for), optionally warm-started."""
        self.scene = scene
        self.guess = guess  # read by the formulations' hooks (warm-start hyperplanes)
        if self.scene_loader is not None:
            self.scene_loader(scene, guess)
        for hook in self.scene_hooks:
            hook(scene)

    def on_load(self, hook: Callable[[Scene], None]) -> None:
        self.scene_hooks.append(hook)

    def final_time(self, z: np.ndarray) -> float:
        return float(self.nlp.value(z, self.time_block)[0]) if self.time_block else float(self.horizon)

    def sample_times(self, z: np.ndarray) -> np.ndarray:
        return np.linspace(0.0, self.final_time(z), self.n_samples)

    def horizon_sample_times(self) -> np.ndarray:
        """The sample times of the current solve's fixed horizon (where moving obstacles are placed)."""
        return np.linspace(0.0, self.horizon, self.n_samples)

    def interpolate(self, z: np.ndarray, refine: int) -> tuple[np.ndarray, np.ndarray]:
        if self.interpolator is None:  # a transcription that does not say: piecewise linear
            states, times = self.state_values(z), self.sample_times(z)
            fine_t = np.linspace(times[0], times[-1], (len(times) - 1) * refine + 1)
            return np.vstack([np.interp(fine_t, times, row) for row in states]), fine_t
        return self.interpolator(z, refine)

    def states_at(self, z: np.ndarray, times) -> np.ndarray:
        """States (nx, len(times)) at trajectory times in [0, T] (clipped to it), between samples as the
        transcription moves the robot (a closed loop executing a plan for a control period)."""
        times = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.final_time(z))
        if self.state_evaluator is None:
            states, sample_times = self.state_values(z), self.sample_times(z)
            return np.vstack([np.interp(times, sample_times, row) for row in states])
        return self.state_evaluator(z, times)

    @property
    def n_samples(self) -> int:
        return self.N + 1

    def state_values(self, z: np.ndarray) -> np.ndarray:
        return self.nlp.value(z, self.state_block).reshape(self.robot.nx, self.n_samples, order="F")

    def control_values(self, z: np.ndarray) -> np.ndarray:
        return self.nlp.value(z, self.control_block).reshape(self.robot.nu, self.N, order="F")

    @property
    def vertex_function(self) -> ca.Function:
        """x -> robot vertex positions, flattened row-major from (n_vertices, d) (the robot's, compiled once)."""
        return self.robot.vertex_function

    def _vertex_map(self, n: int) -> ca.Function:
        maps = self.__dict__.setdefault("_vertex_maps", {})
        if n not in maps:
            maps[n] = self.vertex_function.map(n)
        return maps[n]

    def symbolic_vertices(self, k: int) -> ca.SX:
        """(n_vertices, d) SX positions of the robot vertices at sample ``k``."""
        flat = self.vertex_function(self.states[:, k])
        layout = self.robot.primitive_layout()
        n_vert = layout.n * layout.vertices.shape[-2]
        return ca.reshape(flat, layout.dim, n_vert).T

    def _zonotope_function(self) -> tuple[ca.Function, list[int | None]] | None:
        """state -> each zonotope primitive's centre then generators, rows flattened; and the generators per
        primitive (None: not a zonotope). None when the robot has no zonotope primitive (compiled once)."""
        if "_zonotopes" not in self.__dict__:
            x = ca.SX.sym("x", self.robot.nx)
            parts = self.robot.zonotopes(x)
            if parts is None or all(p is None for p in parts):
                self.__dict__["_zonotopes"] = None
            else:
                flat = ca.vertcat(*(ca.vec(ca.vertcat(c, g).T) for c, g in (p for p in parts if p is not None)))
                counts = [None if p is None else p[1].shape[0] for p in parts]
                self.__dict__["_zonotopes"] = (ca.Function("robot_zonotopes", [x], [flat]), counts)
        return self.__dict__["_zonotopes"]

    def symbolic_zonotopes(self, k: int) -> list[tuple[ca.SX, ca.SX] | None] | None:
        """Each robot primitive at sample ``k`` as ``(centre (1, d), generators (g, d))``, None where it is not a
        zonotope; None when none is (:meth:`~sephyr.interfaces.Robot.zonotopes`)."""
        built = self._zonotope_function()
        if built is None:
            return None
        function, counts = built
        d = self.robot.primitive_layout().dim
        flat = function(self.states[:, k])
        out = [None] * len(counts)
        for j, at, g in _zonotope_blocks(counts, d):
            block = ca.reshape(flat[at : at + (g + 1) * d], d, g + 1).T
            out[j] = (block[0, :], block[1:, :])
        return out

    def zonotope_mismatch(self, states: np.ndarray) -> tuple[int, float] | None:
        """The robot primitive whose zonotope (Robot.zonotopes) is farthest from its vertices at any of the given
        states (nx, S), and how far (the largest distance between a vertex and its nearest zonotope corner, either
        way); None when the robot declares no zonotope.  A check of a robot's contract, not a proof."""
        built = self._zonotope_function()
        if built is None:
            return None
        function, counts = built
        layout = self.robot.primitive_layout()
        d = layout.dim
        vertices = self.sample_vertices(states)  # (S, Nr, v, d)
        flat = np.asarray(function.map(states.shape[1])(states)).T  # (S, values)
        worst = (0, 0.0)
        for j, at, g in _zonotope_blocks(counts, d):
            block = flat[:, at : at + (g + 1) * d].reshape(-1, g + 1, d)
            signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * g), indexing="ij")).reshape(g, -1).T  # (2^g, g)
            corners = block[:, None, 0] + signs @ block[:, 1:]  # (S, 2^g, d)
            real = vertices[:, j][:, layout.mask[j]]  # (S, v, d)
            gaps = np.linalg.norm(real[:, :, None] - corners[:, None], axis=-1)  # (S, v, 2^g)
            far = max(gaps.min(axis=2).max(), gaps.min(axis=1).max())
            if far > worst[1]:
                worst = (j, float(far))
        return worst

    def initial_vertices(self) -> np.ndarray:
        """Robot vertices (K, Nr, v, d) along the initial guess: what the initial hyperplanes separate."""
        return self.sample_vertices(self.state_values(self.nlp.bounds()["x0"]))

    def vertex_evaluator(self) -> Callable[[np.ndarray], np.ndarray]:
        """``z -> robot vertices (K, Nr, v, d)`` at every sample of the primal vector: the update's hot path
        (:func:`sephyr.nlp.evaluator`; build it once, at NLP construction)."""
        layout = self.robot.primitive_layout()
        flat = ca.vec(self._vertex_map(self.n_samples)(self.states))
        return evaluator(self.nlp.x, flat, (self.n_samples, layout.n, layout.vertices.shape[-2], layout.dim))

    def sample_vertices(self, states: np.ndarray) -> np.ndarray:
        """Numeric robot vertices at every sample: (K, Nr, v, d) from states (nx, K)."""
        layout = self.robot.primitive_layout()
        flat = np.asarray(self._vertex_map(states.shape[1])(states)).T  # (K, n_vertices * d)
        return flat.reshape(states.shape[1], layout.n, layout.vertices.shape[-2], layout.dim)


def _zonotope_blocks(counts: list[int | None], d: int):
    """(primitive, offset, generators) of each zonotope primitive's block (centre, then generators) in the flat
    output of ``OCP._zonotope_function``."""
    at = 0
    for j, g in enumerate(counts):
        if g is not None:
            yield j, at, g
            at += (g + 1) * d
