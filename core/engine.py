"""The hyperplane update of Algorithms 1-3, vectorised over all pairs.

State: for every slot ``k`` (a sample, or an interval in swept mode: see
:mod:`sephyr.slots`), robot primitive ``j`` and obstacle primitive
``l`` a unit normal ``w[k, j, l]`` and an offset ``offset[k, j, l]`` shifted to
the obstacle's support point (Section V), so that the constraint on robot
vertex ``p`` of primitive ``j`` is ``w·p + offset ≥ D_j``.

One update: exact distances for all pairs (one broad-phase call; in 3D only
for the pairs whose bounding spheres come within the filters' reach, the
others keep the spheres' lower bound, which decides the same; on grids of
many pairs only for the pairs of a neighbour list, :mod:`sephyr.neighbour_lists`) → is the
trajectory in collision? → LS-SVM (in collision) or QP-SVM (collision-free)
for the pairs within the broad-phase threshold → normalise, shift offsets →
trust region: a pair whose normal turned by at most ``trust_region_deg``
keeps its previous hyperplane (the paper's text; its Algorithm 3 box reads the
other way round, see docs/method.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .config import FILTER_OPTIONS
from .errors import PluginFailure
from .interfaces import BroadPhaseBackend, HyperplaneBackend, HyperplaneBatch
from .neighbour_lists import NeighbourList
from .options import resolve_options
from .shapes import Primitives
from .shapes.closest import HULL
from .shapes.distance import centroids, vertex_radii
from .slots import SampleSlots, Slots


@dataclass(frozen=True)
class Filters:
    """The update's filters (Algorithms 2-3), as the config's ``[filters]`` resolves them: each option, its
    meaning and its default are declared once, in :data:`sephyr.config.FILTER_OPTIONS`."""

    broad_phase_ls: float  # d_bp,1
    broad_phase_qp: float  # d_bp,2
    trust_region_deg: float  # θ_tr
    collision_tolerance: float
    eligible: str

    @classmethod
    def default(cls, **changes) -> Filters:
        """The defaults of ``[filters]`` with ``changes`` (validated like a config's)."""
        return cls(**resolve_options(FILTER_OPTIONS, changes, "filters"))


@dataclass
class HyperplaneStats:
    n_updates: int = 0
    n_updates_in_collision: int = 0
    n_ls: int = 0  # LS-SVM pair solves during updates (fallbacks included)
    n_qp: int = 0  # QP-SVM pair solves during updates
    n_qp_fallback: int = 0  # QP answers rejected by verification, replaced by LS-SVM
    n_ls_init: int = 0  # pair solves for the initial hyperplanes
    n_qp_init: int = 0
    n_kept_trust_region: int = 0
    t_ls_s: float = 0.0
    t_qp_s: float = 0.0
    t_update_s: float = 0.0  # whole updates: distances, classifiers, filters
    t_init_s: float = 0.0
    qp_failures: list = field(default_factory=list)  # reasons, first few
    #: a fixed budget of plane rows (sephyr.plane_budget): rows per (slot, robot primitive), None for all
    budget: int | None = None
    budget_reassigned: int = 0  # rows handed to another obstacle
    budget_overflows: int = 0  # assignments with more obstacles within the filters' reach than rows
    budget_most_within_reach: int = 0  # the most obstacles of one (slot, robot primitive) within reach at once
    budget_unassigned_slack: float = math.nan  # least slack of a pair without a row, at the last assignment

    def summary(self) -> dict:
        keys = (
            "n_updates",
            "n_updates_in_collision",
            "n_ls",
            "n_qp",
            "n_qp_fallback",
            "n_ls_init",
            "n_qp_init",
            "n_kept_trust_region",
            "t_ls_s",
            "t_qp_s",
            "t_update_s",
            "t_init_s",
            "budget",
            "budget_reassigned",
            "budget_overflows",
            "budget_most_within_reach",
            "budget_unassigned_slack",
        )
        out = {k: getattr(self, k) for k in keys}
        out["qp_failures"] = self.qp_failures[:5]
        return out


class HyperplaneEngine:
    def __init__(
        self,
        robot: Primitives,
        obstacles: Primitives,
        n_samples: int,
        in_collision: HyperplaneBackend,
        collision_free: HyperplaneBackend,
        broad_phase: BroadPhaseBackend,
        filters: Filters,
        slots: Slots | None = None,
        slot_obstacles: Primitives | None = None,
        fixed_samples: tuple[int, ...] = (),
    ):
        self.slots = slots or SampleSlots()
        #: samples the NLP cannot move (the start): a plane that cuts one is never kept by the trust region
        self.fixed_samples = tuple(fixed_samples)
        #: the obstacles move: each slot has its own obstacle primitives (:meth:`reset`'s ``slot_obstacles``)
        self.moving = slot_obstacles is not None
        self.layout = self.slots.layout(robot)  # the primitive each hyperplane separates (swept: a hull)
        self.sample_robot = robot  # the robot's own primitives, at one sample
        self.K = self.slots.count(n_samples)
        #: each fixed sample's slots (those whose planes constrain it), as a mask over the slots: a lookup per
        #: update where ``np.isin`` cost some 20 µs
        self._fixed_slots = {
            s: np.array([s in self.slots.samples(k) for k in range(self.K)], dtype=bool) for s in self.fixed_samples
        }
        self.in_collision = in_collision
        self.collision_free = collision_free
        self.broad_phase = broad_phase
        self.filters = filters
        self.shape = (self.K, robot.n, obstacles.n)
        self.obstacles = obstacles
        self.reset(obstacles, slot_obstacles)

    def reset(self, obstacles: Primitives, slot_obstacles: Primitives | None = None) -> None:
        """Start afresh for a new scene: its obstacles (same count and vertex layout), no hyperplanes, no statistics.

        ``slot_obstacles``: for moving obstacles, each slot's (slots, No, v, d),
        e.g. :meth:`~sephyr.slots.SampleSlots.moving_obstacles`.  The pair
        (k, j, l) then separates from obstacle primitive ``k * No + l`` of
        :attr:`slot_primitives`, one static set every kernel takes as it is.
        """
        if obstacles.vertices.shape != self.obstacles.vertices.shape:
            raise ValueError(
                f"obstacle layout {obstacles.vertices.shape} differs from the engine's {self.obstacles.vertices.shape}"
            )
        if (slot_obstacles is not None) != self.moving:
            raise ValueError(
                "an engine built for moving obstacles needs each slot's obstacles"
                if self.moving
                else "an engine built for static obstacles takes no slot obstacles"
            )
        self.obstacles = obstacles
        #: what each pair's plane is offset against: the obstacle primitive, or its hull over the slot
        self.slot_primitives = obstacles if slot_obstacles is None else slot_obstacles.flatten_sets()
        #: what the classifiers and distances see of the obstacle (``slot_primitives`` unless swept relatively)
        self.classified_primitives = self.slot_primitives
        self._sweeps = None
        if slot_obstacles is not None and self.slots.classifies_relatively(slot_obstacles):
            self._relative(obstacles, slot_obstacles)
        self.frozen = False  # True: updates do nothing (the planner's frozen finish)
        self.w = np.zeros(self.shape + (self.layout.dim,))
        self.offset = np.zeros(self.shape)
        self.stats = HyperplaneStats()
        self._last_vertices: np.ndarray | None = None
        self._values: np.ndarray | None = None  # cache: read at every constraint evaluation
        o = self.slot_primitives
        self._obstacle_centroid = centroids(o)
        self._obstacle_radius = vertex_radii(o.vertices, o.mask, self._obstacle_centroid) + o.inflation
        reach = max(self.filters.broad_phase_ls, self.filters.broad_phase_qp)
        #: grids of many pairs keep neighbour lists (:mod:`sephyr.neighbour_lists`): of the pairs whose distance
        #: bound, and of those whose plane's slack, may be within the filters' reach
        self._near = NeighbourList(self.layout.mask, reach, self.skin) if self._listed else None
        self._binding = NeighbourList(self.layout.mask, reach, self.skin) if self._listed else None
        self._changed = np.zeros(self.shape, dtype=bool)  # planes stored since the slack list's pass
        #: how many times planes were stored: equal counts, the same planes (what a caller may skip work on)
        self.plane_writes = 0

    def _relative(self, obstacles: Primitives, slot_obstacles: Primitives) -> None:
        """Moving obstacles of hull slots, classified in their own frame.

        A slot's obstacle points are blocks of the obstacle's vertices, each
        the obstacle translated to one time of the slot (:meth:`HullSlots.obstacle_points`).  The
        distance between a robot hull A and the obstacle B swept along those
        translations S is that between A ⊕ (−S) and B, and a plane that
        separates the latter with normal w separates the former with the same
        w (its offset taken at the true hull's support, as always).  So the
        classifiers see the robot's vertices minus every translation against
        the obstacle at the slot's start: B keeps its own few features (a box
        its 12 edges and faces) where the hull of all its translated copies
        would give the exact kernels every pair and triple of 16-24 points
        (measured on the UR5 among moving boxes: 1.4 s per update).
        """
        S, No, vertices, d = slot_obstacles.vertices.shape
        v = obstacles.vertices.shape[-2]
        blocks = slot_obstacles.vertices.reshape(S, No, vertices // v, v, d)
        self._sweeps = blocks[:, :, :, 0] - blocks[:, :, :1, 0]  # (S, No, M, d): each time's translation
        start = Primitives(
            blocks[:, :, 0], np.broadcast_to(obstacles.mask, (S, No, v)), obstacles.inflation, obstacles.cores
        )
        self.classified_primitives = start.flatten_sets()

    def values(self) -> np.ndarray:
        """Live-parameter vector: all normals (row-major) then all offsets."""
        if self._values is None:
            self._values = np.concatenate([self.w.reshape(-1), self.offset.reshape(-1)])
        return self._values

    #: bounding-sphere culling before the exact distances, except for 2D circle robots, whose whole grid costs
    #: no more than culling (30-45 µs): in 3D the exact kernels cost ~1.7 µs per pair (UR5: 660 pairs, 1.1 ms
    #: per update), and swept 2D slots (segments) ~0.6 µs (300 pairs: 190 µs)
    cull: bool = True
    #: grids of at least this many pairs cull through neighbour lists (2D circles included), with a skin of
    #: ``skin`` metres; measured (the same solves either way): at 2 400 pairs (m = 40, N = 60) they saved
    #: nothing, at 19 200 (m = 160, N = 120, budget 2) a quarter of the swept solve and half the sample-only one
    lists_from: int = 5_000
    skin: float = 0.5

    @property
    def _listed(self) -> bool:
        return self.cull and math.prod(self.shape) >= self.lists_from

    def distances(self, sample_vertices: np.ndarray) -> np.ndarray:
        """Signed distances (slots, Nr, No) from robot vertices at every sample (K, Nr, v, d).

        Exact where a pair is within the filters' reach or colliding.
        Elsewhere (culled: see :attr:`cull`) the bounding spheres' lower
        bound, above the reach: it makes the same decisions, neither near nor
        colliding.
        """
        return self._distances(self.slots.vertices(sample_vertices))

    def _distances(self, robot_vertices: np.ndarray) -> np.ndarray:
        robot = self.layout.with_vertices(robot_vertices)
        whole_grid = not self.cull or (self.layout.dim == 2 and robot_vertices.shape[-2] == 1 and not self._listed)
        if self.obstacles.n == 0 or (whole_grid and not self.moving):
            return self.broad_phase.distances(robot, self.obstacles)
        if whole_grid:
            every = np.nonzero(np.ones(self.shape, dtype=bool))
            return self._exact(robot, every).reshape(self.shape)
        reach = max(self.filters.broad_phase_ls, self.filters.broad_phase_qp)
        moved = self._near.moved(robot_vertices) if self._near is not None else None
        if moved is None:
            lower = self._lower_bounds(robot, robot_vertices)
            if self._near is not None:
                self._near.refresh(robot_vertices, lower)
            candidates = np.nonzero(lower <= reach)
        else:  # every unlisted pair is still beyond the reach
            lower = self._near.beyond(moved, self.shape)
            k, j, l = self._near.pairs
            bound = self._near.values - moved[k, j]
            lower[k, j, l] = bound
            close = bound <= reach
            candidates = (k[close], j[close], l[close])
        if len(candidates[0]):
            lower[candidates] = self._exact(robot, candidates)
        return lower

    def _lower_bounds(self, robot: Primitives, robot_vertices: np.ndarray) -> np.ndarray:
        """A lower bound on every pair's distance (slots, Nr, No): the poses' own for hulls, else spheres'."""
        if self.slots.hull_of_poses and not self.moving:
            return self._hull_lower_bounds(robot_vertices)
        centre = centroids(robot)
        radius = vertex_radii(robot_vertices, self.layout.mask, centre) + self.layout.inflation
        No = self.obstacles.n
        o_centre = self._obstacle_centroid.reshape(-1, No, self.layout.dim)[:, None]  # (1 or slots, 1, No, d)
        o_radius = self._obstacle_radius.reshape(-1, No)[:, None]
        gap = centre[:, :, None, :] - o_centre
        return np.sqrt((gap * gap).sum(axis=-1)) - radius[:, :, None] - o_radius

    def _hull_lower_bounds(self, robot_vertices: np.ndarray) -> np.ndarray:
        """Lower bounds (slots, Nr, No) on the distance of each hull of two poses, from the poses' own distances.

        A point of the hull of vertex sets V0 and V1 = V0 + Δ (vertex by
        vertex) is Σ α_i v0_i + Σ β_i v1_i = Σ (α_i + β_i) v0_i + Σ β_i Δ_i:
        within (Σ β) max |Δ| of pose 0's hull and, likewise, (Σ α) max |Δ| of
        pose 1's, so within max |Δ| / 2 of one of them.  Hence
        ``dist(hull) ≥ min(dist(pose 0), dist(pose 1)) − max |Δ| / 2``, from the
        fast kernels of the robot's own primitives: on the UR5 it let 21 of 630
        pairs through to the exact hull kernel, where bounding spheres let 160.
        """
        v = self.sample_robot.vertices.shape[-2]
        poses = np.concatenate([robot_vertices[:, :, :v], robot_vertices[-1:, :, v:]])  # the samples (K, Nr, v, d)
        ends = self.broad_phase.distances(self.sample_robot.with_vertices(poses), self.obstacles)
        step = poses[1:] - poses[:-1]
        moved = np.sqrt(np.where(self.sample_robot.mask, (step * step).sum(axis=-1), 0.0).max(axis=-1))
        return np.minimum(ends[:-1], ends[1:]) - moved[:, :, None] / 2

    def _exact(self, robot: Primitives, pairs: tuple) -> np.ndarray:
        """The broad phase's distances of ``pairs`` (k, j, l); swept relatively, one robot set per pair."""
        if self._sweeps is None:
            return self.broad_phase.distances_of(robot, self.slot_primitives, self._indexed(pairs))
        rv = self._relative_vertices(pairs, robot.vertices[pairs[0], pairs[1]])
        n = len(rv)
        per_pair = Primitives(
            rv[:, None], self._relative_mask(pairs[1])[:, None], robot.inflation[pairs[1]], (HULL,) * n
        )
        own = np.arange(n)
        return self.broad_phase.distances_of(
            per_pair, self.classified_primitives, (own, np.zeros(n, int), self._obstacle_index(pairs))
        )

    def _relative_vertices(self, pairs: tuple, rv: np.ndarray) -> np.ndarray:
        """(P, M·v, d): each pair's robot vertices minus every translation of its obstacle over the slot."""
        sweep = self._sweeps[pairs[0], pairs[2]]  # (P, M, d)
        return (rv[:, None, :, :] - sweep[:, :, None, :]).reshape(len(rv), -1, rv.shape[-1])

    def _relative_mask(self, j: np.ndarray) -> np.ndarray:
        return np.tile(self.layout.mask[j], (1, self._sweeps.shape[2]))

    def _indexed(self, pairs: tuple) -> tuple:
        """Pairs (k, j, l) as indices into :attr:`slot_primitives`: (k, j, k * No + l) when the obstacles move."""
        return pairs if not self.moving else (pairs[0], pairs[1], self._obstacle_index(pairs))

    def _obstacle_index(self, pairs: tuple) -> np.ndarray:
        return pairs[2] if not self.moving else pairs[0] * self.obstacles.n + pairs[2]

    # -- Algorithm 1, line 1 --------------------------------------------------------
    def initialise(self, sample_vertices: np.ndarray, backend: HyperplaneBackend | None = None) -> None:
        """Hyperplanes for every pair along the initial guess (no filter: nothing to keep).

        ``sample_vertices``: robot vertices at every sample (K, Nr, v, d).
        """
        t0 = time.perf_counter()
        robot_vertices = self.slots.vertices(sample_vertices)
        backend = backend or self.in_collision
        every = np.nonzero(np.ones(self.shape, dtype=bool))
        penetrating = (self._distances(robot_vertices) < 0)[every] if self.slots.swept else None
        w, ok = self._classify(backend, every, robot_vertices, initial=True, penetrating=penetrating)
        self._store(every, self._fall_back(w, ok, every, robot_vertices))
        self._last_vertices = sample_vertices.copy()
        self.stats.t_init_s += time.perf_counter() - t0

    def paper_initial(self, sample_vertices: np.ndarray) -> HyperplaneBackend:
        """The classifier for the initial planes along ``sample_vertices`` (K, Nr, v, d), by the paper's rule:
        LS-SVM where the guess collides and the planes are per sample, else the collision-free one (swept: an
        LS-SVM plane of a separated interval need not separate it)."""
        if self.slots.swept:
            return self.collision_free
        return self.in_collision if (self.distances(sample_vertices) < 0).any() else self.collision_free

    def seed(self, sample_vertices: np.ndarray, normals: np.ndarray) -> None:
        """Start from given normals (a warm start, e.g. the previous solve's shifted) instead of classifying.

        The offsets are put at the obstacles' support as they are now; a zero
        or non-finite normal gets the centroid direction, as a pair no
        classifier could separate.
        """
        t0 = time.perf_counter()
        if normals.shape != self.w.shape:
            raise ValueError(f"normals of shape {normals.shape}, the engine holds {self.w.shape}")
        every = np.nonzero(np.ones(self.shape, dtype=bool))
        w = normals[every]
        norm = np.sqrt((w * w).sum(axis=1))
        ok = np.isfinite(norm) & (norm > 1e-12)
        w = np.where(ok[:, None], w / np.where(ok, norm, 1.0)[:, None], 0.0)
        self._store(every, self._fall_back(w, ok, every, self.slots.vertices(sample_vertices)))
        self._last_vertices = sample_vertices.copy()
        self.stats.t_init_s += time.perf_counter() - t0

    # -- Algorithms 2 and 3 -----------------------------------------------------------
    def update(self, sample_vertices: np.ndarray) -> bool:
        """One inter-iteration update from the robot vertices at every sample; returns whether they collide.

        Runs between every two solver iterations, on a few hundred pairs at
        most: it works on index arrays of the pairs that matter and avoids
        ``einsum``/``linalg.norm``, whose fixed cost per call dominates at
        these sizes.
        """
        if self.frozen:
            return False  # a frozen finish: the planes stay as the last solve left them
        if self._same_iterate(sample_vertices):
            return False  # same iterate (e.g. the callback at iteration 0): nothing can change
        t0 = time.perf_counter()
        robot_vertices = self.slots.vertices(sample_vertices)
        dist = self._distances(robot_vertices)
        in_collision = bool((dist < -self.filters.collision_tolerance).any())
        backend = self.in_collision if in_collision else self.collision_free
        threshold = self.filters.broad_phase_ls if in_collision else self.filters.broad_phase_qp
        eligible = dist <= threshold
        if self.filters.eligible == "distance_or_slack":
            # the slack never exceeds the distance: it adds the pairs whose plane binds though the obstacle is far
            eligible |= self.slack(robot_vertices) <= threshold
        near = np.nonzero(eligible)
        if len(near[0]):
            w_new, ok = self._classify(backend, near, robot_vertices, penetrating=dist[near] < 0)
            turned = np.degrees(np.arccos(np.minimum(np.maximum((w_new * self.w[near]).sum(axis=1), -1.0), 1.0)))
            accept = ok & ((turned > self.filters.trust_region_deg) | self._cuts_a_fixed_sample(near, sample_vertices))
            self.stats.n_kept_trust_region += int(ok.sum() - accept.sum())
            self._store(tuple(a[accept] for a in near), w_new[accept])
        self._last_vertices = sample_vertices.copy()
        self.stats.n_updates += 1
        self.stats.n_updates_in_collision += int(in_collision)
        self.stats.t_update_s += time.perf_counter() - t0
        return in_collision

    def _same_iterate(self, sample_vertices: np.ndarray) -> bool:
        """Whether these vertices are the last update's, exactly."""
        return same_vertices(self._last_vertices, sample_vertices)

    def _cuts_a_fixed_sample(self, pairs: tuple, sample_vertices: np.ndarray) -> np.ndarray:
        """Per pair (k, j, l): whether its current plane leaves a fixed sample of slot k on the wrong side.

        The trust region keeps a plane whose new normal turned by little; kept
        where its row cuts the start, which no iterate can move, it leaves the
        NLP infeasible (measured: the holonomic robot, swept, starting 1-2 cm
        from a box ended in Infeasible_Problem_Detected; with this, it solves).
        """
        cut = np.zeros(len(pairs[0]), dtype=bool)
        k, j, _ = pairs
        for s, slots in self._fixed_slots.items():
            at = slots[k]
            if at.any():
                jj = j[at]
                at_s = tuple(a[at] for a in pairs)
                cut[at] |= self._slack_at(at_s, sample_vertices[s][jj], self.sample_robot.mask[jj]) < 0
        return cut

    def slack(self, robot_vertices: np.ndarray) -> np.ndarray:
        """Least ``w·p + offset − D`` over each pair's real vertices (slots, Nr, No): its constraint's slack.

        Exact wherever it may be within the filters' reach; on grids with
        neighbour lists, elsewhere a lower bound above the reach (which
        decides the same).  :meth:`slack_of` is exact for any pairs; where :attr:`slack_is_exact`, so is this.
        """
        moved = self._binding.moved(robot_vertices) if self._binding is not None else None
        if moved is None:
            values = self._every_slack(robot_vertices)
            if self._binding is not None:
                self._binding.refresh(robot_vertices, values)
                self._changed[...] = False
            return values
        values = self._binding.beyond(moved, self.shape)
        again = self._changed.copy()  # planes stored since the pass, and the listed pairs
        again[self._binding.pairs] = True
        pairs = np.nonzero(again)
        values[pairs] = self.slack_of(pairs, robot_vertices)
        return values

    @property
    def slack_is_exact(self) -> bool:
        """Whether :meth:`slack` is exact for every pair (no neighbour lists): :meth:`slack_of` would repeat it."""
        return self._binding is None

    def _every_slack(self, robot_vertices: np.ndarray) -> np.ndarray:
        # one coordinate at a time: the products and sums of ``(w * p).sum(axis=-1)`` in the same order (bit for
        # bit the same), without its (S, Nr, v, No, d) temporary (a map of 2 000 obstacles: 18 -> 4 ms a call)
        w, p = self.w[:, :, None, :, :], robot_vertices[:, :, :, None, :]
        values = w[..., 0] * p[..., 0]  # (S, Nr, v, No)
        for c in range(1, w.shape[-1]):
            values = values + w[..., c] * p[..., c]
        values = values + self.offset[:, :, None, :] - self.layout.inflation[None, :, None, None]
        return np.where(self.layout.mask[None, :, :, None], values, np.inf).min(axis=2)

    def slack_of(self, pairs: tuple, robot_vertices: np.ndarray) -> np.ndarray:
        """:meth:`slack` of ``pairs`` (k, j, l) only, exactly (the same sums, so the same values)."""
        k, j, _ = pairs
        return self._slack_at(pairs, robot_vertices[k, j], self.layout.mask[j])

    def _slack_at(self, pairs: tuple, points: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Least ``w·p + offset − D`` of each pair's plane over its ``points`` (P, v, d) where ``mask`` (P, v)."""
        k, j, l = pairs
        w = self.w[k, j, l][:, None, :]  # (P, 1, d)
        values = w[..., 0] * points[..., 0]
        for c in range(1, w.shape[-1]):
            values = values + w[..., c] * points[..., c]
        values = values + self.offset[k, j, l][:, None] - self.layout.inflation[j][:, None]
        return np.where(mask, values, np.inf).min(axis=1)

    # -- pieces: ``pairs`` are index arrays (k, j, l) ------------------------------------
    def _pair_data(self, pairs: tuple, robot_vertices: np.ndarray):
        """Each pair's robot vertices and mask (the slot's own), and what the classifiers see of its obstacle."""
        k, j, _ = pairs
        o, i = self.classified_primitives, self._obstacle_index(pairs)
        return robot_vertices[k, j], self.layout.mask[j], o.vertices[i], o.mask[i]

    def _in_obstacle_frame(self, pairs: tuple, rv: np.ndarray, rm: np.ndarray | None = None):
        """Robot vertices (and mask) as the classifiers see them: moved by every translation of a swept obstacle
        (:meth:`_relative`), else as they are."""
        if self._sweeps is None:
            return rv, rm
        return self._relative_vertices(pairs, rv), self._relative_mask(pairs[1])

    def _classify(
        self,
        backend: HyperplaneBackend,
        pairs: tuple,
        robot_vertices: np.ndarray,
        *,
        initial: bool = False,
        penetrating: np.ndarray | None = None,
    ):
        """Unit normals for the pairs; ok=False where none could be found.

        ``penetrating`` marks the pairs that overlap; where a slot's primitive
        is a hull (swept), penetration-capable classifiers see
        :meth:`~sephyr.slots.SweptSlots.penetration_vertices` for them.
        """
        own, rm, ov, om = self._pair_data(pairs, robot_vertices)
        rv = own
        if penetrating is not None and penetrating.any():
            rv = self._penetration_view(backend, pairs, own, penetrating)
        rv, rm = self._in_obstacle_frame(pairs, rv, rm)
        n = len(rv)
        t0 = time.perf_counter()
        batch = self._solve(backend, rv, rm, ov, om)
        elapsed = time.perf_counter() - t0
        penetration = backend.allows_penetration
        self._count(penetration, n, elapsed, initial)
        ok = batch.ok.copy()
        if not ok.all() and not penetration:
            self.stats.n_qp_fallback += int((~ok).sum())
            self.stats.qp_failures.extend(batch.reasons[: max(0, 5 - len(self.stats.qp_failures))])
            bad = ~ok
            t1 = time.perf_counter()
            if penetrating is not None and penetrating.any():
                rv, _ = self._in_obstacle_frame(
                    pairs, self._penetration_view(self.in_collision, pairs, own, penetrating)
                )
            fallback = self._solve(self.in_collision, rv[bad], rm[bad], ov[bad], om[bad])
            self._count(True, int(bad.sum()), time.perf_counter() - t1, initial)
            batch.w[bad] = fallback.w
            ok[bad] = fallback.ok
        norm = np.sqrt((batch.w * batch.w).sum(axis=1))
        ok &= np.isfinite(norm) & (norm > 1e-12)
        w = batch.w / np.where(ok, norm, 1.0)[:, None]
        return w, ok

    def _solve(self, backend: HyperplaneBackend, rv, rm, ov, om) -> HyperplaneBatch:
        """``backend.solve``, held to its contract: a raise or a malformed answer is a PluginFailure naming it.

        A non-finite normal or offset is a failed pair (``ok = False``, with a reason), never a plane.
        """
        slot = "in_collision" if backend is self.in_collision else "collision_free"
        who = f"hyperplane backend {backend.name!r} (hyperplanes.{slot})"
        try:
            batch = backend.solve(rv, rm, ov, om)
        except Exception as exc:  # a third-party backend may raise anything
            raise PluginFailure(f"{who} raised {type(exc).__name__}: {exc}") from exc
        n, _, d = rv.shape
        shapes = [getattr(getattr(batch, a, None), "shape", None) for a in ("w", "b", "ok")]
        if not isinstance(batch, HyperplaneBatch) or shapes != [(n, d), (n,), (n,)]:
            got = type(batch).__name__ if not isinstance(batch, HyperplaneBatch) else f"w, b, ok of shapes {shapes}"
            raise PluginFailure(f"{who} returned {got} for {n} pairs; a HyperplaneBatch of w ({n}, {d}), b, ok ({n},)")
        finite = np.isfinite(batch.w).all(axis=1) & np.isfinite(batch.b)
        if not finite.all():
            bad = batch.ok & ~finite
            batch.ok = batch.ok & finite
            batch.reasons = [*batch.reasons, *[f"{backend.name}: non-finite normal or offset"] * int(bad.sum())]
            batch.w = np.where(finite[:, None], batch.w, 0.0)
        return batch

    def _penetration_view(self, backend: HyperplaneBackend, pairs: tuple, rv: np.ndarray, penetrating: np.ndarray):
        if not backend.allows_penetration:
            return rv
        rv = rv.copy()
        rv[penetrating] = self.slots.penetration_vertices(
            rv[penetrating], self._obstacle_centroid[self._obstacle_index(pairs)[penetrating]]
        )
        return rv

    def _count(self, ls: bool, n: int, seconds: float, initial: bool) -> None:
        s = self.stats
        kind = "ls" if ls else "qp"
        if initial:
            setattr(s, f"n_{kind}_init", getattr(s, f"n_{kind}_init") + n)
            return
        setattr(s, f"n_{kind}", getattr(s, f"n_{kind}") + n)
        setattr(s, f"t_{kind}_s", getattr(s, f"t_{kind}_s") + seconds)

    def _store(self, pairs: tuple, w: np.ndarray) -> None:
        o, i = self.slot_primitives, self._obstacle_index(pairs)
        support = (w[:, None, :] * o.vertices[i]).sum(axis=-1).max(axis=1)  # padding repeats a real vertex
        self.w[pairs] = w
        self.offset[pairs] = -(support + o.inflation[i])
        self._changed[pairs] = True
        self._values = None
        self.plane_writes += 1

    def _fall_back(self, w: np.ndarray, ok: np.ndarray, pairs: tuple, robot_vertices: np.ndarray) -> np.ndarray:
        """``w`` (its own array) with :meth:`_fallback_direction` where not ``ok``, computed for those pairs only
        (at m = 10 000 the directions of all 1.2 million pairs, which the initial planes computed, cost 0.1 s)."""
        if not ok.all():
            bad = ~ok
            w[bad] = self._fallback_direction(tuple(a[bad] for a in pairs), robot_vertices)
        return w

    def _fallback_direction(self, pairs: tuple, robot_vertices: np.ndarray) -> np.ndarray:
        """Obstacle-to-robot centroid direction: used only where a classifier gave no normal."""
        rv, rm, _, _ = self._pair_data(pairs, robot_vertices)
        rc = np.einsum("pv,pvd->pd", rm.astype(float), rv) / rm.sum(axis=1)[:, None]
        direction = rc - self._obstacle_centroid[self._obstacle_index(pairs)]
        norm = np.linalg.norm(direction, axis=1)
        unit = np.zeros_like(direction)
        unit[:, 0] = 1.0
        return np.where((norm > 1e-12)[:, None], direction / np.where(norm > 1e-12, norm, 1.0)[:, None], unit)

    # -- diagnostics ------------------------------------------------------------------


def same_vertices(last: np.ndarray | None, now: np.ndarray) -> bool:
    """Whether ``now`` equals ``last`` (None: never), exactly (``np.array_equal``, at a third of its cost)."""
    return last is not None and last.shape == now.shape and bool((last == now).all())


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
