"""A global path from OMPL, checked against the scene by Coal or by sephyr's exact geometry, as the initial guess.

The robot says what to search (``Robot.path_space``): a vehicle's pose along Reeds–Shepp curves (it can reverse)
or Dubins curves (it cannot), of its tightest turning radius; the holonomic robot's position along straight
segments; an arm's joints along straight segments in joint space, to the goal configuration of its own guess.
Every state OMPL checks is the robot posed there, kept at least ``clearance`` from every obstacle, a disc's
straight motion checked as the capsule it sweeps (the least distance along the motion), the obstacles where they
stand at the scene's time. ``collision_checker`` decides who answers for a planar robot: Coal's broad-phase tree,
one C++ query each (:mod:`.coal_checks`, the default), or sephyr's numpy kernels (each answer proved: bounding
boxes, separating axes, else exact distances); the two agree, so a seeded search finds the same path with either,
and Coal's is 2-3x faster. An arm's joints are checked by sephyr's kernels on its own kinematics. The path found
(shortened and smoothed when ``simplify``) is then resampled by its length at the transcription's samples; the
robot's other states (a steering angle, a speed, joint velocities) keep its own guess. OMPL's random numbers are
seeded before every search, so a search that ends before its ``time_limit`` is the same every run; one that does
not find a path in time falls back to the straight line (``fallback``) or makes the solve a ``plugin_error``.
Either way ``solver_stats["initial_guess"]`` records what happened.

OMPL 2's Python bindings (the ``ompl`` wheel, nanobind) are used as they are: no OMPL object outlives a
search, as nanobind reports the leaks of objects alive at exit.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import time

import numpy as np
from sephyr.errors import ConfigError, PluginFailure
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import InitialGuesser, Robot
from sephyr.options import Option, in_range, non_negative, positive
from sephyr.scene import Scene
from sephyr.shapes import Primitives
from sephyr.shapes.clearance import SegmentClearance
from sephyr.shapes.distance import PolygonEdges, pairwise_of
from sephyr.shapes.facets import halfspaces

from .coal_checks import CoalChecks

PLANNERS = {"rrt_connect": "RRTConnect", "rrt_star": "RRTstar", "bit_star": "BITstar", "prm_star": "PRMstar"}
DENSE = 400  # states of the dense path the samples are read from, along curves


class OMPLGuess(InitialGuesser):
    name = "ompl"
    summary = "a collision-free global path from OMPL (Reeds–Shepp/Dubins for vehicles, joints for arms), seeded"
    requires = ("ompl",)
    install_hint = 'pip install "sephyr[planning]" (the ompl wheel, 2.0 or newer)'
    options = {
        "planner": Option(
            "rrt_connect",
            "str",
            "OMPL's planner: rrt_connect stops at its first path (repeatable with its seed); the others improve "
            "theirs until time_limit (not repeatable)",
            choices=tuple(PLANNERS),
        ),
        "time_limit": Option(1.0, "float", "seconds the search may take", positive),
        "seed": Option(1, "int", "OMPL's random seed, set before every search", in_range(1, 2**31 - 1)),
        "clearance": Option(
            0.05, "float", "the least exact distance of the robot from every obstacle along the path (m)", non_negative
        ),
        "resolution": Option(
            0.002,
            "float",
            "how finely OMPL checks the motions between its states, a fraction of the search space's extent",
            in_range(1e-5, 0.5),
        ),
        "bounds_margin": Option(
            3.0, "float", "how far beyond the start, the goal and the obstacles the search may go (m)", non_negative
        ),
        "simplify": Option(True, "bool", "shorten and smooth the path found (OMPL's simplifySolution)"),
        "collision_checker": Option(
            "coal",
            "str",
            "what decides a planar robot's states and a disc's motions: coal (its broad-phase tree, one C++ query "
            "each) or sephyr (its numpy kernels); an arm's joints are checked by sephyr's kernels either way",
            choices=("coal", "sephyr"),
        ),
        "fallback": Option(True, "bool", "the straight line when no path is found in time; false: a failed solve"),
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.collision_checker == "coal" and importlib.util.find_spec("coal") is None:
            raise ConfigError(
                "initial_guess.ompl.collision_checker",
                "'coal' is not installed",
                accepted='pip install "sephyr[planning]" (it brings coal), or collision_checker = "sephyr"',
            )
        self._report: dict = {}
        self._last: tuple[bytes, np.ndarray] | None = None  # the last scene's path: a second solve reuses it

    def report(self) -> dict:
        return dict(self._report)

    def states(self, robot: Robot, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        space = robot.path_space()
        if space is None or space.kind not in ("pose", "position", "configuration"):
            raise ConfigError(
                "initial_guess.name",
                f"robot {robot.name!r} gives no path space (Robot.path_space) for a global planner",
                accepted="a vehicle, the holonomic robot or an arm, or initial_guess.name = 'straight_line'",
            )
        base = robot.initial_guess(scene, fractions)
        key = self._key(robot, scene)
        if self._last is not None and self._last[0] == key:
            path = self._last[1]
            self._report = {**self._report, "reused": True}
        else:
            path = self._search(robot, scene, space)
            self._last = (key, path)
        if path is None:
            return base
        out = base.copy()
        out[: len(path)] = _resample(path, fractions, space.kind == "pose")
        return out

    def _key(self, robot: Robot, scene: Scene) -> bytes:
        parts = [np.asarray(scene.start, float), np.asarray(scene.goal, float), scene.obstacle_primitives.vertices]
        robot_key = (robot.name, sorted((k, repr(v)) for k, v in robot.config.items()))  # equal robots share paths
        return b"".join(np.ascontiguousarray(p).tobytes() for p in parts) + repr((robot_key, scene.time)).encode()

    def _search(self, robot: Robot, scene: Scene, space) -> np.ndarray | None:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        t0 = time.perf_counter()
        pose = space.kind == "pose"
        ompl_space, curves, start, goal = self._search_space(ob, robot, scene, space)
        size = len(start)
        # the clearance asked, or less where the start or the goal has less (an arm that starts near a box):
        # halved until both ends pass, so that the search can leave them; the one used is recorded
        checks = self._coal_checks(robot, scene, space)
        for clearance in [self.clearance / 2**i for i in range(6)] + [0.0]:
            motion = None
            if checks is not None:
                valid = _checked_one_by_one(checks, clearance)
                if checks.discs and not pose:
                    motion = functools.partial(checks.motion, clearance=clearance)
            elif space.kind == "configuration":
                valid = _configuration_validity(robot, scene, clearance, size)
            elif (swept := _swept_validity(robot, scene, clearance)) is not None:
                valid = _states_as_capsules(swept)  # discs: a state is a capsule of no length, exactly
                motion = _one_motion(swept, size)
            else:
                valid = _validity(robot, scene, clearance, pose)
            if valid(np.vstack([start, goal])).all():
                break
        setup = og.SimpleSetup(ompl_space)
        if checks is not None:
            setup.setStateValidityChecker(lambda state: checks.state(_values(state, pose, size), clearance))
        else:
            setup.setStateValidityChecker(lambda state: bool(valid(_values(state, pose, size)[None])[0]))
        ends = [ompl_space.allocState(), ompl_space.allocState()]
        for state, values in zip(ends, (start, goal), strict=True):
            _assign(state, values, pose)
        setup.setStartAndGoalStates(ends[0], ends[1])
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(self.resolution)
        if not pose:  # straight motions: in one call (a curve's states, read one by one from OMPL, cost more)
            info.setMotionValidator(_batched_motions(ob, ompl_space, valid, motion, size))
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LogLevel.LOG_NONE)  # OMPL logs every search; a re-seed warns that earlier RNGs keep theirs
        try:
            ou.RNG.setSeed(self.seed)
            setup.setPlanner(getattr(og, PLANNERS[self.planner])(info))
            status = str(setup.solve(self.time_limit))
            exact = setup.haveExactSolutionPath()
            if exact and self.simplify:
                setup.simplifySolution()
            path = None
            if exact:
                geometric = setup.getSolutionPath()
                if pose:  # curves: read densely; straight segments are their ends (resampled by length alike)
                    geometric.interpolate(DENSE)
                path = np.array(
                    [_values(geometric.getState(i), pose, size) for i in range(geometric.getStateCount())]
                ).T
        finally:
            ou.setLogLevel(level)
        self._report = {
            "name": self.name,
            "status": "found" if path is not None else "no_path",
            "ompl_status": status,
            "planner": self.planner,
            "curves": curves,
            "seed": self.seed,
            "clearance": clearance,
            "time_s": time.perf_counter() - t0,
        }
        if path is None:
            reason = f"OMPL's {self.planner} found no path clear by {clearance:g} m in {self.time_limit} s ({status})"
            if not self.fallback:
                raise PluginFailure(f"initial_guess 'ompl': {reason}")
            self._report.update(fallback="straight_line", reason=reason)
            return None
        if pose:
            path[2] = np.unwrap(path[2])
            path[2] += start[2] - path[2, 0]  # OMPL's yaw is in (-π, π]: continue from the start's heading
        metric = path[:2] if pose else path  # a pose's position; joints in their own units
        self._report["path_length"] = float(np.sqrt((np.diff(metric, axis=1) ** 2).sum(axis=0)).sum())
        if pose and abs(path[2, -1] - goal[2]) > 1e-6:
            self._report["heading_turns"] = round((path[2, -1] - goal[2]) / (2 * math.pi))
        return path

    def _coal_checks(self, robot: Robot, scene: Scene, space) -> CoalChecks | None:
        """Coal's checks for a planar robot in position or pose space, when asked for; None otherwise."""
        if self.collision_checker != "coal" or space.kind == "configuration" or robot.dim != 2:
            return None
        pose = space.kind == "pose"
        return CoalChecks(robot, scene, _rigid_footprint(robot, pose), pose)

    def _search_space(self, ob, robot: Robot, scene: Scene, space):
        """OMPL's space for ``space`` (its bounds set), the curves it draws, and the start and goal in it."""
        start = robot.initial_state(scene)
        goal = np.asarray(scene.goal, dtype=float)
        if space.kind == "pose":
            start = start[:3]
            if goal.size == 2:  # a position: arrive heading along the straight line to it
                goal = np.append(goal, math.atan2(*(goal - start[:2])[::-1]))
            radius = max(space.turning_radius, 1e-3)
            ompl_space = (ob.ReedsSheppStateSpace if space.reverse else ob.DubinsStateSpace)(radius)
            curves = "reeds_shepp" if space.reverse else "dubins"
        elif space.kind == "position":
            start, goal = start[: robot.dim], goal[: robot.dim]
            ompl_space, curves = ob.RealVectorStateSpace(robot.dim), "straight"
        else:  # joints: between the ends of the robot's own guess (an arm's goal configuration from its IK)
            ends = robot.initial_guess(scene, np.array([0.0, 1.0]))[: space.size]
            start, goal = ends[:, 0], ends[:, 1]
            ompl_space, curves = ob.RealVectorStateSpace(space.size), "joint_space"
        if space.kind == "configuration":
            low, high = (bound[: space.size] for bound in robot.state_bounds())
            if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
                raise ConfigError(
                    "initial_guess.name",
                    f"robot {robot.name!r} has unbounded joints ({low.tolist()} to {high.tolist()})",
                    accepted="joint limits in the robot's model, or initial_guess.name = 'straight_line'",
                )
        else:
            low, high = self._bounds(scene, start, goal, robot)
        searched = 2 if space.kind == "pose" else len(start)  # the bounded coordinates (a heading is an angle)
        bounds = ob.RealVectorBounds(searched)
        for i in range(searched):
            bounds.setLow(i, float(low[i]))
            bounds.setHigh(i, float(high[i]))
        ompl_space.setBounds(bounds)
        return ompl_space, curves, start, goal

    def _bounds(self, scene: Scene, start, goal, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        points = [start[None, : robot.dim], goal[None, : robot.dim]]
        obstacles = scene.obstacle_primitives
        if obstacles.n:
            points.append(obstacles.vertices[obstacles.mask])
        every = np.vstack(points)
        reach = self.bounds_margin + robot.clearance_radius()
        return every.min(axis=0) - reach, every.max(axis=0) + reach


def _batched_motions(ob, space, valid, motion, dim: int):
    """OMPL's motion check along a straight motion: as a whole, where ``motion`` can (discs: each sweeps a capsule,
    whose distance is the least along the motion), else OMPL's discrete check on the same states
    (``validSegmentCount`` of them, the end included, as its ``DiscreteMotionValidator`` takes them) decided in
    one call instead of one Python callback each.  It is built on a space information of its own,
    which it never reads: on the search's, which holds it, the two would keep each other alive (nanobind reports
    such leaks at exit)."""

    class BatchedMotions(ob.MotionValidator):
        def __init__(self):
            super().__init__(ob.SpaceInformation(space))

        def checkMotion(self, a, b):
            if motion is not None:
                return motion(a, b)
            start, end = _values(a, False, dim), _values(b, False, dim)
            n = space.validSegmentCount(a, b)
            return bool(valid(start + (end - start) * (np.arange(1, n + 1) / n)[:, None]).all())

    return BatchedMotions()


def _checked_one_by_one(checks: CoalChecks, clearance: float):
    """configurations (M, size) -> validity, through Coal's one query per state."""
    return lambda configurations: np.array([checks.state(c, clearance) for c in configurations], dtype=bool)


def _one_motion(swept, dim: int):
    """(start, end) OMPL states -> bool, through the batched capsule check."""
    return lambda a, b: bool(swept(_values(a, False, dim)[None], _values(b, False, dim)[None])[0])


def _swept_validity(robot: Robot, scene: Scene, clearance: float):
    """(starts, ends) positions (S, d) -> (S,) whether the robot translating from each start to its end keeps
    ``clearance`` from every obstacle at every instant, for a robot of discs (its primitives' cores points):
    each disc sweeps the capsule of its two positions, whose exact distance is the least the disc has along the
    motion, decided by :class:`sephyr.shapes.clearance.SegmentClearance` for the pairs whose bounding boxes
    meet.  A motion of no length is a state.  None for other robots."""
    layout = robot.primitive_layout()
    obstacles = scene.obstacle_primitives
    if robot.dim != 2 or any(core != "point" for core in layout.cores) or obstacles.n == 0:
        return None
    centres = _posed(robot, np.zeros(robot.dim))[:, 0]  # (Nr, 2)
    clearances = SegmentClearance(obstacles)
    low, high = _obstacle_boxes(obstacles, clearance + float(layout.inflation.max()))
    need = clearance + layout.inflation[:, None] + obstacles.inflation[None, :]  # (Nr, No)

    def swept(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        a, b = centres[None] + starts[:, None], centres[None] + ends[:, None]  # (S, Nr, 2)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        k, j, l = np.nonzero(np.all((low <= hi[:, :, None]) & (high >= lo[:, :, None]), axis=-1))
        ok = np.ones(len(starts), dtype=bool)
        if len(k):
            ok[k[~clearances.clear(a[k, j], b[k, j], l, need[j, l])]] = False
        return ok

    return swept


def _states_as_capsules(swept):
    """configurations -> validity, through a disc robot's motion check on motions of no length."""
    return lambda configurations: swept(configurations, configurations)


def _values(state, pose: bool, dim: int) -> np.ndarray:
    if pose:
        return np.array([state.getX(), state.getY(), state.getYaw()])
    return np.array([state[i] for i in range(dim)])


def _assign(state, values: np.ndarray, pose: bool) -> None:
    if pose:
        state.setX(float(values[0]))
        state.setY(float(values[1]))
        state.setYaw(float(values[2]))
    else:
        for i, value in enumerate(values):
            state[i] = float(value)


def _validity(robot: Robot, scene: Scene, clearance: float, pose: bool):
    """configurations (M, size) -> whether the robot posed at each keeps ``clearance`` from every obstacle.

    The footprint is posed by a rotation and a translation of its vertices at the zero configuration (a rigid
    body about the reference point: checked at random configurations first).  An obstacle whose bounding box is
    farther than the clearance from the footprint's is clear.  For the others, each facet normal of either hull
    is a separating axis to try (:func:`sephyr.shapes.facets.halfspaces`): a gap along one is a lower bound on
    their distance, so a gap of the clearance proves the pair clear, and no gap at all (convex hulls in 2D: every
    edge normal tried) proves that they overlap.  Only pairs between the two get exact signed distances.  Every
    answer is therefore exact.  One configuration at a time: OMPL asks for one, and a vectorised version was
    slower at that (1.8-3.1 s against 1.4-1.5 s for the parallel slot's search).
    """
    layout = robot.primitive_layout()
    obstacles = scene.obstacle_primitives
    local = _rigid_footprint(robot, pose)
    if obstacles.n == 0:
        return lambda configurations: np.ones(len(configurations), dtype=bool)
    low, high = _obstacle_boxes(obstacles, clearance + float(layout.inflation.max(initial=0.0)))
    planar = robot.dim == 2
    edges = PolygonEdges(obstacles) if planar else None  # the exact kernels' per-obstacle data, once
    if planar:
        facets, offsets = halfspaces(obstacles)  # (No, F, 2), (No, F)
        real_facet = np.linalg.norm(facets, axis=-1) > 0
        own, _ = halfspaces(layout.with_vertices(local))  # the footprint's normals, at the zero configuration
        real_own = np.linalg.norm(own, axis=-1) > 0
        spacing = layout.inflation[:, None] + obstacles.inflation[None, :]  # (Nr, No)
    Nr = layout.n

    def one(configuration: np.ndarray) -> bool:
        posed = _rigid(local, configuration, pose)
        flat = posed.reshape(-1, posed.shape[-1])  # padding repeats real vertices: the box is the same
        near = np.nonzero(np.all((low <= flat.max(axis=0)) & (high >= flat.min(axis=0)), axis=1))[0]
        if not len(near):
            return True
        if planar:
            # (Nr, n, F): the gap of robot primitive j beyond each facet of obstacle l, then beyond its own facets
            along = np.einsum("lfd,jvd->jlfv", facets[near], posed).min(axis=-1) - offsets[near][None]
            along = np.where(real_facet[near][None], along, -np.inf).max(axis=-1)
            if pose:
                c, s = math.cos(configuration[2]), math.sin(configuration[2])
                normals = own @ np.array([[c, s], [-s, c]])
            else:
                normals = own
            ahead = np.einsum("jed,jvd->jev", normals, posed).max(axis=-1)  # the footprint's support on each
            beyond = np.einsum("jed,lod->jleo", normals, obstacles.vertices[near]).min(axis=-1) - ahead[:, None]
            beyond = np.where(real_own[:, None], beyond, -np.inf).max(axis=-1)
            separation = np.maximum(along, beyond)  # a lower bound on each hull distance, (Nr, n)
            if np.all(separation - spacing[:, near] >= clearance):
                return True
            if np.any(separation < 0.0):
                return False  # no axis separates: the hulls overlap, the distance is below zero
        pairs = (np.zeros(Nr * len(near), dtype=int), np.repeat(np.arange(Nr), len(near)), np.tile(near, Nr))
        return bool(pairwise_of(layout.with_vertices(posed[None]), obstacles, pairs, edges).min() >= clearance)

    return lambda configurations: np.array([one(c) for c in np.asarray(configurations, dtype=float)], dtype=bool)


def _rigid_footprint(robot: Robot, pose: bool) -> np.ndarray:
    """The robot's vertices (Nr, v, d) at the zero configuration, once its posing is checked to be a rigid body
    about the reference point (a rotation and a translation, at random configurations): the checks pose them
    so."""
    size = 3 if pose else robot.dim
    configurations = np.vstack([np.zeros(size), np.random.default_rng(0).uniform(-3.0, 3.0, (4, size))])
    states = np.zeros((len(configurations), robot.nx))
    states[:, :size] = configurations
    local, *posed = robot.posed_vertices(states)  # one call: the zero configuration, and four to check
    for configuration, vertices in zip(configurations[1:], posed, strict=True):
        if not np.allclose(_rigid(local, configuration, pose), vertices, atol=1e-9):
            raise ConfigError(
                "initial_guess.name",
                f"robot {robot.name!r}'s footprint is not a rigid body posed by its {'pose' if pose else 'position'}",
                accepted="a robot whose vertices are its zero configuration's rotated and moved, or 'straight_line'",
            )
    return local


def _configuration_validity(robot: Robot, scene: Scene, clearance: float, size: int):
    """joint configurations (M, size) -> whether the robot posed by its own kinematics (:meth:`Robot.vertices`,
    the other states at zero) keeps ``clearance`` from every obstacle: each primitive's bounding box screens the
    obstacles', and the pairs that meet get exact signed distances."""
    layout = robot.primitive_layout()
    obstacles = scene.obstacle_primitives
    if obstacles.n == 0:
        return lambda configurations: np.ones(len(configurations), dtype=bool)
    low, high = _obstacle_boxes(obstacles, clearance)  # each robot primitive adds its own inflation
    edges = PolygonEdges(obstacles) if robot.dim == 2 else None
    maps: dict[int, object] = {}

    def valid(configurations: np.ndarray) -> np.ndarray:
        configurations = np.asarray(configurations, dtype=float)
        count = len(configurations)
        if count not in maps:  # one map per batch size: building one costs more than the check
            maps[count] = robot.vertex_function.map(count)
        states = np.zeros((robot.nx, count))
        states[:size] = configurations.T
        posed = np.asarray(maps[count](states)).T.reshape((count,) + layout.vertices.shape)
        reach = layout.inflation[None, :, None]
        lo, hi = posed.min(axis=2) - reach, posed.max(axis=2) + reach  # (M, Nr, d)
        near = np.all((low[None, None] <= hi[:, :, None]) & (high[None, None] >= lo[:, :, None]), axis=-1)
        k, j, l = np.nonzero(near)
        ok = np.ones(count, dtype=bool)
        if len(k):
            exact = pairwise_of(layout.with_vertices(posed), obstacles, (k, j, l), edges)
            ok[k[exact < clearance]] = False
        return ok

    return valid


def _obstacle_boxes(obstacles: Primitives, grow: float) -> tuple[np.ndarray, np.ndarray]:
    """Each obstacle's bounding box (No, d), grown by its inflation and ``grow``: what a robot's box must meet
    for the pair to need a closer look."""
    points = np.where(obstacles.mask[..., None], obstacles.vertices, np.nan)
    reach = obstacles.inflation[:, None] + grow
    return np.nanmin(points, axis=1) - reach, np.nanmax(points, axis=1) + reach


def _posed(robot: Robot, configuration: np.ndarray) -> np.ndarray:
    """The robot's vertices (Nr, v, d) at a configuration, its other states at zero."""
    state = np.zeros(robot.nx)
    state[: len(configuration)] = configuration
    return robot.posed_vertices(state)[0]


def _rigid(local: np.ndarray, configuration: np.ndarray, pose: bool) -> np.ndarray:
    """The footprint's vertices (Nr, v, d) at one configuration."""
    if not pose:
        return local + configuration
    c, s = math.cos(configuration[2]), math.sin(configuration[2])
    return local @ np.array([[c, s], [-s, c]]) + configuration[:2]


def _resample(path: np.ndarray, fractions: np.ndarray, pose: bool) -> np.ndarray:
    """``path`` (rows, M) at these fractions of its length (a pose's: of its position, turning on the spot
    counted at the footprint's scale; otherwise of all its rows)."""
    if pose:
        step = np.sqrt((np.diff(path[:2], axis=1) ** 2).sum(axis=0)) + 1e-3 * np.abs(np.diff(path[2]))
    else:
        step = np.sqrt((np.diff(path, axis=1) ** 2).sum(axis=0))
    along = np.concatenate([[0.0], np.cumsum(step)])
    at = np.asarray(fractions, dtype=float) * along[-1]
    return np.vstack([np.interp(at, along, row) for row in path])


@hookimpl
def sephyr_register_initial_guesses(register):
    register.add(OMPLGuess)
