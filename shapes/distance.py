"""Exact signed distances between sphere-swept convex primitives, vectorised.

``signed_distance(a, b)`` works on broadcast batches of pairs.  Sign
convention: > 0 separated (Euclidean distance), 0 touching, < 0 penetrating
(minus the penetration depth, i.e. the shortest translation that separates).

2D: any convex cores (point, segment, polygon, box).  Separation is decided by
the separating-axis theorem over edge normals and edge directions of both
cores (a superset of the candidate axes, so the minimum overlap is still the
penetration depth); the distance of separated cores is the smallest
vertex-to-edge distance.
3D: point and segment cores against point, segment and box cores (exact; the
segment-box distance minimises the convex piecewise-quadratic squared distance
over its breakpoints).  A robot core that is a hull (a box or a polytope, such
as a simplified link mesh) takes the hull-to-hull kernel of
:func:`sephyr.shapes.closest.hull_signed_distance` against any obstacle:
exact while they are apart, a lower bound on the signed distance (never above
it) where they overlap.  Polytope obstacles need the ``coal`` backend.
"""

from __future__ import annotations

import numpy as np

from .closest import hull_signed_distance
from .errors import GeometryError
from .kernels import _amax, _amin, _any, _dot, segment_box_local_closest
from .primitives import Primitives
from .shapes import box_frame

_TINY = 1e-300
#: how far (m) an inside point's nearest-edge distance may exceed its nearest edge line's by rounding
_SIDE_AGREEMENT = 1e-9


class PolygonEdges:
    """What the 2D point and segment kernels need of the obstacles alone, computed once per obstacle set.

    Obstacles stay put during a solve while the robot moves: hoisting this
    out of the per-iteration call halves its cost (the arithmetic, and so
    every result, is unchanged).  For :func:`segment_distance_2d`: each
    edge's unit normal and direction (the obstacle's separating axes) and the
    obstacle's extent along them.
    """

    __slots__ = (
        "axis_valid",
        "bx",
        "by",
        "ee_safe",
        "ex",
        "ey",
        "hi",
        "length_safe",
        "lo",
        "polygon",
        "ux",
        "uy",
        "valid",
    )

    def __init__(self, obstacles: Primitives):
        # few numpy calls, not few flops: a real-time re-plan builds this for a handful of pairs, where each call's
        # fixed cost is the price (slices instead of np.roll, one pass over both kinds of axis)
        b = obstacles.vertices
        eb = np.concatenate([b[..., 1:, :], b[..., :1, :]], axis=-2) - b  # each vertex to the next
        kinds = set(obstacles.cores)
        if len(kinds) == 1:
            self.polygon = (np.ones if kinds <= {"polygon", "box"} else np.zeros)(len(obstacles.cores), dtype=bool)
        else:
            self.polygon = np.array([c in ("polygon", "box") for c in obstacles.cores])
        self.ex, self.ey = eb[..., 0], eb[..., 1]
        ee = self.ex * self.ex + self.ey * self.ey
        self.ee_safe = np.maximum(ee, _TINY)
        length = np.sqrt(ee)
        self.valid = length > 1e-12
        self.length_safe = np.where(self.valid, length, 1.0)
        self.bx, self.by = b[..., 0], b[..., 1]
        # the obstacle's separating axes, (..., 2 v): every edge's unit normal (ey, -ex), then its direction
        # (ex, ey) = (-ny, nx); hi and lo: the obstacle's extent along each
        nx, ny = self.ey / self.length_safe, -self.ex / self.length_safe
        self.ux, self.uy = np.concatenate([nx, -ny], axis=-1), np.concatenate([ny, nx], axis=-1)
        self.axis_valid = np.concatenate([self.valid, self.valid], axis=-1)
        along = self.bx[..., None, :] * self.ux[..., :, None] + self.by[..., None, :] * self.uy[..., :, None]
        self.hi, self.lo = along.max(axis=-1), along.min(axis=-1)


def pairwise(robot: Primitives, obstacles: Primitives, edges: PolygonEdges | None = None) -> np.ndarray:
    """Signed distances ``(..., Nr, No)`` between posed robot primitives ``(..., Nr, v, d)`` and obstacles.

    ``edges``: the obstacles' :class:`PolygonEdges`, when the caller keeps them (used for circle robots in 2D).
    """
    if obstacles.n == 0 or robot.n == 0:
        return np.zeros(robot.vertices.shape[:-2] + (obstacles.n,))
    a = robot.vertices[..., :, None, :, :]  # (..., Nr, 1, va, d)
    b = obstacles.vertices  # (No, vb, d) broadcasts as (..., 1, No, vb, d)
    d = robot.dim
    if d == 2 and a.shape[-2] == 1:  # every robot primitive is a circle: the common, fast case
        core = point_distance_2d(a[..., 0, :], edges or PolygonEdges(obstacles))
    elif d == 2 and a.shape[-2] == 2:  # circles and capsules (swept circles): segment cores
        core = segment_distance_2d(a[..., 0, :], a[..., 1, :], edges or PolygonEdges(obstacles))
    elif d == 2:
        core = core_distance_2d(a, b)
    else:
        core = _pairwise_3d(robot, obstacles, a, b)
    return core - robot.inflation[:, None] - obstacles.inflation[None, :]


def vertex_radii(vertices: np.ndarray, mask: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Largest distance from ``centre`` (..., n, d) to a real vertex of each set (..., n, v, d)."""
    rel = vertices - centre[..., None, :]
    return np.sqrt(np.where(mask, (rel * rel).sum(axis=-1), 0.0).max(axis=-1))


def centroids(p: Primitives) -> np.ndarray:
    """Mean of each primitive's real vertices: (..., n, d) from vertices (..., n, v, d)."""
    if p.n == 0:
        return np.zeros(p.vertices.shape[:-3] + (0, p.dim))
    m = p.mask.astype(float)
    return np.einsum("nv,...nvd->...nd", m, p.vertices) / m.sum(axis=1)[:, None]


#: a pair grid larger than this is culled by bounding spheres before the exact kernels (:func:`pairwise_near`)
CULL_PAIRS = 200_000


def pairwise_near(robot: Primitives, obstacles: Primitives, reach: float) -> np.ndarray:
    """:func:`pairwise` where it matters, lower bounds elsewhere: signed distances (K, Nr, No).

    Exact for every pair whose bounding spheres come within ``reach``, and
    for every pair whose spheres come nearer than the least exact distance
    found (so the least distance of the grid, and every verdict within
    ``reach``, are exact); every other pair holds a lower bound that exceeds
    both: its spheres' where they are near along one axis, else just above
    ``reach`` (:func:`_window_pairs`).  Grids of at most :data:`CULL_PAIRS`
    pairs are computed whole.  A map of 2 000 obstacles certified at 1 201
    sub-steps: 2.4 million pairs, of which a few thousand come near.
    """
    K, Nr = robot.vertices.shape[:2]
    if K * Nr * obstacles.n <= CULL_PAIRS:
        return pairwise(robot, obstacles)
    r_centre, o_centre = centroids(robot), centroids(obstacles)
    r_radius = vertex_radii(robot.vertices, robot.mask, r_centre) + robot.inflation
    o_radius = vertex_radii(obstacles.vertices, obstacles.mask, o_centre) + obstacles.inflation
    windowed = _window_pairs(r_centre, r_radius, o_centre, o_radius, reach)
    if windowed is not None:
        pairs, lower = windowed
        near = lower <= reach
        if near.any():
            close = tuple(a[near] for a in pairs)
            exact = pairwise_of(robot, obstacles, close)
            if exact.min() <= reach:  # so no pair beyond ``reach`` can come nearer than the least found
                dist = np.full((K, Nr, obstacles.n), np.nextafter(reach, np.inf))
                dist[pairs] = lower
                dist[close] = exact
                return dist
    # the whole grid of spheres: the window leaves most pairs in, or no pair comes within ``reach``
    gap = r_centre[:, :, None, :] - o_centre[None, None, :, :]
    lower = np.sqrt((gap * gap).sum(axis=-1)) - r_radius[:, :, None] - o_radius[None, None, :]
    dist, done = lower.copy(), np.zeros(lower.shape, dtype=bool)
    todo = lower <= reach
    if not todo.any():
        todo = lower <= lower.min()
    while (todo & ~done).any():
        pairs = np.nonzero(todo & ~done)
        dist[pairs] = pairwise_of(robot, obstacles, pairs)
        done |= todo
        todo = lower <= dist[done].min()  # a pair whose spheres come nearer could be nearer still
    return dist


#: :func:`_window_pairs` gives up (the caller takes the whole grid) when its window holds more of the grid than this
WINDOW_SHARE = 0.25


def _window_pairs(r_centre, r_radius, o_centre, o_radius, reach: float):
    """The pairs (k, j, l) whose bounding spheres may come within ``reach``, and their spheres' lower bounds.

    A sort and sweep along the axis over which the obstacles spread most: a
    robot sphere of centre c and radius r can come within ``reach`` only of
    obstacles whose centre lies within ``r + reach + max obstacle radius`` of
    c along that axis; every other pair is farther apart along the axis
    alone, so its distance exceeds ``reach`` (the window is widened by a
    relative 1e-9 against rounding).  The bounds are the spheres' own, by the
    same arithmetic as the whole grid's.  None when the window holds more than
    :data:`WINDOW_SHARE` of the grid (the whole grid is then as cheap).
    """
    K, Nr, d = r_centre.shape
    No = len(o_centre)
    axis = int(np.argmax(np.ptp(o_centre, axis=0)))
    order = np.argsort(o_centre[:, axis], kind="stable")
    along = o_centre[order, axis]
    centre = r_centre.reshape(-1, d)
    half = r_radius.reshape(-1) + reach + o_radius.max()
    half = half + 1e-9 * (1.0 + np.abs(centre[:, axis]) + half)
    lo = np.searchsorted(along, centre[:, axis] - half, side="left")
    hi = np.searchsorted(along, centre[:, axis] + half, side="right")
    counts = hi - lo
    total = int(counts.sum())
    if total > WINDOW_SHARE * K * Nr * No:
        return None
    robot_index = np.repeat(np.arange(K * Nr), counts)
    start = np.repeat(lo - np.cumsum(counts) + counts, counts)  # each pair's offset into ``order``
    l = order[start + np.arange(total)]
    k, j = np.divmod(robot_index, Nr)
    gap = r_centre[k, j] - o_centre[l]
    lower = np.sqrt((gap * gap).sum(axis=-1)) - r_radius[k, j] - o_radius[l]
    return (k, j, l), lower


def pairwise_of(
    robot: Primitives,
    obstacles: Primitives,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
    edges: PolygonEdges | None = None,
) -> np.ndarray:
    """Signed distances of the listed pairs only.

    ``pairs`` are index arrays (k, j, l) into ``robot.vertices`` (K, Nr, v, d) and the obstacles.

    The same kernels as :func:`pairwise`, on one row per pair instead of the
    full (K, Nr, No) grid: what a caller pays for is the pairs it asks for.
    """
    k, j, l = pairs
    out = np.empty(len(k))
    if len(k) == 0:
        return out
    a = robot.vertices[k, j]  # (P, va, d)
    if robot.dim == 2 and a.shape[-2] <= 2:
        if edges is None:  # the named obstacles' rows only: a new obstacle set costs what its pairs ask for
            picked = PolygonEdges(obstacles.take(l))
        else:
            picked = object.__new__(PolygonEdges)
            for name in PolygonEdges.__slots__:
                setattr(picked, name, getattr(edges, name)[l])
        if a.shape[-2] == 1:
            core = point_distance_2d(a[:, 0, :], picked)
        else:
            core = segment_distance_2d(a[:, 0, :], a[:, 1, :], picked)
    elif robot.dim == 2:
        core = core_distance_2d(a, obstacles.vertices[l])
    else:
        hull = np.array([c not in _SWEPT for c in robot.cores], dtype=bool)[j]
        seg0 = a[:, 0, :]
        seg1 = a[:, 1, :] if a.shape[-2] > 1 else seg0
        seg1 = np.where(np.array([robot.cores[i] == "segment" for i in j.tolist()], dtype=bool)[:, None], seg1, seg0)
        core = np.empty(len(k))
        kinds = np.array(obstacles.cores)[l]
        for kind in set(kinds.tolist()):
            sel = (kinds == kind) & ~hull
            if sel.any():
                core[sel] = _segment_core_distance(seg0[sel], seg1[sel], obstacles.vertices[l[sel]], kind)
        for body in np.unique(j[hull]):  # one body at a time, as in _pairwise_3d
            sel = j == body
            core[sel] = _hull_distance(a[sel], obstacles.vertices[l[sel]])
    out[:] = core - robot.inflation[j] - obstacles.inflation[l]
    return out


def point_distance_2d(p: np.ndarray, edges: PolygonEdges) -> np.ndarray:
    """Signed distance from points ``(..., 2)`` to the convex hulls (CCW, padded) behind ``edges``.

    Outside: the nearest edge distance.  Inside a polygon (``polygon`` True):
    minus the distance to the nearest edge line, the exact penetration depth.
    """
    e = edges
    rx, ry = p[..., 0, None] - e.bx, p[..., 1, None] - e.by
    t = np.minimum(np.maximum((rx * e.ex + ry * e.ey) / e.ee_safe, 0.0), 1.0)
    dx, dy = rx - t * e.ex, ry - t * e.ey
    dist = np.sqrt(_amin(dx * dx + dy * dy))
    # outward normal of a CCW edge is (ey, -ex)
    side = np.where(e.valid, (rx * e.ey - ry * e.ex) / e.length_safe, -np.inf)
    inside_depth = _amax(side)
    # inside a convex polygon the nearest edge is as near as the nearest edge line; an edge too short for a
    # normal (``valid``) has no side above, so without this a sliver (a box 1e-14 m wide) would call the whole
    # strip between its long edges, far beyond its ends, inside
    inside = e.polygon & (inside_depth <= 0) & (dist <= _SIDE_AGREEMENT - inside_depth)
    return np.where(inside, inside_depth, dist)


def segment_distance_2d(p0: np.ndarray, p1: np.ndarray, edges: PolygonEdges) -> np.ndarray:
    """Signed distance from segments ``p0 → p1`` (..., 2) to the convex hulls behind ``edges``.

    The same answer as :func:`core_distance_2d` for two-vertex robot cores
    (tested against it): separated, the least endpoint-to-edge or
    vertex-to-segment distance; overlapping, minus the least overlap over the
    separating-axis candidates (the obstacle's edge normals and directions,
    the segment's normal and direction).  Written out for two vertices with
    the obstacles' axes precomputed: about ten times faster than the general
    kernel on a swept trajectory.
    """
    e = edges
    ax, ay = p0[..., 0], p0[..., 1]  # (..., 1): [..., None] broadcasts them against the obstacles' (No, vb)
    bx_, by_ = p1[..., 0], p1[..., 1]
    sx, sy = bx_ - ax, by_ - ay
    # separated: endpoints to the obstacle's edges, the obstacle's vertices to the segment; both endpoints in one
    # stacked pass (the same arithmetic, half the numpy calls: their fixed cost is the price on a few pairs)
    rx, ry = _pair(ax, bx_)[..., None] - e.bx, _pair(ay, by_)[..., None] - e.by
    t = np.minimum(np.maximum((rx * e.ex + ry * e.ey) / e.ee_safe, 0.0), 1.0)
    dx, dy = rx - t * e.ex, ry - t * e.ey
    ends = _amin(dx * dx + dy * dy)
    ss = sx * sx + sy * sy
    rx, ry = e.bx - ax[..., None], e.by - ay[..., None]
    t = np.minimum(np.maximum((rx * sx[..., None] + ry * sy[..., None]) / np.maximum(ss, _TINY)[..., None], 0.0), 1.0)
    dx, dy = rx - t * sx[..., None], ry - t * sy[..., None]
    dist = np.sqrt(np.minimum(np.minimum(ends[0], ends[1]), _amin(dx * dx + dy * dy)))
    # overlap along the obstacle's axes (normals and directions)
    a0 = ax[..., None] * e.ux + ay[..., None] * e.uy
    a1 = bx_[..., None] * e.ux + by_[..., None] * e.uy
    o = np.minimum(np.maximum(a0, a1) - e.lo, e.hi - np.minimum(a0, a1))
    overlap = _amin(np.where(e.axis_valid, o, np.inf))
    # ... and along the segment's normal and direction
    length = np.sqrt(ss)
    moving = length > 1e-12
    safe = np.where(moving, length, 1.0)
    ux, uy = _pair(-sy / safe, sx / safe), _pair(sx / safe, sy / safe)  # (2, ...): both axes at once
    proj = e.bx * ux[..., None] + e.by * uy[..., None]
    a0 = ax * ux + ay * uy
    a1 = bx_ * ux + by_ * uy
    o = np.where(moving, np.minimum(np.maximum(a0, a1) - _amin(proj), _amax(proj) - np.minimum(a0, a1)), np.inf)
    overlap = np.minimum(np.minimum(overlap, o[0]), o[1])
    no_axis = np.isinf(overlap)  # two points: separated or coincident
    separated = (overlap < 0) | (no_axis & (dist > 0))
    return np.where(separated, dist, -np.where(no_axis, 0.0, overlap))


def _pair(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``np.stack([x, y])`` of two arrays of one shape, without np.stack's checks (which cost ten of these calls)."""
    return np.concatenate([x[None], y[None]])


def core_distance_2d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance between the convex hulls of 2D vertex sets (counter-clockwise, padded).

    Written with explicit x/y components: for the small per-pair arrays here,
    elementwise arithmetic is several times faster than broadcast einsum.
    """
    a, b = _broadcast_sets(a, b)
    ea = np.roll(a, -1, axis=-2) - a
    eb = np.roll(b, -1, axis=-2) - b
    edges = np.concatenate([ea, eb], axis=-2)
    ex, ey = edges[..., 0], edges[..., 1]
    ux = np.concatenate([ey, ex], axis=-1)  # edge normals, then edge directions
    uy = np.concatenate([-ex, ey], axis=-1)
    length = np.hypot(ux, uy)
    valid = length > 1e-12 * (1.0 + np.maximum(np.abs(ux), np.abs(uy)))
    safe = np.where(valid, length, 1.0)
    ux, uy = ux / safe, uy / safe
    pa = a[..., None, :, 0] * ux[..., :, None] + a[..., None, :, 1] * uy[..., :, None]
    pb = b[..., None, :, 0] * ux[..., :, None] + b[..., None, :, 1] * uy[..., :, None]
    overlap = np.minimum(_amax(pa) - _amin(pb), _amax(pb) - _amin(pa))
    overlap = np.where(valid, overlap, np.inf)
    depth = _amin(overlap)
    gap_axis = _any(overlap < 0)
    dist = np.minimum(_vertex_edge(a, b, eb), _vertex_edge(b, a, ea))
    no_axis = ~_any(valid)  # two points
    separated = gap_axis | (no_axis & (dist > 0))
    depth = np.where(no_axis, 0.0, depth)
    return np.where(separated, dist, -depth)


def _broadcast_sets(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lead = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    return np.broadcast_to(a, lead + a.shape[-2:]), np.broadcast_to(b, lead + b.shape[-2:])


def _vertex_edge(points: np.ndarray, starts: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """min over points and edges of the point-segment distance (2D or 3D)."""
    rel = points[..., :, None, :] - starts[..., None, :, :]
    e = edges[..., None, :, :]
    t = np.clip(_dot(rel, e) / np.maximum(_dot(e, e), _TINY), 0.0, 1.0)
    diff = rel - t[..., None] * e
    sq = _dot(diff, diff)
    return np.sqrt(_amin(sq.reshape(sq.shape[:-2] + (-1,))))


# -- 3D -------------------------------------------------------------------------
_SWEPT = ("point", "segment")


def _pairwise_3d(robot: Primitives, obstacles: Primitives, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[:-3] + (obstacles.n,))
    hull = np.array([c not in _SWEPT for c in robot.cores], dtype=bool)
    if not hull.all():  # robot cores as segments (a point is a segment of length 0)
        swept = robot if not hull.any() else _select(robot, ~hull)
        a_swept = a[..., ~hull, :, :, :]
        seg0, seg1 = a_swept[..., 0, :], _segment_end(a_swept, swept)
        part = np.empty(a_swept.shape[:-3] + (obstacles.n,))
        for core in set(obstacles.cores):
            idx = np.array([i for i, c in enumerate(obstacles.cores) if c == core])
            part[..., idx] = _segment_core_distance(seg0, seg1, b[idx], core)
        out[..., ~hull, :] = part
    for j in np.nonzero(hull)[0]:  # one body at a time: its poses share one triangulated hull (closest.hull_features)
        a_j = a[..., j, :, :, :]  # (..., 1, va, d)
        grid = a_j.shape[:-3] + (len(b),)  # (..., No)
        a_all = np.broadcast_to(a_j, grid + a_j.shape[-2:]).reshape((-1,) + a_j.shape[-2:])
        b_all = np.broadcast_to(b, grid + b.shape[-2:]).reshape((-1,) + b.shape[-2:])
        out[..., j, :] = _hull_distance(a_all, b_all).reshape(grid)
    return out


def _select(primitives: Primitives, keep: np.ndarray) -> Primitives:
    return Primitives(
        primitives.vertices[..., keep, :, :],
        primitives.mask[keep],
        primitives.inflation[keep],
        tuple(c for c, k in zip(primitives.cores, keep, strict=True) if k),
    )


def _hull_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return hull_signed_distance(np.ascontiguousarray(a), np.ascontiguousarray(b))


def _segment_core_distance(seg0: np.ndarray, seg1: np.ndarray, ob: np.ndarray, core: str) -> np.ndarray:
    """Distance from robot segments to obstacle cores ``ob`` (n, v, 3), all of kind ``core`` (broadcast)."""
    if core in _SWEPT:
        return segment_segment_distance(seg0, seg1, ob[:, 0, :], ob[:, 1, :] if ob.shape[1] > 1 else ob[:, 0, :])
    if core == "box":
        center, axes, half = box_frame(ob[:, :8, :])
        return segment_box_distance(seg0, seg1, center, axes, half)
    raise GeometryError(
        "broad_phase.backend",
        f"the analytic backend has no exact 3D distance for {core!r} obstacles",
        accepted="spheres, capsules and boxes, or backend 'coal' for polytopes",
    )


def _segment_end(a: np.ndarray, robot: Primitives) -> np.ndarray:
    if a.shape[-2] == 1:
        return a[..., 0, :]
    seg = np.array([c == "segment" for c in robot.cores])[:, None, None]
    return np.where(seg, a[..., 1, :], a[..., 0, :])


def segment_segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] (broadcast), exact (Ericson 5.1.9)."""
    p0, p1, q0, q1 = np.broadcast_arrays(p0, p1, q0, q1)
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...d,...d->...", d1, d1)
    e = np.einsum("...d,...d->...", d2, d2)
    f = np.einsum("...d,...d->...", d2, r)
    c = np.einsum("...d,...d->...", d1, r)
    b = np.einsum("...d,...d->...", d1, d2)
    denom = a * e - b * b
    eps = 1e-14
    p_point, q_point = a <= eps, e <= eps
    safe_a, safe_e = np.where(p_point, 1.0, a), np.where(q_point, 1.0, e)
    # general case (Ericson): closest points of the lines, clamped, then re-clamped
    s = np.where(
        denom > eps * np.maximum(a * e, _TINY), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0, 1), 0.0
    )
    t = (b * s + f) / safe_e
    s = np.where(t < 0, np.clip(-c / safe_a, 0, 1), np.where(t > 1, np.clip((b - c) / safe_a, 0, 1), s))
    t = np.clip(t, 0, 1)
    # degenerate segments (points)
    s = np.where(q_point, np.clip(-c / safe_a, 0, 1), s)
    t = np.where(q_point, 0.0, t)
    t = np.where(p_point, np.clip(f / safe_e, 0, 1), t)
    s = np.where(p_point, 0.0, s)
    t = np.where(p_point & q_point, 0.0, t)
    diff = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...d,...d->...", diff, diff))


def segment_box_distance(p0, p1, center, axes, half) -> np.ndarray:
    """Signed distance from segment [p0, p1] to boxes (center, axes rows, half extents)."""
    q0 = np.einsum("...kd,...d->...k", axes, p0 - center)
    q1 = np.einsum("...kd,...d->...k", axes, p1 - center)
    q0, q1, h = np.broadcast_arrays(q0, q1, half)
    d = q1 - q0
    dist = _segment_box_local(q0, d, h)
    inside = dist <= 0  # the penetration depth only where there is one: most pairs are apart
    if inside.any():
        dist = dist.copy()
        dist[inside] = -_segment_box_depth(q0[inside], q1[inside], h[inside])
    return dist


def _segment_box_local(q0: np.ndarray, d: np.ndarray, h: np.ndarray) -> np.ndarray:
    return segment_box_local_closest(q0, d, h)[1]


def _segment_box_depth(q0: np.ndarray, q1: np.ndarray, h: np.ndarray) -> np.ndarray:
    d = q1 - q0
    eye = np.broadcast_to(np.eye(3), q0.shape[:-1] + (3, 3))
    crosses = np.cross(d[..., None, :], eye)
    axes = np.concatenate([eye, crosses], axis=-2)
    length = np.linalg.norm(axes, axis=-1)
    valid = length > 1e-12
    axes = axes / np.where(valid, length, 1.0)[..., None]
    r = np.einsum("...kd,...d->...k", np.abs(axes), h)
    s0 = np.einsum("...kd,...d->...k", axes, q0)
    s1 = np.einsum("...kd,...d->...k", axes, q1)
    overlap = np.minimum(np.maximum(s0, s1) + r, r - np.minimum(s0, s1))
    return np.where(valid, overlap, np.inf).min(-1)
