"""Which samples one hyperplane constrains: one sample, or both ends of an interval (swept).

A formulation holds one hyperplane per *slot*, robot primitive and obstacle
primitive.  :class:`SampleSlots` (the paper) has a slot per sample: the robot
is kept clear at the samples only, and may cut through an obstacle between
two.  :class:`SweptSlots` has a slot per interval k → k+1 whose robot
primitive is the convex hull of the primitive at both ends (for a circle or
sphere: a capsule), constrained at the vertices of both ends.  A hyperplane
that keeps both ends' vertices on the robot's side keeps every convex
combination there, so a robot that moves straight within an interval (the
holonomic robot) is collision-free in continuous time, not just at the
samples.  The hyperplane classifiers, filters and broad phase see the hull as
one more primitive and apply unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import ConfigError
from .options import Option
from .shapes import Primitives
from .shapes.closest import HULL

BETWEEN_SAMPLES = Option(
    "auto",
    "str",
    "what the hyperplanes keep clear: 'samples' (the paper: only the samples), 'swept' (the hull of each "
    "interval's two ends; for bodies that turn, grown by the robot's chord-deviation bound: collision-free "
    "between samples), 'samples_then_swept' (samples first; where exact geometry does not prove that plan clear "
    "between samples, swept from it), 'auto' (swept for a robot that moves straight and, among moving "
    "obstacles, for one that turns and bounds its motion; samples_then_swept for that one among still obstacles; "
    "else samples)",
    choices=("auto", "samples", "swept", "samples_then_swept"),
)
"""The option both built-in formulations declare (``formulation.between_samples``)."""

#: the core of a primitive's hull over an interval, for the cores whose hull is again a core the kernels know
_SWEPT_CORE = {"point": "segment"}


@dataclass(frozen=True)
class SampleSlots:
    """One slot per sample (the paper's formulation).

    ``then_swept``: a plan that exact geometry does not prove clear between
    samples is solved again with swept slots, from it
    (``between_samples = "samples_then_swept"``, :meth:`sephyr.planner.Planner.solve`).
    """

    then_swept: bool = False
    swept = False
    #: a slot's robot primitive is the hull of its vertices at two poses (the engine bounds its distances from theirs)
    hull_of_poses = False

    def count(self, n_samples: int) -> int:
        return n_samples

    def layout(self, robot: Primitives) -> Primitives:
        return robot

    def vertices(self, sample_vertices: np.ndarray) -> np.ndarray:
        """Slot vertices from robot vertices at every sample (K, Nr, v, d)."""
        return sample_vertices

    def samples(self, slot: int) -> tuple[int, ...]:
        """The samples whose robot vertices the hyperplanes of ``slot`` constrain."""
        return (slot,)

    def margins(self, ocp) -> ChordMargins | None:
        """The extra clearance the rows keep beyond D (None: none), built into ``ocp``'s NLP."""
        return None

    def penetration_vertices(self, vertices: np.ndarray, obstacle_centroids: np.ndarray) -> np.ndarray:
        """What the in-collision classifier separates for penetrating pairs (P, v, d): the primitive itself."""
        return vertices

    def moving_obstacles(self, scene, sample_times: np.ndarray) -> Primitives:
        """Each slot's obstacles, (K, No, v, d): where they are at the sample's time."""
        o = scene.obstacle_primitives
        K = len(sample_times)
        return Primitives(
            scene.obstacle_vertices_at(sample_times), np.broadcast_to(o.mask, (K,) + o.mask.shape), o.inflation, o.cores
        )

    def classifies_relatively(self, slot_obstacles: Primitives) -> bool:
        """Whether the engine classifies these slot obstacles in their own frame (``HyperplaneEngine._relative``)."""
        return False

    def obstacle_points(self, scene, sample_times: np.ndarray) -> np.ndarray:
        """Each slot's obstacle points for constraints (K, No, v, d): the vertices at the sample's time."""
        return scene.obstacle_vertices_at(sample_times)


@dataclass(frozen=True)
class SweptSlots:
    """One slot per interval k → k+1: the hull of the robot primitive at both ends."""

    swept = True
    hull_of_poses = False  # a circle's hull over an interval is a capsule, with kernels of its own
    then_swept = False

    def count(self, n_samples: int) -> int:
        return n_samples - 1

    def layout(self, robot: Primitives) -> Primitives:
        return Primitives(
            np.concatenate([robot.vertices, robot.vertices], axis=-2),
            np.concatenate([robot.mask, robot.mask], axis=-1),
            robot.inflation,
            tuple(_SWEPT_CORE[c] for c in robot.cores),
        )

    def vertices(self, sample_vertices: np.ndarray) -> np.ndarray:
        """(K − 1, Nr, 2v, d): vertices at sample k, then at sample k + 1."""
        return np.concatenate([sample_vertices[:-1], sample_vertices[1:]], axis=-2)

    def samples(self, slot: int) -> tuple[int, ...]:
        return (slot, slot + 1)

    def margins(self, ocp) -> ChordMargins | None:
        return None  # a body that moves straight stays in its hull: nothing to add

    def moving_obstacles(self, scene, sample_times: np.ndarray) -> Primitives:
        """Each interval's obstacles, (K − 1, No, 2v, d): the hull of each at both ends of the interval.

        An obstacle that translates linearly over the interval stays in that
        hull, and the robot in its own (:meth:`layout`): a plane between the
        two keeps them apart at every instant, not only at the samples.  A
        circle's hull is a capsule (core ``segment``), a polygon's the polygon
        swept along the displacement (the Minkowski sum with a segment, in
        counter-clockwise order; vertices repeated where the sweep adds none
        are masked).  2D circles and polygons only.

        Where an obstacle's path bends inside an interval (a waypoint between
        two samples), the hull of its two end poses would not hold it: every
        interval's obstacle is then the blocks of :func:`sweep_points` (its
        vertices at both ends and at each waypoint inside), which the engine
        classifies in the obstacle's own frame (:meth:`classifies_relatively`).
        """
        if bends_inside(scene, sample_times):
            check_sweepable_shapes(scene)
            return sweep_blocks(scene, sample_times)
        o = scene.obstacle_primitives
        check_sweepable(scene, sample_times)
        at = scene.obstacle_vertices_at(sample_times)  # (K, No, v, d)
        start, delta = at[:-1], at[1:, :, :1] - at[:-1, :, :1]  # a translation: one displacement per obstacle
        S, No, v, d = start.shape
        vertices = np.empty((S, No, 2 * v, d))
        mask = np.zeros((S, No, 2 * v), dtype=bool)
        cores = []
        for l, core in enumerate(o.cores):
            if core == "point":
                vertices[:, l, :2] = np.concatenate([start[:, l, :1], start[:, l, :1] + delta[:, l]], axis=1)
                vertices[:, l, 2:] = vertices[:, l, 1:2]
                mask[:, l, :2] = True
                cores.append("segment")
            else:
                vertices[:, l], mask[:, l] = _swept_polygon(start[:, l], o.mask[l], delta[:, l, 0])
                cores.append("polygon")
        return Primitives(vertices, mask, o.inflation, tuple(cores))

    def classifies_relatively(self, slot_obstacles: Primitives) -> bool:
        """Whether the engine classifies these slot obstacles in their own frame: the blocks of a path that bends."""
        return all(core == HULL for core in slot_obstacles.cores)

    def obstacle_points(self, scene, sample_times: np.ndarray) -> np.ndarray:
        """Each interval's obstacle points for constraints (K − 1, No, 2v, d): the vertices at both ends (the
        coupled formulation's, whose NLP holds that many: a path that bends inside an interval is refused)."""
        check_sweepable(scene, sample_times)
        at = scene.obstacle_vertices_at(sample_times)
        return np.concatenate([at[:-1], at[1:]], axis=2)

    def penetration_vertices(self, vertices: np.ndarray, obstacle_centroids: np.ndarray) -> np.ndarray:
        """For penetrating pairs: the point of each interval's segment nearest the obstacle's centroid, twice.

        The LS-SVM of a segment that tunnels through an obstacle (robot labels
        at both ends, obstacle labels between them) has a normal near zero and
        of arbitrary direction; adjacent intervals then get opposing planes
        and Ipopt reports local infeasibility (measured: 3 of the 4 scenes of
        the tests whose straight-line guess crosses an obstacle).  The LS-SVM
        of the segment's deepest point pushes the interval out of the
        obstacle the way the paper's sample-wise LS-SVM pushes a sample.  A
        segment through the centroid itself (a symmetric tunnel, where no side
        is preferred) is moved off it by a millimetre to the left of its
        direction, so that all its intervals choose the same side.
        """
        start, end = vertices[:, 0], vertices[:, -1]
        along = end - start
        t = ((obstacle_centroids - start) * along).sum(axis=1) / np.maximum((along * along).sum(axis=1), 1e-300)
        deepest = start + np.clip(t, 0.0, 1.0)[:, None] * along
        centred = np.sqrt(((deepest - obstacle_centroids) ** 2).sum(axis=1)) < 1e-9
        if centred.any():
            deepest[centred] += 1e-3 * _left_of(along[centred])
        return np.repeat(deepest[:, None, :], vertices.shape[1], axis=1)


def check_sweepable(scene, sample_times: np.ndarray) -> None:
    """Swept slots of moving obstacles: 2D circles or polygons, each moving linearly within every interval."""
    check_linear_within(scene, sample_times)
    check_sweepable_shapes(scene)


def check_sweepable_shapes(scene) -> None:
    """Swept slots of moving obstacles: a 2D scene, its moving obstacles circles or polygons."""
    if scene.dim != 2:
        raise ConfigError(
            "formulation.between_samples",
            "swept hyperplanes with moving obstacles are 2D only",
            accepted="'samples' for 3D scenes with moving obstacles",
        )
    if any(
        m is not None and c == "segment" for c, m in zip(scene.obstacle_primitives.cores, scene.motions, strict=False)
    ):
        raise ConfigError(
            "formulation.between_samples",
            "a moving capsule's hull over an interval is no primitive sephyr classifies",
            accepted="'samples', or circles and polygons for the moving obstacles",
        )


def check_linear_within(scene, sample_times: np.ndarray) -> None:
    """Every moving obstacle translates linearly within every interval (no waypoint strictly inside one)."""
    inside = bends_inside(scene, sample_times)
    if inside:
        l, b = inside
        raise ConfigError(
            f"scenario.obstacles[{l}].waypoints",
            f"the velocity changes at t = {b:g} s, inside a sample interval: the coupled formulation's swept rows "
            "hold the obstacle at the interval's two ends only",
            accepted="waypoint times on the sample grid, the decoupled formulation (which takes any waypoints), "
            "or formulation.between_samples = 'samples'",
        )


def bends_inside(scene, sample_times: np.ndarray) -> tuple[int, float] | None:
    """The first obstacle whose path bends strictly inside an interval, and when (None: every one moves linearly
    within every interval).

    A waypoint within a few rounding errors of a sample is on the grid: 0.4 + 24 · 0.4 is 10.000000000000002,
    and a waypoint at 10 s was refused. The hull then misses at most the speed change times that slack
    (1.4e-13 s at t = 10 s: 1.4e-13 m per m/s of change); the certificate follows the exact motion, so a plan
    that would cut the obstacle there fails certification rather than passing.
    """
    t = scene.time + np.asarray(sample_times, dtype=float)
    slack = 64 * np.finfo(float).eps * max(1.0, float(np.abs(t).max(initial=0.0)))
    for l, motion in enumerate(scene.motions):
        breaks = motion.breakpoints() if motion else ()
        inside = [b for b in breaks if np.any((t[:-1] + slack < b) & (b < t[1:] - slack))]
        if inside:
            return l, float(inside[0])
    return None


def _swept_polygon(vertices: np.ndarray, mask: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A convex polygon (S, v, 2), counter-clockwise, swept by ``delta`` (S, 2): (S, 2v, 2) and its mask.

    Walking the polygon, vertex i is followed by itself moved by ``delta``
    where its outgoing edge faces the motion and was not facing it before,
    and preceded by the moved copy where it stops facing it: the hull's
    boundary in order.  Copies the sweep does not add are masked (and keep
    the previous vertex, so they make zero-length edges the kernels skip).
    """
    v = vertices.shape[1]
    r = int(mask.sum())
    i = np.arange(v)
    nxt = np.where(i + 1 < r, i + 1, 0)
    prv = np.where(i > 0, i - 1, r - 1)
    e_next = vertices[:, nxt] - vertices
    e_prev = vertices - vertices[:, prv]

    def facing(e):  # the outward normal (ey, −ex) of a counter-clockwise edge points along the motion
        return e[..., 1] * delta[:, None, 0] - e[..., 0] * delta[:, None, 1] > 0

    f_prev, f_next = facing(e_prev), facing(e_next)
    moved = vertices + delta[:, None, :]
    first = np.where(f_prev[..., None], moved, vertices)
    second = np.where(f_next[..., None], moved, vertices)
    out = np.stack([first, second], axis=2).reshape(vertices.shape[0], 2 * v, 2)
    keep = np.stack([np.ones_like(f_prev), f_prev != f_next], axis=2).reshape(vertices.shape[0], 2 * v)
    keep[:, 2 * r :] = False
    out[:, 2 * r :] = out[:, 2 * r - 1 : 2 * r]  # padding repeats the last vertex
    return out, keep  # a masked copy equals the vertex before it: a zero-length edge, which the kernels skip


def _left_of(direction: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each direction (P, d): 2D its left, 3D its cross product with z (or x)."""
    if direction.shape[1] == 2:
        side = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    else:
        side = np.cross(direction, [0.0, 0.0, 1.0])
        flat = np.sqrt((side**2).sum(axis=1)) < 1e-12
        side[flat] = np.cross(direction[flat], [1.0, 0.0, 0.0])
    norm = np.sqrt((side**2).sum(axis=1))
    side[norm < 1e-12] = np.eye(direction.shape[1])[1]  # a robot at rest on the centroid: any side
    return side / np.sqrt((side**2).sum(axis=1))[:, None]


@dataclass(frozen=True)
class HullSlots(SweptSlots):
    """One slot per interval k → k+1 for bodies that turn: the hull of a primitive's vertices at both ends.

    A turning body leaves that hull between samples, but by no more than the
    robot's :meth:`~sephyr.interfaces.Robot.chord_deviation` δ: every vertex
    stays within δ of its chord, and the hull holds every chord.  So each
    slot's rows keep the hull clear by ``D + δ`` (:class:`ChordMargins`, a
    live parameter that follows δ at the current iterate, times ``cover``
    for the step it lags behind), which keeps the body clear at every
    instant.  The hull is a set of vertices in no order (core
    :data:`~sephyr.shapes.closest.HULL`), which the closest-point and LS-SVM
    classifiers take as they are.
    """

    hull_of_poses = True
    #: δ is read at the iterate before the one the rows constrain: the margin is this multiple of it
    cover: float = 1.25
    #: the largest margin (m): early iterates move fast, and an uncapped margin that grows with their speed
    #: pushed the UR5 harder still (no convergence in 1 000 iterations). Capped, a motion whose bound exceeds
    #: it is not safe by construction, and the certificate finds out (measured on the UR5's tuning scenes:
    #: 0.05 m gave 8/10 proved, 0.02 m and 0.01 m 9/10)
    cap: float = 0.02

    def layout(self, robot: Primitives) -> Primitives:
        vertices = np.concatenate([robot.vertices, robot.vertices], axis=-2)
        mask = np.concatenate([robot.mask, robot.mask], axis=-1)
        return Primitives(vertices, mask, robot.inflation, (HULL,) * robot.n)

    def penetration_vertices(self, vertices: np.ndarray, obstacle_centroids: np.ndarray) -> np.ndarray:
        """For penetrating pairs: the primitive at the end nearer the obstacle's centroid, twice.

        The LS-SVM of a hull that overlaps an obstacle mixes two poses and,
        measured on the UR5, kept the trajectory in collision for 1 000
        iterations; the LS-SVM of the deeper pose pushes it out as the
        paper's sample-wise LS-SVM does.
        """
        v = vertices.shape[1] // 2
        first, second = vertices[:, :v], vertices[:, v:]

        def gap(end):
            return ((end.mean(axis=1) - obstacle_centroids) ** 2).sum(axis=1)

        deeper = np.where((gap(first) <= gap(second))[:, None, None], first, second)
        return np.concatenate([deeper, deeper], axis=1)

    def margins(self, ocp) -> ChordMargins:
        return ChordMargins(ocp, self.cover, self.cap)

    def moving_obstacles(self, scene, sample_times: np.ndarray) -> Primitives:
        """Each interval's obstacles, (K − 1, No, (2 + B) v, d): the blocks of :func:`sweep_points`, any dimension."""
        return sweep_blocks(scene, sample_times)

    def classifies_relatively(self, slot_obstacles: Primitives) -> bool:
        return True

    def obstacle_points(self, scene, sample_times: np.ndarray) -> np.ndarray:
        """Each interval's obstacle points (K − 1, No, (2 + B) v, d): :func:`sweep_points`."""
        return sweep_points(scene, sample_times)


def sweep_blocks(scene, sample_times: np.ndarray) -> Primitives:
    """Each interval's obstacles, (K − 1, No, (2 + B) v, d): :func:`sweep_points` as hulls (core ``HULL``)."""
    at = sweep_points(scene, sample_times)
    o = scene.obstacle_primitives
    mask = np.tile(o.mask, (1, at.shape[2] // o.mask.shape[1]))
    return Primitives(at, np.broadcast_to(mask, at.shape[:-1]), o.inflation, (HULL,) * o.n)


def sweep_points(scene, sample_times: np.ndarray) -> np.ndarray:
    """Each interval's obstacle points (K − 1, No, (2 + B) v, d): its vertices at both ends of the interval and
    where it is at each waypoint time inside it.

    The hull of those holds the obstacle over the whole interval, however
    its piecewise-linear path bends there.  B is the most waypoints one
    interval holds, so the layout is the same for every interval (unused
    places repeat the start).
    """
    at = scene.obstacle_vertices_at(sample_times)
    points = [at[:-1], at[1:]]
    t = scene.time + np.asarray(sample_times, dtype=float)
    inside = [
        [(l, b, (t[:-1] < b) & (b < t[1:])) for b in motion.breakpoints()] if motion is not None else []
        for l, motion in enumerate(scene.motions)
    ]
    per_interval = [sum(mask for _, _, mask in bends) for bends in inside if bends]
    B = int(max((np.max(n) for n in per_interval), default=0))
    if B:
        base = scene.obstacle_primitives.vertices
        bends = np.repeat(at[:-1][:, :, None], B, axis=2)  # (K − 1, No, B, v, d)
        for l, motion in enumerate(scene.motions):
            used = np.zeros(len(t) - 1, dtype=int)
            for _, b, mask in inside[l]:
                k = np.nonzero(mask)[0]
                bends[k, l, used[k]] = base[l] + motion.displacement(b)[0]
                used[k] += 1
        points.append(bends.reshape(at.shape[0] - 1, at.shape[1], -1, at.shape[-1]))
    return np.concatenate(points, axis=2)


class ChordMargins:
    """The extra clearance ``δ[k, j]`` of :class:`HullSlots`' rows: the robot's bound at the current iterate.

    A live parameter of the NLP (zero derivative, like the hyperplanes),
    refreshed from the iterate at every solver iteration (or round) and from
    the initial guess when a scene is loaded.
    """

    def __init__(self, ocp, cover: float, cap: float):
        self.ocp, self.cover, self.cap = ocp, cover, cap
        self.n = ocp.robot.primitive_layout().n
        self._values = np.zeros(ocp.N * self.n)
        self.symbol = ocp.nlp.live_parameter(
            "chord_margins", ocp.N * self.n, lambda: self._values, self.cover_their_plan
        )
        ocp.nlp.on_iteration(self.refresh)
        ocp.on_load(lambda scene: self.refresh(ocp.nlp.bounds()["x0"]))

    def refresh(self, z: np.ndarray) -> None:
        ocp = self.ocp
        bound = ocp.robot.chord_deviation(ocp.state_values(z), ocp.control_values(z), np.diff(ocp.sample_times(z)))
        values = np.minimum(self.cover * np.asarray(bound, dtype=float).reshape(-1), self.cap)
        if not np.array_equal(values, self._values):
            self._values = values  # a new array object: the NLP's live values are joined again

    #: metres a plan's margin may exceed the one its round was solved with and still count as covered: the
    #: rounds' own noise (measured: margins that still grow by 1e-9 to 1e-6 m after five converged rounds)
    settle_tolerance = 1e-6

    @classmethod
    def cover_their_plan(cls, used: np.ndarray, now: np.ndarray) -> bool:
        """A round solved with margins ``used`` needs no other for them when its plan's own (``now``) are nowhere
        larger (to :attr:`settle_tolerance`): its rows kept the clearance its motion between samples asks for.
        Another round would only shrink them, contracting slowly (measured: by about 0.92 a round for a bicycle
        among ten boxes, which then ran out of rounds); the certificate judges the plan either way."""
        return bool(np.all(now <= used + cls.settle_tolerance))

    def margin(self, slot: int, j: int):
        """The SX margin of slot ``slot``, robot primitive ``j``."""
        return self.symbol[slot * self.n + j]


def row_margin(margins, slot: int, j: int):
    """What a row of slot ``slot``, robot primitive ``j`` keeps beyond D: 0, or ``margins.margin(slot, j)`` (the
    chord margin of :class:`ChordMargins`, or any object with that method)."""
    return 0.0 if margins is None else margins.margin(slot, j)


def plane_rows(
    engine,
    vertices,
    planes,
    margins=None,
    planes_per_primitive: int | None = None,
    zonotopes=None,
    smoothing: float = 0.0,
):
    """The decoupled formulation's rows ``w·p + b − (D_j + δ) ≥ 0``, one column of SX or MX (Section V).

    ``engine``: the :class:`~sephyr.engine.HyperplaneEngine` whose planes ``planes`` holds (its
    :meth:`~sephyr.engine.HyperplaneEngine.values`: every normal, then every offset); ``vertices``: the robot's
    vertices at each sample, each (Nr * v, d) as the robot's primitive layout orders them; ``margins``: what the
    rows keep beyond D (:func:`row_margin`; None: nothing); ``planes_per_primitive``: planes per slot and robot
    primitive, one per obstacle by default, fewer under a :class:`~sephyr.plane_budget.PlaneBudget` (whose
    values ``planes`` then holds). Row order: slot, its samples, robot primitive, vertex, obstacle (or budget
    row).

    ``zonotopes``: per sample, :meth:`sephyr.ocp.OCP.symbolic_zonotopes` (None: none); with ``smoothing`` ε > 0,
    a zonotope primitive (centre c, generators g_i) has one row per plane in place of its vertices' rows,
    ``w·c − Σ_i sqrt((w·g_i)² + ε²) + b − (D_j + δ)``.  Since ``sqrt(s² + ε²) ≥ |s|``, that row is at most the
    least of the vertex rows (``w·c − Σ_i |w·g_i|``, w a unit normal) and at least that minus ε per generator:
    it keeps every vertex clear, and up to ε more.
    """
    K, Nr, No = engine.shape
    No = No if planes_per_primitive is None else planes_per_primitive
    d = engine.layout.dim
    mask = engine.sample_robot.mask
    v_per = mask.shape[-1]
    W, B = planes[: K * Nr * No * d], planes[K * Nr * No * d :]
    # every row at once, one coordinate at a time: a CasADi call per row (or per sample and primitive) cost
    # 0.13 s (0.08 s) of a 0.45 s build (m = 160, N = 120, budget 2); the same sums, so the same values
    real = [np.nonzero(mask[j])[0] for j in range(Nr)]
    row_vertex, row_pair, row_primitive = [], [], []  # per vertex row: its vertex, its plane, its (slot, primitive)
    support_centre, support_generators, support_pair, support_primitive = [], [], [], []  # the same, zonotope rows
    centres, generators = [], []
    n_generators = 0  # generator rows stacked so far
    order = []  # the rows in output order: (0 for a vertex row or 1 for a support row, its index among those)
    for slot in range(K):
        for k in engine.slots.samples(slot):
            for j in range(Nr):
                pairs = range((slot * Nr + j) * No, (slot * Nr + j + 1) * No)
                zonotope = None if zonotopes is None or smoothing <= 0 or zonotopes[k] is None else zonotopes[k][j]
                if zonotope is not None:
                    centre, gens = zonotope
                    centres.append(centre)
                    generators.append(gens)
                    order += [(1, len(support_pair) + i) for i in range(No)]
                    support_centre += [len(centres) - 1] * No
                    support_generators += [list(range(n_generators, n_generators + gens.shape[0]))] * No
                    n_generators += gens.shape[0]
                    support_pair += pairs
                    support_primitive += [slot * Nr + j] * No
                    continue
                for v in real[j]:
                    order += [(0, len(row_pair) + i) for i in range(No)]
                    row_vertex += [(k * Nr + j) * v_per + v] * No
                    row_pair += pairs
                    row_primitive += [slot * Nr + j] * No
    if not order:
        return ca.vertcat()
    normals = ca.reshape(W, d, K * Nr * No)  # column: one plane's normal
    clearance = ca.DM(np.tile(np.asarray(engine.layout.inflation, dtype=float), K))  # per (slot, primitive)
    if margins is not None:
        clearance = clearance + ca.vertcat(*(row_margin(margins, slot, j) for slot in range(K) for j in range(Nr)))
    blocks = []
    if row_pair:
        dot = _dot_rows(ca.vertcat(*vertices), row_vertex, normals, row_pair, d)
        blocks.append(_offset(dot, B, clearance, row_pair, row_primitive))
    if support_pair:
        centres, generators = ca.vertcat(*centres), ca.vertcat(*generators)
        support = _support(centres, generators, support_centre, support_generators, normals, support_pair, smoothing)
        blocks.append(_offset(support, B, clearance, support_pair, support_primitive))
    if len(blocks) == 1:
        return blocks[0]
    kinds = np.array([kind for kind, _ in order])
    at = np.array([i for _, i in order]) + np.where(kinds == 1, len(row_pair), 0)
    return ca.vertcat(*blocks)[at.tolist()]


def _dot_rows(points, point_rows: list[int], normals, pairs: list[int], d: int):
    """``points[point_rows[r]] · normals[:, pairs[r]]`` for every r, as a column."""
    dot = points[point_rows, 0] * normals[0, pairs].T
    for c in range(1, d):
        dot = dot + points[point_rows, c] * normals[c, pairs].T
    return ca.reshape(dot, -1, 1)


def _offset(value, B, clearance, pairs: list[int], primitives: list[int]):
    """``value + b − (D_j + δ)`` per row; indexing a 1 x 1 matrix with a list gives a row: every term as a column."""
    return value + ca.reshape(B[pairs], -1, 1) - ca.reshape(clearance[primitives], -1, 1)


def _support(centres, generators, centre_rows, generator_rows, normals, pairs, smoothing: float):
    """``w·c − Σ_i sqrt((w·g_i)² + ε²)`` per row (:func:`plane_rows`); rows with fewer generators than the most
    leave the missing terms out."""
    d = centres.shape[1]
    value = _dot_rows(centres, centre_rows, normals, pairs, d)
    for i in range(max(len(g) for g in generator_rows)):
        has = [len(g) > i for g in generator_rows]
        rows = [r for r, h in enumerate(has) if h]
        dot = _dot_rows(generators, [generator_rows[r][i] for r in rows], normals, [pairs[r] for r in rows], d)
        term = ca.sqrt(dot**2 + smoothing**2)
        if all(has):
            value = value - term
        else:
            spread = ca.DM(ca.Sparsity.triplet(len(pairs), len(rows), rows, list(range(len(rows)))), 1.0)
            value = value - ca.mtimes(spread, term)
    return value


Slots = SampleSlots | SweptSlots | HullSlots


def bounds_its_motion(robot) -> bool:
    """Whether ``robot`` supplies a chord-deviation bound (:meth:`~sephyr.interfaces.Robot.chord_deviation`)."""
    return robot.chord_deviation(np.zeros((robot.nx, 2)), np.zeros((robot.nu, 1)), np.zeros(1)) is not None


def slots_for(between_samples: str, robot, scene=None, key: str = "formulation.between_samples") -> Slots:
    """The slots ``between_samples`` asks for, for ``robot`` (a :class:`~sephyr.interfaces.Robot`) in ``scene``.

    Swept: a robot of circles or spheres that moves straight gets the exact
    hulls of :class:`SweptSlots`; any other robot that bounds its motion the
    grown hulls of :class:`HullSlots`.  ``auto`` gives the first swept slots;
    the second, among still obstacles, sample slots that go on to swept ones
    where the plan is not proved (measured on the UR5 and the Panda: the grown
    hulls, from the start, found worse local optima and cost 2.5x the
    sample-wise solve), and among moving ones (``scene.moving``) the grown
    hulls from the start: there nearly every sample-wise plan cut a moving
    box, and the second solve cost more than it saved (docs/between_samples.md).
    """
    cores = robot.primitive_layout().cores
    straight = all(c in _SWEPT_CORE for c in cores) and robot.moves_straight
    if between_samples == "samples":
        return SampleSlots()
    if straight and between_samples != "samples_then_swept":
        return SweptSlots()
    bounded = straight or bounds_its_motion(robot)
    moving = scene is not None and scene.moving
    if bounded and (between_samples == "samples_then_swept" or (between_samples == "auto" and not moving)):
        return SampleSlots(then_swept=True)
    if bounded:
        return HullSlots()
    if between_samples == "auto":
        return SampleSlots()
    raise ConfigError(
        key,
        f"robot {robot.name!r} gives no bound on how far its body strays between samples "
        "(Robot.chord_deviation), so no swept hull can be kept clear",
        accepted="'samples' (the certificate then samples between samples), or a robot that bounds its motion",
    )
