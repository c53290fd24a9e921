"""Certification of a trajectory by exact geometry, independent of the hyperplanes.

The states alone enter: the signed distance between every robot primitive and
every obstacle at every sample, and on a refined grid between samples with
the states interpolated as the transcription defines them (for multiple
shooting: the integrator run in sub-steps from each sample with its control).
Between samples, sub-steps only sample the motion: where the robot bounds how
far its vertices stray from their chords, :mod:`sephyr.continuous` proves a
lower bound on the clearance at every instant, and the certificate says which
of the two established it.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .continuous import BetweenSamples, prove_clearance
from .errors import ConfigError
from .interfaces import BroadPhaseBackend
from .shapes import GeometryError, Primitives
from .shapes.distance import pairwise_near, pairwise_of

#: the certificate's distances are exact within this distance (m) of an obstacle at least, in grids so large that the
#: rest is culled (``shapes.distance.pairwise_near``); ``certify.screen`` widens it
EXACT_REACH = 1.0


@dataclass
class Certificate:
    min_clearance: float  # over the samples
    min_clearance_continuous: float  # over the refined grid (samples included): sampled, an upper bound
    collision_free: bool  # samples clear by at least margin - tolerance
    inter_sample_collision: bool  # clear at the samples, not at a sub-step between them (a collision found)
    backend: str
    worst_pair: dict = field(default_factory=dict)
    worst_pair_continuous: dict = field(default_factory=dict)
    #: largest |backend − analytic| over the pairs both computed (None: the analytic kernel had no formula)
    cross_check_gap: float | None = 0.0
    #: how the clearance between samples was established (:class:`sephyr.continuous.BetweenSamples`)
    between_samples: dict = field(default_factory=dict)

    @property
    def proved_between_samples(self) -> bool:
        """Proved clear at every instant by a bound (not only at sub-steps)."""
        return bool(self.between_samples.get("proved"))

    @property
    def unproven_between_samples(self) -> bool:
        """Clear at the samples and sub-steps, with a bound that could not prove every instant clear."""
        return (
            self.collision_free
            and not self.inter_sample_collision
            and self.between_samples.get("method") == "bound"
            and not self.proved_between_samples
        )

    def to_dict(self) -> dict:
        return asdict(self)


def planned_layout(layout: Primitives, margin: float) -> Primitives:
    """The robot's primitives as the hyperplanes keep them clear: each grown by ``certify.margin``.

    The rows ``w·p + b ≥ D`` then hold ``D`` + margin, in both formulations,
    so a plan that satisfies them has the clearance its certificate asks for
    (a margin only certified would fail every plan that touches its planes).
    The certificate itself measures the robot's own primitives.
    """
    if margin <= 0:
        return layout
    return Primitives(layout.vertices, layout.mask, layout.inflation + margin, layout.cores)


def certification_backend(name: str, plugins) -> BroadPhaseBackend:
    """``auto``: the installed broad-phase backend of highest ``certification_rank``.

    That is Coal, else fcl, else sephyr's analytic kernels.
    """
    if name == "auto":
        usable = [
            (cls.certification_rank, candidate)
            for candidate, cls in plugins.registry("broad_phase")
            if all(importlib.util.find_spec(module) for module in cls.requires)
        ]
        name = max(usable)[1]
    return plugins.get("broad_phase", name, key="certify.backend")()


def worst_of(dist: np.ndarray, times: np.ndarray) -> dict:
    """The closest pair of distances (K, Nr, No) at ``times`` (K,): where, when and how close."""
    k, j, l = np.unravel_index(int(np.argmin(dist)), dist.shape)
    return {
        "index": int(k),
        "time": float(times[k]),
        "robot_primitive": int(j),
        "obstacle": int(l),
        "distance": float(dist[k, j, l]),
    }


def _worst_between(ocp, fine: np.ndarray, fine_states: np.ndarray, fine_times: np.ndarray, refine: int) -> dict:
    """The worst pair on the refined grid, with its interval and where the robot primitive is then (for plots)."""
    worst = worst_of(fine, fine_times)
    k = worst["index"]
    worst["interval"] = min(k // refine, ocp.N - 1)
    posed = ocp.robot.primitive_layout().with_vertices(ocp.sample_vertices(fine_states[:, [k]]))
    j = worst["robot_primitive"]
    worst["position"] = posed.vertices[0, j][posed.mask[j]].mean(axis=0).tolist()
    return worst


def distances(
    ocp, states: np.ndarray, backend: BroadPhaseBackend, screen: float = math.inf, times: np.ndarray | None = None
) -> np.ndarray:
    """Exact signed distances (K, Nr, No) at the given states (see :func:`checked_distances`)."""
    return checked_distances(ocp, states, backend, screen, times)[0]


def checked_distances(
    ocp, states: np.ndarray, backend: BroadPhaseBackend, screen: float = math.inf, times: np.ndarray | None = None
) -> tuple[np.ndarray, float | None]:
    """Exact signed distances (K, Nr, No), and the largest gap between ``backend`` and sephyr's analytic kernel.

    ``backend`` (Coal: a Python loop over pairs) computes the pairs that the
    vectorised analytic kernel — exact too, checked against Coal in the
    tests — puts within ``screen`` (all of them with an infinite screen); the
    far pairs keep the analytic values. Static grids of more than
    ``shapes.distance.CULL_PAIRS`` pairs are exact within ``max(EXACT_REACH,
    screen)`` and at their least distance only; farther pairs hold their
    bounding spheres' lower bound (:func:`~sephyr.shapes.distance.pairwise_near`). Where both apply, a pair's distance
    is the *smaller* of the two, so no certifier, built-in or third-party,
    can certify a pair that the analytic kernel finds colliding (a backend
    that reports 100 m is caught); the gap is returned (None: not
    cross-checked, for primitives only ``backend`` has a formula for).

    ``times`` (K,): the states' trajectory times, which a scene with moving
    obstacles needs: each state is checked against the obstacles where they
    are then (as one set of K * No primitives, state k against its own No).
    """
    robot = ocp.robot.primitive_layout().with_vertices(ocp.sample_vertices(states))
    return posed_distances(robot, ocp.scene, backend, screen, times)


def posed_distances(
    robot: Primitives, scene, backend: BroadPhaseBackend, screen: float = math.inf, times: np.ndarray | None = None
) -> tuple[np.ndarray, float | None]:
    """:func:`checked_distances` of the robot's primitives posed at K instants (vertices (K, Nr, v, d)), from the
    obstacles of ``scene`` (a :class:`~sephyr.scene.Scene`; where they are at ``times`` when they move)."""
    obstacles = scene.obstacle_primitives
    K = robot.vertices.shape[0]
    if obstacles.n == 0:
        return np.full((K, robot.n, 0), np.inf), 0.0
    every, index = None, None
    if scene.moving:
        if times is None:
            raise ValueError("a scene with moving obstacles is certified at given times")
        obstacles = obstacles.with_vertices(scene.obstacle_vertices_at(times)).flatten_sets()
        every = np.nonzero(np.ones((K, robot.n, scene.obstacle_primitives.n), dtype=bool))
        index = lambda pairs: (pairs[0], pairs[1], pairs[0] * scene.obstacle_primitives.n + pairs[2])  # noqa: E731
    try:
        if every is None:
            dist = pairwise_near(robot, obstacles, max(EXACT_REACH, screen))
        else:
            dist = pairwise_of(robot, obstacles, index(every)).reshape(K, robot.n, -1)
    except GeometryError:
        if every is None:
            return backend.distances(robot, obstacles), None
        return backend.distances_of(robot, obstacles, index(every)).reshape(K, robot.n, -1), None
    if backend.name == "analytic":
        return dist, 0.0
    near = np.nonzero(dist <= screen)
    gap = 0.0
    if len(near[0]):
        independent = np.asarray(backend.distances_of(robot, obstacles, index(near) if index else near), dtype=float)
        gap = float(np.nanmax(np.abs(independent - dist[near]), initial=0.0))
        dist[near] = np.fmin(independent, dist[near])  # a NaN from the backend leaves the analytic value
    return dist, gap


def certify(
    ocp,
    z: np.ndarray,
    backend: BroadPhaseBackend,
    *,
    refine: int,
    margin: float,
    tolerance: float,
    screen: float = math.inf,
) -> tuple[Certificate, np.ndarray]:
    """The certificate, and the exact distances (K, Nr, No) at the samples it was computed from."""
    states = ocp.state_values(z)
    times = ocp.sample_times(z)
    if ocp.scene.obstacle_primitives.n == 0:
        proof = BetweenSamples("bound", math.inf, True)
        certificate = Certificate(math.inf, math.inf, True, False, backend.name, between_samples=proof.to_dict())
        return certificate, distances(ocp, states, backend)
    fine_states, fine_times = ocp.interpolate(z, refine) if refine > 1 else (states, times)
    # one pass: sample k is column k * refine of the fine grid
    fine, gap = checked_distances(ocp, fine_states, backend, screen, fine_times)
    dist = fine[::refine]
    at_samples = float(dist.min())
    continuous = min(float(fine.min()), at_samples)
    free = at_samples >= margin - tolerance
    if free:

        def exact(states, times, pairs):
            k, j, l = pairs
            at, state_index = np.unique(k, return_inverse=True)
            found = checked_distances(ocp, states[:, at], backend, screen, times[at])[0]
            return found[state_index, j, l]

        proof = prove_clearance(
            ocp,
            z,
            refine=refine,
            margin=margin,
            tolerance=tolerance,
            screen=screen,
            exact=exact,
            refined=(fine_states, fine_times),
        )
    else:  # a collision at a sample: nothing between samples is to be proved
        proof = BetweenSamples("not_checked", reason="the samples collide")
    worst_continuous = _worst_between(ocp, fine, fine_states, fine_times, refine)
    if proof.witnessed_clearance < continuous:  # the proof's deeper sub-steps came closer than the refined grid
        continuous = proof.witnessed_clearance
        worst_continuous = proof.witness
    certificate = Certificate(
        min_clearance=at_samples,
        min_clearance_continuous=continuous,
        collision_free=bool(free),
        inter_sample_collision=bool(free and continuous < margin - tolerance),
        backend=backend.name,
        worst_pair={**worst_of(dist, times), "sample": int(np.argmin(dist.min(axis=(1, 2))))},
        worst_pair_continuous=worst_continuous,
        cross_check_gap=gap,
        between_samples=proof.to_dict(),
    )
    return certificate, dist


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


#: what keeps whole intervals clear in sephyr's own NLP (a bridge names its own way: ``judge(remedy=...)``)
SWEPT_REMEDY = "formulation.between_samples = 'swept' keeps whole intervals clear"


def judge(out, cert: Certificate, between_samples: str, remedy: str = SWEPT_REMEDY) -> tuple[bool, str, str]:
    """(success, status, reason) of a solve: the solver's verdict (``out``: a :class:`~sephyr.nlp.SolverOutput`)
    unless exact geometry (``cert``) overrules it; ``between_samples``: ``certify.between_samples``; ``remedy``:
    what the reason suggests against a cut between samples."""
    success = out.success and cert.collision_free
    status, reason = out.status, out.reason
    if out.success and not cert.collision_free:
        status = "collision"
        w = cert.worst_pair
        reason = (
            f"the solver converged ({out.status}) but the trajectory collides: "
            f"clearance {cert.min_clearance:.3g} m at sample {w['sample']} (obstacle {w['obstacle']})"
        )
    elif success and cert.inter_sample_collision and between_samples == "fail":
        success, status = False, "inter_sample_collision"
        w = cert.worst_pair_continuous
        reason = (
            f"the solver converged ({out.status}) and the samples are clear, but between samples "
            f"{w['interval']} and {w['interval'] + 1} (t = {w['time']:.3g} s) the robot penetrates obstacle "
            f"{w['obstacle']} by {-w['distance']:.3g} m; {remedy}, certify.between_samples = 'warn' accepts it"
        )
    elif success and cert.unproven_between_samples and between_samples == "fail":
        success, status = False, "unproven_between_samples"
        w = cert.between_samples["worst"]
        reason = (
            f"the solver converged ({out.status}) and the samples and sub-steps are clear, but between samples "
            f"{w['interval']} and {w['interval'] + 1} the clearance of robot primitive {w['robot_primitive']} "
            f"from obstacle {w['obstacle']} is proved only >= {w['bound']:.3g} m; {remedy}, "
            "certify.between_samples = 'warn' accepts it"
        )
    return success, status, reason
