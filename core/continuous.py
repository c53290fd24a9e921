"""A proven lower bound on the clearance at every instant between samples, not only at sub-steps.

Over a motion from time a to b with its control held, every vertex of robot
primitive j stays within δ_j of its chord (the straight segment between its
two end positions, run at the same fraction of time): δ_j is the robot's
:meth:`~sephyr.interfaces.Robot.chord_deviation`.  A point of the primitive
is a fixed convex combination of its vertices (plus the inflation ball), so
at every instant the primitive lies in the hull of its vertices at both ends
grown by ``inflation + δ_j``.  The distance from that hull to an obstacle,
minus the growth, is therefore a lower bound on the clearance throughout the
motion.  Obstacles that translate are handled in their own frame: the robot's
vertices relative to a linearly moving obstacle have the same chords' error,
and where the obstacle's path bends inside a motion (a waypoint), the hull
takes the robot's vertices at both ends minus the obstacle's translation at
each waypoint too.

Where an interval's bound does not reach the required clearance, the proof
retries on sub-steps (the transcription's own integrator in 10, 40, 160
parts), where δ shrinks with the square of the step, keeping for every pair
the best bound any level proved.  Hull distances come from
:func:`sephyr.shapes.closest.separating_direction` (exact, verified
separation); pairs whose bounding spheres are farther than ``screen`` keep
the spheres' bound.  A hull that touches or overlaps an obstacle proves
nothing (bound −inf) at that level.

The motion proved is the robot's own ODE from each sample with its control
held (the robot's bound is about it).  The chords, though, join the states
the transcription integrates, and its integrator errs where the dynamics are
not ones RK4 integrates exactly (the holonomic robot and the arms' double
integrator are): the unicycle under RK4 against its exact arc at up to 3 m/s
and 4 rad/s, 1e-8 m over a 0.033 s sub-step but 9e-4 m over a whole 0.33 s
interval in one step, and 3.8 cm for a small car turning 1.5 rad in one
0.83 s interval.  So where the transcription gives the ODE's own states
(:attr:`sephyr.ocp.OCP.ode_states`), every sub-step's bound is grown by the
integration error at its two ends, the largest vertex displacement between
the integrated state and the ODE's: the ODE's path stays within δ of its own
chord, whose ends are that far from the integrated chord's, at every fraction
of time.  The ODE's states are RK4 in many small steps (``ODE_STEPS`` an
interval, at least two a sub-step), and their own error is estimated by step
doubling and added: the distance from the same motion in half as many steps,
about sixteen times RK4's error with the finer steps.  That estimate is the
one part of the bound that is not proved.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from .shapes.closest import separating_direction

#: sub-step levels beyond the certificate's ``refine``: refine × these
DEEPER = (4, 16)

#: RK4 steps an interval of the ODE's reference states (at least two a sub-step), and twice as many to check them
ODE_STEPS = 16


@dataclass
class BetweenSamples:
    """How the clearance between samples was established."""

    #: "bound" (a bound for every instant), "sampled" (sub-steps only: the robot gives no bound), "not_checked"
    method: str
    #: a lower bound on the clearance at every instant (nan when sampled)
    proven_clearance: float = math.nan
    #: proven_clearance >= margin - tolerance
    proved: bool = False
    #: the finest sub-steps per interval the proof used (1: whole intervals sufficed)
    refine: int = 1
    #: interval, robot primitive and obstacle of the smallest bound
    worst: dict = field(default_factory=dict)
    reason: str = ""
    #: the smallest exact distance at the deeper levels' sub-steps (an upper bound: a collision when negative)
    witnessed_clearance: float = math.inf
    #: where it was witnessed: interval, time, robot_primitive, obstacle, distance
    witness: dict = field(default_factory=dict)
    #: the largest integration error the bound was grown by (m): the transcription's states against the robot's
    #: ODE (0 where the transcription integrates it exactly, or gives no reference: ``OCP.ode_states``)
    integration_error: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def prove_clearance(
    ocp,
    z: np.ndarray,
    *,
    refine: int,
    margin: float,
    tolerance: float,
    screen: float = math.inf,
    exact: Callable[[np.ndarray, np.ndarray, tuple], np.ndarray] | None = None,
    refined: tuple[np.ndarray, np.ndarray] | None = None,
) -> BetweenSamples:
    """The proven lower bound on clearance over the whole trajectory of ``z`` (see the module docstring).

    ``exact(states, times, pairs)``: exact signed distances of the listed (state, robot primitive, obstacle)
    pairs; with it, the levels deeper than ``refine`` also look for a collision at their sub-steps
    (``witnessed_clearance``), so that a cut the proof cannot rule out is reported as what it is.
    ``refined``: the states and times of ``OCP.interpolate(z, refine)``, when the caller has them already.
    """
    robot, scene = ocp.robot, ocp.scene
    layout = robot.primitive_layout()
    obstacles = scene.obstacle_primitives
    N, Nr, No = ocp.N, layout.n, obstacles.n
    need = margin - tolerance
    if No == 0:
        return BetweenSamples("bound", math.inf, True)
    X, U = ocp.state_values(z), ocp.control_values(z)
    best = np.full((N, Nr, No), -np.inf)
    open_ = np.ones((N, Nr, No), dtype=bool)
    levels = sorted({1, refine, *(refine * d for d in DEEPER)})
    used = 1
    witnessed, witness = math.inf, {}
    integration_error = 0.0
    o_centre = obstacles.vertices.mean(axis=1)
    o_radius = np.sqrt(((obstacles.vertices - o_centre[:, None]) ** 2).sum(axis=-1)).max(axis=1)
    for r in levels:
        if r == 1:
            states, times = X, ocp.sample_times(z)
        else:
            states, times = refined if r == refine and refined is not None else ocp.interpolate(z, r)
        deviation = robot.chord_deviation(states, np.repeat(U, r, axis=1), np.diff(times))
        if deviation is None:
            return BetweenSamples(
                "sampled", reason=f"robot {robot.name!r} gives no chord-deviation bound (Robot.chord_deviation)"
            )
        deviation = np.asarray(deviation, dtype=float)
        if deviation.shape != (N * r, Nr) or not np.all(deviation >= 0):  # NaN fails too
            return BetweenSamples(
                "sampled",
                reason=f"robot {robot.name!r} returned a chord-deviation bound of shape {deviation.shape} "
                f"(or negative/NaN values); expected ({N * r}, {Nr}) non-negative values",
            )
        vertices = ocp.sample_vertices(states)  # (N r + 1, Nr, v, d)
        if ocp.ode_states is not None:
            drift = integration_errors(ocp, z, vertices, r, layout.mask)
            integration_error = max(integration_error, float(drift.max(initial=0.0)))
            deviation = deviation + drift
        k, j, l = np.nonzero(open_)
        s = (k[:, None] * r + np.arange(r)[None, :]).reshape(-1)  # every sub-step of every open interval
        jj, ll = np.repeat(j, r), np.repeat(l, r)
        bound = _hull_bounds(
            vertices, deviation, times, s, jj, ll, scene, layout, (o_centre, o_radius), max(need, 0.0) + screen
        )
        level_best = bound.reshape(-1, r).min(axis=1)
        best[k, j, l] = np.maximum(best[k, j, l], level_best)
        used = r
        if exact is not None and r > refine:  # the certificate sampled ``refine`` already
            late = np.nonzero(bound < need)[0]
            if len(late):
                found = exact(states, times, (s[late] + 1, jj[late], ll[late]))  # each sub-step's end
                i = int(np.argmin(found))
                if found[i] < witnessed:
                    witnessed = float(found[i])
                    at, primitive = int(s[late][i] + 1), int(jj[late][i])
                    witness = {
                        "index": at,
                        "interval": int(s[late][i] // r),
                        "time": float(times[at]),
                        "robot_primitive": primitive,
                        "obstacle": int(ll[late][i]),
                        "distance": witnessed,
                        "position": vertices[at, primitive][layout.mask[primitive]].mean(axis=0).tolist(),
                    }
        open_ = best < need
        if not open_.any():
            break
    flat = int(np.argmin(best))
    k, j, l = np.unravel_index(flat, best.shape)
    proven = float(best[k, j, l])
    return BetweenSamples(
        "bound",
        proven,
        bool(proven >= need),
        used,
        {"interval": int(k), "robot_primitive": int(j), "obstacle": int(l), "bound": proven},
        witnessed_clearance=witnessed,
        witness=witness,
        integration_error=integration_error,
    )


def integration_errors(ocp, z: np.ndarray, vertices: np.ndarray, refine: int, mask: np.ndarray) -> np.ndarray:
    """(N refine, Nr): for every sub-step and robot primitive, how far a vertex of the ODE's own motion from the
    interval's first sample (its control held) may be from the integrated one, at either end of the sub-step.

    ``vertices``: the robot's vertices at the interpolated states (N refine + 1, Nr, v, d).  An interval's first
    sample is its own start (no error there); a sub-step's end is compared with the ODE's state in ``steps``
    RK4 steps and in twice as many, the larger one's distance from it plus the two references' own.
    """
    steps = max(2, -(-ODE_STEPS // refine))
    coarse = ocp.sample_vertices(ocp.ode_states(z, refine, steps))  # (N refine, Nr, v, d): each sub-step's end
    fine = ocp.sample_vertices(ocp.ode_states(z, refine, 2 * steps))

    def apart(a, b):
        return np.sqrt(np.where(mask, ((a - b) ** 2).sum(axis=-1), 0.0).max(axis=-1))

    end = apart(fine, vertices[1:]) + apart(fine, coarse)
    start = np.concatenate([np.zeros_like(end[:1]), end[:-1]])
    start[::refine] = 0.0  # every interval starts at its own sample
    return np.maximum(start, end)


def _hull_bounds(vertices, deviation, times, s, j, l, scene, layout, obstacle_spheres, screen) -> np.ndarray:
    """Lower bounds on the clearance of robot primitive ``j`` and obstacle ``l`` over sub-step ``s`` → ``s + 1``."""
    obstacles = scene.obstacle_primitives
    v = vertices.shape[-2]
    a = np.concatenate([vertices[s, j], vertices[s + 1, j]], axis=1)  # (Q, 2v, d): both ends' vertices
    grow = layout.inflation[j] + obstacles.inflation[l] + deviation[s, j]
    if scene.moving:  # the obstacle's frame: subtract where it has moved to at either end
        shift = scene.displacements(times)  # (K, No, d)
        ends = a.copy()
        a[:, :v] -= shift[s, l][:, None, :]
        a[:, v:] -= shift[s + 1, l][:, None, :]
        a = _with_bends(a, ends, scene, times, s, l)
    o_centre, o_radius = obstacle_spheres
    centre = a.mean(axis=1)
    radius = np.sqrt(((a - centre[:, None]) ** 2).sum(axis=-1)).max(axis=1)
    out = np.sqrt(((centre - o_centre[l]) ** 2).sum(axis=-1)) - radius - o_radius[l] - grow
    near = np.nonzero(out <= screen)[0]
    if len(near):
        mask = np.ones(a.shape[:2], dtype=bool)[near]
        _, _, dist, ok = separating_direction(a[near], mask, obstacles.vertices[l[near]], obstacles.mask[l[near]])
        out[near] = np.where(ok, dist - grow[near], -np.inf)
    return out


def _with_bends(relative, ends, scene, times, s, l) -> np.ndarray:
    """The relative vertices of sub-steps in which obstacle ``l``'s path bends: both ends' vertices minus every
    translation of the obstacle there (its ends' and each waypoint's inside).

    On each piece between two bends the obstacle moves linearly, so a vertex's path relative to it stays within
    δ of the hull of the vertex at both ends minus the obstacle's translation at the piece's ends; each of those
    lies in the hull of the vertex at both ends of the sub-step minus each translation (its chord point is a
    convex combination of the two ends), and so the whole relative path does.  Each sub-step takes only its own
    waypoints; the others, and those with fewer, repeat their two relative poses (the hull is unchanged).
    """
    t = scene.time + np.asarray(times, dtype=float)
    ta, tb = t[s], t[s + 1]
    bends: list[tuple[int, np.ndarray]] = []  # (row, the obstacle's translation at a waypoint inside its sub-step)
    for obstacle, motion in enumerate(scene.motions):
        breaks = motion.breakpoints() if motion is not None else ()
        if not len(breaks):
            continue
        rows = np.nonzero(l == obstacle)[0]
        inside = (ta[rows, None] < breaks[None, :]) & (breaks[None, :] < tb[rows, None])  # (rows, waypoints)
        for row, waypoint in zip(*np.nonzero(inside), strict=True):
            bends.append((int(rows[row]), motion.displacement(breaks[waypoint])[0]))
    if not bends:
        return relative
    count = np.bincount([row for row, _ in bends], minlength=len(s))
    extra = np.repeat(relative[:, None], int(count.max()), axis=1)  # (Q, B, 2v, d): copies change nothing
    used = np.zeros(len(s), dtype=int)
    for row, shift in bends:
        extra[row, used[row]] = ends[row] - shift[None, :]
        used[row] += 1
    return np.concatenate([relative, extra.reshape(len(s), -1, relative.shape[-1])], axis=1)
