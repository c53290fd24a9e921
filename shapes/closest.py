"""Closest points between the convex hulls of two vertex sets, vectorised over pairs.

For two disjoint convex polytopes a closest pair of points is always realised
by a vertex of one and a face of the other, or by two edges (in 2D: a vertex
and an edge).  The hulls' faces and edges are not needed: every segment
between two vertices of a set and every triangle of three lies inside its
hull, so the minimum over *all* vertex pairs (and, in 3D, triples) is the hull
distance, the true features being among them.  Padding vertices repeat a real
one and only add degenerate features, so padded sets need no mask here.

This is exact, needs no topology and no iteration (unlike GJK), and costs
O(v²) features per set in 2D and O(v³) in 3D: a few for the paper's points
and 2D boxes, but 56 triangles and 28 edges for a 3D box.  So a 3D point or
segment against a box (the arms' capsules among cuboids) takes a fast path:
in the box's own frame, the segment point closest to the box minimises a
convex piecewise quadratic (:func:`sephyr.shapes.kernels.segment_box_local_closest`)
and the box point is its clamp.  Boxes are recognised from their vertices
(the corner order of :class:`~sephyr.shapes.Box`, orthonormal axes);
anything else takes the general path.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations

import numpy as np

from .kernels import _dot, segment_box_local_closest  # _dot: by components, cheaper than a reduction here
from .shapes import box_frame

_EPS = 1e-300  # guards divisions by squared lengths of degenerate features
#: feature pairs tried in one vectorised call at most (~50 doubles each live at once): more go in chunks of pairs
_MOST_CANDIDATES = 400_000
#: the core of a set taken as the hull of its vertices in any order (a rotating body swept over an interval)
HULL = "hull"


@lru_cache(maxsize=64)
def segment_indices(v: int) -> tuple[np.ndarray, np.ndarray]:
    """Start and end vertex index of every segment between two of ``v`` vertices (a point: one degenerate segment)."""
    pairs = list(combinations(range(v), 2)) or [(0, 0)]
    i, j = np.array(pairs).T
    return i, j


@lru_cache(maxsize=64)
def triangle_indices(v: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex indices of every triangle of three of ``v`` vertices (none for fewer than three)."""
    triples = list(combinations(range(v), 3))
    if not triples:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0, int)
    i, j, k = np.array(triples).T
    return i, j, k


def triangle_edges(t0: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end vertex index of every edge of the triangles (t0, t1, t2), each edge once."""
    edges = np.unique(np.sort(np.concatenate([[t0, t1], [t1, t2], [t0, t2]], axis=1), axis=0), axis=1)
    return edges[0], edges[1]


def _unit_interval(t: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(t, 0.0), 1.0)  # np.clip costs several times more on small arrays


def _pick(sq: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pair (axis 0), the candidate of smallest squared distance; candidates on the middle axes."""
    P, d = pa.shape[0], pa.shape[-1]
    sq = sq.reshape(P, -1)
    i = sq.argmin(axis=1)
    rows = np.arange(P)
    return pa.reshape(P, -1, d)[rows, i], pb.reshape(P, -1, d)[rows, i], sq[rows, i]


def _vertices_segments_both_ways(a: np.ndarray, b: np.ndarray, a_segments: tuple, b_segments: tuple, shared: bool):
    """Best (point of a, point of b) over a's vertices against b's segments and, where a has two vertices or more,
    b's vertices against a's segments.

    Both families in one pass, the first family's candidates first (vertex-major): the first of the least is the
    pick that a pass per family and a pick between the two would make, with the same arithmetic, so the same values,
    in half the numpy calls (what the few pairs of a real-time re-plan pay for).  ``shared``: the segments are every
    pair of vertices (:func:`segment_indices`), so the candidates' indices are cached.
    """
    va, vb = a.shape[1], b.shape[1]
    point, start, end, first = (
        _both_ways_indices(va, vb) if shared else _both_ways_index_arrays(va, vb, a_segments, b_segments)
    )
    x = np.concatenate([a, b], axis=1)  # a's vertices, then b's
    q, s0 = _gather(x, point), _gather(x, start)
    e = _gather(x, end) - s0
    rel = q - s0
    t = _unit_interval(_dot(rel, e) / np.maximum(_dot(e, e), _EPS))
    diff = rel - t[..., None] * e  # vertex minus its foot on the segment
    sq = _dot(diff, diff)
    i = sq.argmin(axis=1)
    rows = np.arange(len(x))
    vertex = q[rows, i]
    foot = vertex - diff[rows, i]
    of_a = (i < first)[:, None]  # the vertex is a's (first family) or b's
    return np.where(of_a, vertex, foot), np.where(of_a, foot, vertex), sq[rows, i]


@lru_cache(maxsize=64)
def _both_ways_indices(va: int, vb: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    return _both_ways_index_arrays(va, vb, segment_indices(va), segment_indices(vb))


def _both_ways_index_arrays(va: int, vb: int, a_segments: tuple, b_segments: tuple):
    """Indices into a's vertices followed by b's: each candidate's vertex, segment start and end (shared (n,), or
    per set (P, n) where a set's segments are), and how many candidates the first family has (a's vertices)."""
    (sa0, sa1), (sb0, sb1) = a_segments, b_segments
    nb = np.shape(sb0)[-1]
    point = [np.repeat(np.arange(va), nb)]  # vertex-major: each vertex against every segment in turn
    start, end = [_tiled(sb0, va) + va], [_tiled(sb1, va) + va]
    if va > 1:
        na = np.shape(sa0)[-1]
        point.append(va + np.repeat(np.arange(vb), na))
        start.append(_tiled(sa0, vb))
        end.append(_tiled(sa1, vb))
    per_set = max(np.ndim(i) for i in (*start, *end))
    if per_set == 2:  # some segments per set: every index array per set
        rows = next(len(i) for i in (*start, *end) if np.ndim(i) == 2)
        point, start, end = (
            [np.broadcast_to(i, (rows, np.shape(i)[-1])) for i in family] for family in (point, start, end)
        )
    return (*(np.concatenate(family, axis=-1) for family in (point, start, end)), va * nb)


def _tiled(index: np.ndarray, times: int) -> np.ndarray:
    """``index`` (n,) or (P, n) repeated ``times`` along its last axis."""
    return np.tile(index, times) if np.ndim(index) == 1 else np.tile(index, (1, times))


def _segments_segments(p0, p1, q0, q1):
    """Best pair over segments p (P, Sa, d) x segments q (P, Sb, d) (Ericson, RTCD 5.1.9; degenerate ones included)."""
    p0, p1, q0, q1 = p0[:, :, None], p1[:, :, None], q0[:, None], q1[:, None]
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    a_safe, e_safe = np.maximum(a, _EPS), np.maximum(e, _EPS)
    denom = a * e - b * b
    s = np.where(denom > 1e-14 * a * e, _unit_interval((b * f - c * e) / np.maximum(denom, _EPS)), 0.0)
    t = (b * s + f) / e_safe
    # t outside [0, 1]: clamp it and take the s closest to the clamped point
    s = np.where(t < 0.0, _unit_interval(-c / a_safe), np.where(t > 1.0, _unit_interval((b - c) / a_safe), s))
    t = _unit_interval(t)
    s = np.where(a > _EPS, s, 0.0)  # a point: s = 0, t its projection
    t = np.where(a > _EPS, t, _unit_interval(f / e_safe))
    t = np.where(e > _EPS, t, 0.0)
    s = np.where((e > _EPS) | (a <= _EPS), s, _unit_interval(-c / a_safe))
    pa, pb = p0 + s[..., None] * d1, q0 + t[..., None] * d2
    diff = pa - pb
    return _pick(_dot(diff, diff), pa, pb)


def _vertices_faces(x: np.ndarray, y: np.ndarray, triangles: tuple | None = None):
    """Best (vertex of x, its projection inside a triangle of y's vertices), by barycentric coordinates.

    ``triangles``: vertex indices of y's triangles to try (default: every triple).
    Projections that fall outside a triangle are left to the segment
    features, so flat (degenerate) triangles are never candidates.
    """
    t0, t1, t2 = triangles or triangle_indices(y.shape[1])
    if np.shape(t0)[-1] == 0:
        return _pick(np.full((len(x), 1), np.inf), x[:, :1], x[:, :1])
    a = _gather(y, t0)  # (P, T, 3)
    v0, v1 = _gather(y, t1) - a, _gather(y, t2) - a
    d00, d01, d11 = _dot(v0, v0), _dot(v0, v1), _dot(v1, v1)
    denom = d00 * d11 - d01 * d01
    flat = denom <= 1e-12 * d00 * d11
    v2 = x[:, :, None, :] - a[:, None]  # (P, m, T, 3)
    d20, d21 = _dot(v2, v0[:, None]), _dot(v2, v1[:, None])
    inv = 1.0 / np.where(flat, 1.0, denom)[:, None]
    bv = (d11[:, None] * d20 - d01[:, None] * d21) * inv
    bw = (d00[:, None] * d21 - d01[:, None] * d20) * inv
    proj = a[:, None] + bv[..., None] * v0[:, None] + bw[..., None] * v1[:, None]
    diff = x[:, :, None, :] - proj
    sq = np.where((bv >= 0) & (bw >= 0) & (bv + bw <= 1) & ~flat[:, None], _dot(diff, diff), np.inf)
    return _pick(sq, np.broadcast_to(x[:, :, None, :], proj.shape), proj)


_CORNER_SIGNS = np.array([[1.0 if (i >> j) & 1 else -1.0 for j in range(3)] for i in range(8)])


def _boxes(b: np.ndarray, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(center, axes as rows, half extents, is_box) of 3D vertex sets of eight, in Box's corner order."""
    center, axes, half = box_frame(b)
    corners = center[:, None, :] + (
        _CORNER_SIGNS[None, :, :, None] * (half[:, None, :, None] * axes[:, None, :, :])
    ).sum(axis=2)
    gram = axes @ axes.transpose(0, 2, 1)
    scale = np.maximum(np.abs(b).max(axis=(1, 2)), 1.0)
    is_box = (
        (np.abs(corners - b).max(axis=(1, 2)) <= tolerance * scale)
        & (np.abs(gram - np.eye(3)).max(axis=(1, 2)) <= tolerance)
        & np.isfinite(half).all(axis=1)
    )
    return center, axes, half, is_box


def _segment_box(p0: np.ndarray, p1: np.ndarray, center: np.ndarray, axes: np.ndarray, half: np.ndarray):
    """Closest points of segments [p0, p1] (P, 3) and boxes, by the box-frame minimiser."""
    q0 = _dot(axes, (p0 - center)[:, None, :])
    d = _dot(axes, (p1 - p0)[:, None, :])
    t, _ = segment_box_local_closest(q0, d, half)
    local = q0 + t[:, None] * d
    pa = p0 + t[:, None] * (p1 - p0)
    pb = center + (axes * np.minimum(np.maximum(local, -half), half)[:, :, None]).sum(axis=1)
    diff = pa - pb
    return pa, pb, _dot(diff, diff)


def _box_features() -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The 12 edges and the 12 face triangles of a box's corners in Box's order (corner i: sign bits of i).

    Its other 16 vertex pairs and 44 triples lie inside the box: they can
    never hold a closest point that these miss.
    """
    edges = [(i, i | 1 << k) for i in range(8) for k in range(3) if not i >> k & 1]
    triangles = []
    for k in range(3):
        u, v = (axis for axis in range(3) if axis != k)
        for side in (0, 1):
            c00, c10, c11, c01 = (side << k | x << u | y << v for x, y in ((0, 0), (1, 0), (1, 1), (0, 1)))
            triangles += [(c00, c10, c11), (c00, c11, c01)]
    edge_ends = tuple(np.array(e) for e in zip(*edges, strict=True))
    return edge_ends, tuple(np.array(t) for t in zip(*triangles, strict=True))


_BOX_EDGES, _BOX_TRIANGLES = _box_features()


def closest_points(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points ``pa`` in hull(a), ``pb`` in hull(b) and their distance, for disjoint hulls.

    ``a`` (P, va, d), ``b`` (P, vb, d) with d = 2 or 3.  For overlapping hulls
    the result is some pair of boundary points, not a penetration: callers
    check separation (see :func:`separating_direction`).
    """
    if a.shape[2] != 3 or not len(a):
        return general_closest_points(a, b)
    pa, pb, dist = np.empty((len(a), 3)), np.empty((len(a), 3)), np.empty(len(a))
    is_box = _boxes(b)[3] if b.shape[1] == 8 else np.zeros(len(b), dtype=bool)
    if is_box.any() and a.shape[1] <= 2:  # a point or a segment: the box-frame minimiser
        center, axes, half, _ = _boxes(b[is_box])
        pa[is_box], pb[is_box], sq = _segment_box(a[is_box, 0], a[is_box, -1], center, axes, half)
        dist[is_box] = np.sqrt(sq)
        if is_box.all():
            return pa, pb, dist
    rows = np.nonzero(~is_box if a.shape[1] <= 2 else np.ones(len(a), dtype=bool))[0]
    box = is_box[rows]
    # a box's true edges and faces; any other set's hull faces (or every pair and triple of a small or flat one)
    b_features = (
        _features(b[rows])
        if not box.any()
        else _merged(
            [(np.nonzero(box)[0], (_BOX_EDGES, _BOX_TRIANGLES))]
            + [(np.nonzero(~box)[0][r], f) for r, f in _features_groups(b[rows[~box]])],
            len(rows),
            b.shape[1],
        )
    )
    pa[rows], pb[rows], dist[rows] = general_closest_points(a[rows], b[rows], *b_features, *_features(a[rows]))
    return pa, pb, dist


def _features(x: np.ndarray) -> tuple[tuple, tuple]:
    """((edge starts, ends), (triangle corners)) of each set of ``x``: shared (1-D) or one row per set (2-D)."""
    return _merged(_features_groups(x), len(x), x.shape[1])


def _features_groups(x: np.ndarray) -> list[tuple[np.ndarray, tuple]]:
    return hull_features(x) if x.shape[-1] == 3 and len(x) else [(np.arange(len(x)), (None, None))]


def _merged(groups: list[tuple[np.ndarray, tuple]], P: int, v: int) -> tuple[tuple, tuple]:
    """Groups' features as one set of index arrays: shared if one group has them all, else padded rows per set
    (a repeated edge or triangle adds nothing)."""
    full = [(rows, (f[0] or segment_indices(v), f[1] or triangle_indices(v))) for rows, f in groups if len(rows)]
    if len(full) == 1:
        return full[0][1]
    E = max(len(f[0][0]) for _, f in full)
    T = max(len(f[1][0]) for _, f in full)
    edges = np.zeros((2, P, E), dtype=np.intp)
    triangles = np.zeros((3, P, T), dtype=np.intp)
    for rows, (e, t) in full:
        for out, index, width in ((edges, e, E), (triangles, t, T)):
            stacked = np.stack(index)  # (2 or 3, n)
            padded = np.concatenate([stacked, np.repeat(stacked[:, :1], width - stacked.shape[1], axis=1)], axis=1)
            out[:, rows] = padded[:, None, :] if len(stacked[0]) else 0
    return (edges[0], edges[1]), (triangles[0], triangles[1], triangles[2])


def _gather(points: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``points`` (P, v, d) at ``index``: (n,) shared by every set, or (P, n) per set."""
    if index.ndim == 1:
        return points[:, index]
    return np.take_along_axis(points, index[:, :, None], axis=1)


def hull_features(x: np.ndarray, tolerance: float = 1e-9) -> list[tuple[np.ndarray, tuple]]:
    """Groups of the vertex sets ``x`` (P, v, 3) that share a triangulated hull: ``(rows, (edges, triangles))``.

    Every segment and triangle of a set's vertices lies inside its hull, so
    all of them are safe candidates (the ``(None, None)`` features: every pair
    and triple), but a 12-vertex link has 220 triples where its hull has some
    20 faces.  A set's hull (qhull) serves every other set of the call whose
    vertices all lie behind each of its faces, oriented outward as in the
    first (to ``tolerance`` of the scale): a closed surface of outward
    supporting faces, so that set's hull boundary, which holds for any rigid
    motion of a body, such as a link at every sample.  The next set outside it starts a group of its own.
    Sets of four vertices or fewer, and flat ones, keep every pair and triple.
    """
    P, v = x.shape[:2]
    every = (None, None)
    if v <= 4 or P == 0:
        return [(np.arange(P), every)]
    scale = tolerance * max(1.0, float(np.abs(x).max()))
    # a rigid motion keeps the distances between vertices: sets that share them to 1e-6 of the scale are tried
    # against one hull first (a hint only: every set is still checked against the faces it gets)
    spans = np.sqrt(_dot(x[:, 1:4] - x[:, :1], x[:, 1:4] - x[:, :1]))
    _, hint = np.unique(np.round(spans / (1e-6 * max(1.0, float(np.abs(x).max())))), axis=0, return_inverse=True)
    groups = []
    for h in range(int(hint.max()) + 1):
        groups += _shared_hulls(x, np.nonzero(hint.ravel() == h)[0], scale)
    return groups


def _shared_hulls(x: np.ndarray, left: np.ndarray, scale: float) -> list[tuple[np.ndarray, tuple]]:
    """:func:`hull_features` of the sets ``x[left]``."""
    from scipy.spatial import ConvexHull, QhullError

    every = (None, None)
    groups = []
    while len(left):
        reference = x[left[0]]
        try:
            hull = ConvexHull(reference)
        except QhullError:  # flat or degenerate: every pair and triple
            groups.append((left[:1], every))
            left = left[1:]
            continue
        triangles = hull.simplices.copy()
        a, b, c = (reference[triangles[:, i]] for i in range(3))
        inward = np.einsum("td,td->t", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
        triangles[inward] = triangles[inward][:, [0, 2, 1]]  # counter-clockwise seen from outside
        t0, t1, t2 = triangles.T
        sets = x[left]
        normal = np.cross(sets[:, t1] - sets[:, t0], sets[:, t2] - sets[:, t0])  # (L, T, 3), outward if it holds
        length = np.sqrt(_dot(normal, normal))
        beyond = np.einsum("ltd,lvd->ltv", normal, sets) - _dot(normal, sets[:, t0])[:, :, None]
        holds = ((beyond <= scale * length[:, :, None]).all(axis=(1, 2))) & (length > scale * scale).all(axis=1)
        holds[0] = True
        groups.append((left[holds], (triangle_edges(t0, t1, t2), (t0, t1, t2))))
        left = left[~holds]
    return groups


def general_closest_points(
    a: np.ndarray,
    b: np.ndarray,
    b_segments: tuple[np.ndarray, np.ndarray] | None = None,
    b_triangles: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    a_segments: tuple[np.ndarray, np.ndarray] | None = None,
    a_triangles: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every feature of ``a``'s vertices against ``b``'s: all pairs and triples, or each set's own edges and faces
    where given (:func:`hull_features`)."""
    va, d = a.shape[1], a.shape[2]
    vb = b.shape[1]
    sa0, sa1 = a_segments or segment_indices(va)
    sb0, sb1 = b_segments or segment_indices(vb)
    ta = (a_triangles or triangle_indices(va))[0] if d == 3 else np.zeros(0)
    tb = (b_triangles or triangle_indices(vb))[0] if d == 3 else np.zeros(0)
    ea, eb, fa, fb = (np.shape(i)[-1] for i in (sa0, sb0, ta, tb))
    candidates = va * eb + vb * ea + ea * eb + va * fb + vb * fa
    if len(a) > 1 and len(a) * candidates > _MOST_CANDIDATES:  # bound the temporaries: pairs in chunks
        step = max(1, _MOST_CANDIDATES // candidates)
        parts = [
            general_closest_points(
                a[i : i + step],
                b[i : i + step],
                *(
                    tuple(x if np.ndim(x) == 1 else x[i : i + step] for x in f) if f is not None else None
                    for f in (b_segments, b_triangles, a_segments, a_triangles)
                ),
            )
            for i in range(0, len(a), step)
        ]
        return tuple(np.concatenate([part[n] for part in parts]) for n in range(3))
    found = [_vertices_segments_both_ways(a, b, (sa0, sa1), (sb0, sb1), a_segments is None and b_segments is None)]
    if d == 3:
        a0, a1, b0, b1 = _gather(a, sa0), _gather(a, sa1), _gather(b, sb0), _gather(b, sb1)
        if va > 1 and vb > 1:
            found.append(_segments_segments(a0, a1, b0, b1))
        if vb > 2:
            found.append(_vertices_faces(a, b, b_triangles))
        if va > 2:
            pb, pa, sq = _vertices_faces(b, a, a_triangles)
            found.append((pa, pb, sq))
    if len(found) == 1:
        pa, pb, sq = found[0]
    else:
        pa, pb, sq = _pick(
            np.stack([f[2] for f in found], axis=1),
            np.stack([f[0] for f in found], axis=1),
            np.stack([f[1] for f in found], axis=1),
        )
    return pa, pb, np.sqrt(sq)


def separating_direction(
    a: np.ndarray, am: np.ndarray, b: np.ndarray, bm: np.ndarray, tolerance: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal ``w`` from hull(b) to hull(a), the bisecting offset ``c``, the distance, and ``ok``.

    ``w·y + c`` is positive on ``a``'s side.  ``ok`` is True where the hulls
    are disjoint, verified on the vertices (``mask`` True): every vertex of
    ``a`` is on or beyond the plane through its closest point, every vertex
    of ``b`` on or behind the plane through its own, both to ``tolerance``
    times the coordinates' scale (one scale per call: its pairs come from
    one scene, and per-pair reductions would double the cost of a call).
    Touching or overlapping hulls are not ok.
    """
    pa, pb, dist = closest_points(a, b)
    scale = tolerance * max(1.0, *(float(np.abs(x).max()) for x in (a, b) if x.size))
    gap = dist > scale
    w = (pa - pb) / np.where(gap, dist, 1.0)[:, None]
    ok = gap & (np.where(bm, _dot(b - pb[:, None], w[:, None]), -np.inf).max(axis=1) <= scale)
    if a.shape[1] > 1:  # a single vertex is its own closest point: nothing to check on its side
        ok &= np.where(am, _dot(a - pa[:, None], w[:, None]), np.inf).min(axis=1) >= -scale
    c = -0.5 * _dot(pa + pb, w)
    return w, c, dist, ok


def hull_signed_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Between the hulls of point sets ``a`` (P, va, d) and ``b`` (P, vb, d): exact when they are disjoint.

    Where they overlap, minus their overlap along the line of their centroids,
    which is at least the penetration depth (the least overlap over all
    directions): a lower bound on the signed distance, never above it.
    """
    _, _, dist, ok = separating_direction(a, np.ones(a.shape[:2], bool), b, np.ones(b.shape[:2], bool))
    if ok.all():
        return dist
    axis = b.mean(axis=1) - a.mean(axis=1)
    norm = np.sqrt(_dot(axis, axis))
    axis = np.where((norm > 1e-12)[:, None], axis / np.where(norm > 1e-12, norm, 1.0)[:, None], np.eye(a.shape[2])[0])
    along_a, along_b = _dot(a, axis[:, None]), _dot(b, axis[:, None])
    overlap = np.minimum(along_a.max(axis=1) - along_b.min(axis=1), along_b.max(axis=1) - along_a.min(axis=1))
    return np.where(ok, dist, -np.maximum(overlap, 0.0))


def hull_pairs(robot, obstacles, pairs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """Signed distances of the listed (k, j, l) pairs of :class:`~sephyr.shapes.Primitives` taken as hulls.

    Every core is the hull of its vertices (a point, a segment, a polygon or a
    hull of vertex sets), grown by its inflation: so this serves the ``hull``
    cores of swept rotating bodies (:mod:`sephyr.slots`), which no
    edge-ordered kernel takes.
    """
    k, j, l = pairs
    core = hull_signed_distance(robot.vertices[k, j], obstacles.vertices[l])
    return core - robot.inflation[j] - obstacles.inflation[l]
