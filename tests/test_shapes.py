"""Shapes: construction, validation errors, and exact distances against Coal."""

from __future__ import annotations

import ast
import math

import numpy as np
import pytest
from conftest import ROOT
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from sephyr.shapes import (
    Box,
    Capsule,
    Circle,
    GeometryError,
    Polygon,
    Polytope,
    Primitives,
    Sphere,
    shape_from_config,
)
from sephyr.shapes.clearance import SegmentClearance
from sephyr.shapes.distance import PolygonEdges, core_distance_2d, pairwise, pairwise_of, segment_distance_2d

coal_reference = pytest.importorskip("coal_reference")

coord = st.floats(-3.0, 3.0, allow_nan=False)
size = st.floats(0.1, 2.0)
radius = st.floats(0.0, 1.0)
angle = st.floats(-180.0, 180.0)


def sd(a, b) -> float:
    return float(pairwise(Primitives.from_shapes([a]), Primitives.from_shapes([b]))[0, 0])


def assert_matches_coal(a, b):
    """Equal to Coal, except where Coal is not exact.

    For two sphere-swept shapes whose cores (points, segments) intersect,
    Coal reports -(r_a + r_b); the true penetration depth (shortest separating
    translation) is deeper by the depth of the cores, which is what sephyr
    reports.  There sephyr must be at least that deep.  For two penetrating
    polygons Coal's EPA (on their prisms) can overestimate the depth — a
    triangle inside its double: 0.6294 against the true 0.5441 — so there the
    reference is the brute-force minimum of the projections' overlap.
    """
    expected = coal_reference.shape_distance(a, b)
    got = sd(a, b)
    swept = a.core in ("point", "segment") and b.core in ("point", "segment")
    cores_touch = sd(_core(a), _core(b)) <= 1e-12
    polygons = a.inflation == 0.0 and b.inflation == 0.0 and len(a.vertices) > 2 and len(b.vertices) > 2
    if swept and cores_touch:
        assert got <= expected + 1e-9, (a.to_config(), b.to_config())
    elif polygons and expected < -1e-6:
        assert got == pytest.approx(-_brute_force_depth(a.vertices, b.vertices), abs=1e-4), (
            a.to_config(),
            b.to_config(),
        )
        assert got >= expected - 1e-6  # never deeper than Coal's estimate
    else:
        assert got == pytest.approx(expected, abs=1e-6), (a.to_config(), b.to_config())


def _brute_force_depth(a: np.ndarray, b: np.ndarray, directions: int = 200_000) -> float:
    """Penetration depth of two convex polygons: the least overlap of their projections over many directions."""
    theta = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    u = np.stack([np.cos(theta), np.sin(theta)])
    pa, pb = a @ u, b @ u
    return float(np.minimum(pa.max(0) - pb.min(0), pb.max(0) - pa.min(0)).min())


def _core(shape):
    if shape.core == "point":
        return type(shape)(shape.vertices[0], 0.0)
    return Capsule(shape.vertices[0], shape.vertices[1], 0.0)


# -- construction and validation -------------------------------------------------
def test_box_vertices_counter_clockwise_and_round_trip():
    box = Box([1.0, 2.0], [2.0, 1.0], 30.0)
    v = box.vertices
    area = 0.5 * sum(v[i, 0] * v[(i + 1) % 4, 1] - v[(i + 1) % 4, 0] * v[i, 1] for i in range(4))
    assert area == pytest.approx(2.0)
    again = shape_from_config(box.to_config(), "b")
    np.testing.assert_allclose(again.vertices, v, atol=1e-12)


def test_polygon_reorders_clockwise_input():
    square = Polygon([[0, 0], [0, 1], [1, 1], [1, 0]])
    assert len(square.vertices) == 4
    v = square.vertices
    area = 0.5 * sum(v[i, 0] * v[(i + 1) % 4, 1] - v[(i + 1) % 4, 0] * v[i, 1] for i in range(4))
    assert area == pytest.approx(1.0)


@pytest.mark.parametrize(
    "vertices, fragment",
    [
        ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "vertices[2]"),  # reflex vertex: non-convex
        ([[0, 0], [1, 0], [2, 0], [1, 1]], "vertices[1]"),  # collinear
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "vertices[2]"),  # duplicate
        ([[0, 0], [1, 1], [2, 2]], "collinear"),  # zero area
        ([[0, 0], [1, 0]], "at least 3"),
        ([[0, 0], [1, float("nan")], [0, 1]], "NaN"),
    ],
)
def test_polygon_rejects_bad_input(vertices, fragment):
    with pytest.raises(GeometryError) as info:
        Polygon(vertices, key="scenario.obstacles[0]")
    assert fragment in str(info.value)
    assert "scenario.obstacles[0]" in str(info.value)


def test_polytope_rejects_interior_and_flat_points():
    cube = [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    Polytope(cube)
    with pytest.raises(GeometryError, match="not a vertex"):
        Polytope(cube + [[0.5, 0.5, 0.5]])
    with pytest.raises(GeometryError, match="coplanar"):
        Polytope([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])


@pytest.mark.parametrize(
    "table, fragment",
    [
        ({"shape": "circle", "center": [0, 0], "radius": -1.0}, "negative radius"),
        ({"shape": "box", "center": [0, 0], "size": [0.0, 1.0]}, "every side > 0"),
        ({"shape": "box", "center": [0, 0]}, "size"),
        ({"shape": "triangle", "vertices": []}, "accepted: 'circle'"),
        ({"shape": "circle", "center": [0, 0], "radius": 1.0, "colour": "red"}, "unknown key"),
        ({"shape": "circle", "center": [0, "a"], "radius": 1.0}, "center"),
    ],
)
def test_shape_config_errors_name_the_key(table, fragment):
    with pytest.raises(GeometryError) as info:
        shape_from_config(table, "scenario.obstacles[3]")
    assert fragment in str(info.value)
    assert "scenario.obstacles[3]" in str(info.value)


def test_transform_moves_vertices():
    c = Capsule([0, 0, 0], [1, 0, 0], 0.1)
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    moved = c.transformed(R, [0, 0, 1])
    np.testing.assert_allclose(moved.vertices, [[0, 0, 1], [0, 1, 1]], atol=1e-12)
    assert moved.inflation == 0.1 and isinstance(moved, Capsule)


# -- exact distances: hand-checked cases -----------------------------------------------
def test_known_distances():
    box = Box([0, 0], [2, 2])
    assert sd(Circle([3, 0], 0.5), box) == pytest.approx(1.5)
    assert sd(Circle([2, 2], 0.0), box) == pytest.approx(math.sqrt(2))
    assert sd(Circle([0.5, 0], 0.25), box) == pytest.approx(-0.75)  # depth 0.5 + radius
    assert sd(Circle([1.0, 0], 0.0), box) == pytest.approx(0.0)  # touching
    assert sd(Capsule([-3, 2], [3, 2], 0.5), box) == pytest.approx(0.5)
    assert sd(Sphere([0, 0, 3], 1.0), Box([0, 0, 0], [2, 2, 2])) == pytest.approx(1.0)
    # crossing capsule cores: depth of the crossing (SAT) plus both radii
    assert sd(Capsule([-1, 0], [1, 0], 0.1), Capsule([0, -1], [0, 1], 0.1)) == pytest.approx(-1.2)


# -- property tests against Coal ------------------------------------------------------------
points2 = st.tuples(coord, coord)


@st.composite
def polygons(draw):
    n = draw(st.integers(3, 7))
    centre = np.array(draw(points2))
    angles = np.sort(draw(st.lists(st.floats(0, 2 * math.pi), min_size=n, max_size=n, unique=True)))
    r = draw(st.floats(0.2, 1.5))
    pts = centre + r * np.column_stack([np.cos(angles), np.sin(angles)])
    try:
        return Polygon(pts)
    except GeometryError:
        assume(False)


@st.composite
def shapes_2d(draw):
    kind = draw(st.sampled_from(["circle", "capsule", "box", "polygon"]))
    if kind == "circle":
        return Circle(draw(points2), draw(radius))
    if kind == "capsule":
        a, b = np.array(draw(points2)), np.array(draw(points2))
        assume(np.linalg.norm(a - b) > 1e-3)
        return Capsule(a, b, draw(st.floats(0.01, 1.0)))
    if kind == "box":
        return Box(draw(points2), [draw(size), draw(size)], draw(angle))
    return draw(polygons())


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(shapes_2d(), shapes_2d())
def test_2d_distance_matches_coal(a, b):
    assert_matches_coal(a, b)


points3 = st.tuples(coord, coord, coord)


@st.composite
def swept_3d(draw):
    if draw(st.booleans()):
        return Sphere(draw(points3), draw(st.floats(0.01, 1.0)))
    a, b = np.array(draw(points3)), np.array(draw(points3))
    assume(np.linalg.norm(a - b) > 1e-3)
    return Capsule(a, b, draw(st.floats(0.01, 1.0)))


@st.composite
def obstacles_3d(draw):
    if draw(st.integers(0, 2)) == 0:
        return draw(swept_3d())
    rpy = [draw(angle), draw(st.floats(-89, 89)), draw(angle)]
    return Box(draw(points3), [draw(size), draw(size), draw(size)], rpy)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(swept_3d(), obstacles_3d())
def test_3d_distance_matches_coal(a, b):
    assert_matches_coal(a, b)


def test_batched_distances_equal_single_pairs():
    rng = np.random.default_rng(1)
    obstacles = [Box(rng.uniform(-2, 2, 2), rng.uniform(0.2, 1, 2), float(rng.uniform(-90, 90))) for _ in range(5)]
    obstacles += [Polygon([[0, 0], [1, 0], [0.5, 0.8]]), Circle([1, 1], 0.3)]
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    positions = rng.uniform(-3, 3, size=(20, 1, 1, 2))
    batched = pairwise(robot.with_vertices(positions), Primitives.from_shapes(obstacles))
    for k in range(20):
        for l, ob in enumerate(obstacles):
            assert batched[k, 0, l] == pytest.approx(sd(Circle(positions[k, 0, 0], 0.2), ob), abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([2, 3]))
def test_pairwise_of_listed_pairs_equals_the_grid(seed, dim):
    """Distances of listed pairs == the same entries of the full (K, Nr, No) grid."""
    rng = np.random.default_rng(seed)
    if dim == 2:
        robot = Primitives.from_shapes([Circle([0, 0], 0.2), Capsule([0, 0], [0.3, 0.1], 0.1)])
        obstacles = Primitives.from_shapes(
            [Box(rng.uniform(0, 4, 2), rng.uniform(0.2, 1, 2)) for _ in range(3)] + [Circle(rng.uniform(0, 4, 2), 0.3)]
        )
    else:
        robot = Primitives.from_shapes([Capsule([0, 0, 0], [0.3, 0.1, 0], 0.05), Sphere([0, 0, 0], 0.1)])
        obstacles = Primitives.from_shapes(
            [Box(rng.uniform(0, 2, 3), rng.uniform(0.2, 1, 3)) for _ in range(3)] + [Sphere(rng.uniform(0, 2, 3), 0.2)]
        )
    posed = robot.with_vertices(robot.vertices[None] + rng.uniform(0, 4 if dim == 2 else 2, size=(9, 1, 1, dim)))
    grid = pairwise(posed, obstacles)
    pairs = np.nonzero(rng.uniform(size=grid.shape) < 0.5)
    np.testing.assert_array_equal(pairwise_of(posed, obstacles, pairs), grid[pairs])


def test_a_polygon_nested_in_another_has_the_exact_depth():
    """The case hypothesis found: Coal's EPA says 0.6294; the least overlap over directions, and sephyr, say 0.5441."""
    a = Polygon([[-0.46822834364539817, -0.17539161384480992], [0.5, 0.0], [0.2701511529340699, 0.4207354924039483]])
    b = Polygon(
        [
            [-0.936456687, -0.350783228],
            [0.9999999999999982, 5.960464477539059e-08],
            [0.5403023058681398, 0.8414709848078965],
        ]
    )
    assert sd(a, b) == pytest.approx(-_brute_force_depth(a.vertices, b.vertices), abs=1e-5)
    assert coal_reference.shape_distance(a, b) < sd(a, b) - 0.05  # Coal overestimates here


def test_the_geometry_layer_imports_nothing_of_the_rest_of_sephyr():
    for path in sorted((ROOT / "shapes").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert node.level <= 1, f"{path.name}: relative import above sephyr.shapes"
                assert node.level == 1 or not (node.module or "").startswith("sephyr"), f"{path.name}: {node.module}"
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("sephyr") for a in node.names), path.name


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from([1e-14, 1e-13, 1e-12, 3e-12, 1e-9]),
    st.floats(0.2, 2.0),
    angle,
    st.floats(-3.0, 3.0),
    st.floats(-0.5, 0.5),
)
def test_a_points_distance_to_a_sliver_is_exact(width, length, rotation, along, across):
    """A box narrower than the kernels' shortest edge (1e-12 m) has no normal on its short sides: points on its long
    axis beyond its ends were inside for the point kernel (0 m instead of up to 2.9 m; a box of the config fuzzer)."""
    box = Box([1.0, -2.0], [width, length], rotation)
    turn = math.radians(rotation)
    axis, normal = np.array([-math.sin(turn), math.cos(turn)]), np.array([math.cos(turn), math.sin(turn)])
    for off_axis in (0.0, across):  # on the long axis (where it failed), and off it
        point = np.array([1.0, -2.0]) + along * axis + off_axis * normal
        beyond = max(abs(along) - length / 2, 0.0)
        exact = math.hypot(beyond, max(abs(off_axis) - width / 2, 0.0))
        got = sd(Circle(point, 0.0), box)
        assert got == pytest.approx(exact, abs=1e-9), (width, length, rotation, along, off_axis)
        # the segment and general kernels, on a segment of length 0, use the edges' directions too: they were right
        obstacles = Primitives.from_shapes([box])
        segment = segment_distance_2d(point[None, None], point[None, None], PolygonEdges(obstacles))[0, 0]
        general = core_distance_2d(np.stack([point, point])[None, None], obstacles.vertices)[0, 0]
        assert segment == pytest.approx(exact, abs=1e-9) and general == pytest.approx(exact, abs=1e-9)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(shapes_2d(), points2, points2, st.booleans())
def test_the_2d_segment_kernel_equals_the_general_one(obstacle, start, end, at_rest):
    """Swept circles are segments: their kernel must give the general SAT kernel's answer, overlap included."""
    p0 = np.array(start, float)
    p1 = p0 if at_rest else np.array(end, float)
    obstacles = Primitives.from_shapes([obstacle])
    fast = segment_distance_2d(p0[None, None], p1[None, None], PolygonEdges(obstacles))
    general = core_distance_2d(np.stack([p0, p1])[None, None], obstacles.vertices)
    assert fast[0, 0] == pytest.approx(general[0, 0], abs=1e-9)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(shapes_2d(), points2, points2, st.booleans(), st.floats(0.0, 1.5))
def test_a_segments_clearance_is_decided_as_its_exact_distance_decides(obstacle, start, end, at_rest, need):
    """The planner's predicate (separating-axis proofs, exact distances between) answers what the general SAT
    kernel's core distance answers; a pair that touches or overlaps is never clear of a need of a nanometre."""
    p0 = np.array(start, float)
    p1 = p0 if at_rest else np.array(end, float)
    obstacles = Primitives.from_shapes([obstacle])
    exact = core_distance_2d(np.stack([p0, p1])[None, None], obstacles.vertices)[0, 0]
    clear = SegmentClearance(obstacles).clear(p0[None], p1[None], np.zeros(1, dtype=int), np.array([need]))[0]
    if exact <= 0.0 and need > 1e-9:  # (a need of 1e-313 is met by a gap of 1e-160 that squares to zero)
        assert not clear
    elif exact > 1e-9 and abs(exact - need) > 1e-9:
        assert clear == (exact >= need)


def test_segment_clearances_in_one_call_equal_one_pair_at_a_time():
    rng = np.random.default_rng(3)
    shapes = [Box(rng.uniform(-3, 3, 2), rng.uniform(0.1, 2, 2), float(rng.uniform(0, 90))) for _ in range(6)]
    shapes += [Circle(rng.uniform(-3, 3, 2), 0.3), Capsule(rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), 0.1)]
    obstacles = Primitives.from_shapes(shapes)
    clearance = SegmentClearance(obstacles)
    a = rng.uniform(-4, 4, (400, 2))
    b = np.where(rng.uniform(size=(400, 1)) < 0.2, a, a + rng.normal(0, 1.5, (400, 2)))
    obstacle, need = rng.integers(0, obstacles.n, 400), rng.uniform(0, 1, 400)
    together = clearance.clear(a, b, obstacle, need)
    alone = [clearance.clear(a[i : i + 1], b[i : i + 1], obstacle[i : i + 1], need[i : i + 1])[0] for i in range(400)]
    np.testing.assert_array_equal(together, alone)
    assert 0.05 < together.mean() < 0.95


# -- hulls of many vertices: simplified covers and triangulated features ---------------
@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(4, 14))
def test_a_simplified_hull_lies_inside_and_its_inflation_covers_every_dropped_vertex_by_coal(seed, keep):
    from sephyr.shapes.simplify import simplified_hull

    rng = np.random.default_rng(seed)
    points = rng.normal(size=(int(rng.integers(5, 60)), 3)) * rng.uniform(0.05, 0.5, 3)
    vertices, inflation = simplified_hull(points, keep)
    assert len(vertices) <= keep
    assert all(any(np.array_equal(v, p) for p in points) for v in vertices)  # a subset: the kept hull is inside
    kept = Polytope(vertices)
    worst = max(coal_reference.shape_distance(Sphere(p, 0.0), kept) for p in points)
    assert worst <= inflation + 1e-9  # every point, hence the whole hull, within the grown kept hull
    assert worst >= inflation - 1e-6  # and the radius is no bigger than it needs to be


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans())
def test_hull_distances_of_rigidly_moved_bodies_match_coal(seed, box_obstacle):
    """Poses of one body share a triangulated hull (closest.hull_features); a deformed copy must not."""
    rng = np.random.default_rng(seed)
    body = _corners(rng.normal(size=(14, 3)) * [0.3, 0.15, 0.1])
    poses = []
    for _ in range(6):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))
        poses.append(body @ R.T + rng.uniform(-1, 1, 3))
    poses.append(body * [1.6, 1.0, 0.5] + rng.uniform(-1, 1, 3))  # not a rigid motion of the others
    if box_obstacle:
        obstacle = Box(rng.uniform(-1, 1, 3), rng.uniform(0.1, 0.8, 3), list(rng.uniform(0, 90, 3)))
    else:
        obstacle = Polytope(_corners(rng.normal(size=(9, 3)) * 0.3 + rng.uniform(-1, 1, 3)))
    vertices = np.stack(poses)
    robot = Primitives(vertices, np.ones(vertices.shape[:2], bool), np.zeros(len(poses)), ("polytope",) * len(poses))
    got = pairwise(robot, Primitives.from_shapes([obstacle]))[:, 0]
    for pose, value in zip(poses, got, strict=True):
        expected = coal_reference.shape_distance(Polytope(_corners(pose)), obstacle)
        if expected > 1e-9:
            assert value == pytest.approx(expected, abs=1e-7)
        else:  # overlapping: a lower bound on the signed distance, never above it
            assert value <= 1e-9


def test_a_hull_triangulation_is_not_shared_with_a_set_it_does_not_bound():
    """A cube with an apex over its top face, then the apex pushed inside: the first four vertices (the grouping
    hint) are equal, but the first hull's faces would leave a dent where the second one's top is flat."""
    from sephyr.shapes.closest import hull_features

    cube = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    peaked = np.vstack([cube, [[0.5, 0.5, 1.3]]])
    dented = np.vstack([cube, [[0.5, 0.5, 0.7]]])
    groups = hull_features(np.stack([peaked, dented, peaked + 2.0]))
    assert sorted(sorted(rows.tolist()) for rows, _ in groups) == [[0, 2], [1]]
    vertices = np.stack([peaked, dented])
    robot = Primitives(vertices, np.ones((2, 9), bool), np.zeros(2), ("polytope", "polytope"))
    above = Primitives.from_shapes([Sphere([0.5, 0.5, 1.5], 0.1)])
    np.testing.assert_allclose(pairwise(robot, above)[:, 0], [0.1, 0.4], atol=1e-12)


def _corners(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]


def test_closest_points_in_chunks_of_pairs_equal_one_call(monkeypatch):
    from sephyr.shapes import closest

    rng = np.random.default_rng(3)
    a = rng.normal(size=(40, 10, 3))
    b = rng.normal(size=(40, 8, 3)) * 0.3 + 3.0
    whole = closest.general_closest_points(a, b)
    monkeypatch.setattr(closest, "_MOST_CANDIDATES", 5000)
    for got, expected in zip(closest.general_closest_points(a, b), whole, strict=True):
        np.testing.assert_array_equal(got, expected)


def _first_least_candidate(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """One pair of 2D sets, one candidate at a time: each vertex of a against every segment between two vertices
    of b, then each vertex of b against a's (a of two vertices or more); the first of the least squared distances."""
    from itertools import combinations

    def segments(v):
        return list(combinations(range(v), 2)) or [(0, 0)]

    candidates = [(p, b[i], b[j], True) for p in a for i, j in segments(len(b))]
    if len(a) > 1:
        candidates += [(p, a[i], a[j], False) for p in b for i, j in segments(len(a))]
    best = None
    for p, s0, s1, of_a in candidates:
        e, rel = s1 - s0, p - s0
        t = min(max((rel[0] * e[0] + rel[1] * e[1]) / max(e[0] * e[0] + e[1] * e[1], 1e-300), 0.0), 1.0)
        diff = rel - t * e
        sq = diff[0] * diff[0] + diff[1] * diff[1]
        if best is None or sq < best[0]:
            best = (sq, (p, p - diff) if of_a else (p - diff, p))
    return best[1][0], best[1][1], math.sqrt(best[0])


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 4),
    st.integers(1, 6),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_closest_points_2d_pick_the_first_least_candidate(va, vb, seed, coarse):
    """The one pass over both families of candidates picks, with the same arithmetic, what a pass per candidate
    picks: the same points bit for bit, ties (coarse grids, repeated vertices) included."""
    from sephyr.shapes import closest

    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(5, va, 2)), rng.normal(size=(5, vb, 2)) + rng.normal(size=(5, 1, 2)) * 3.0
    if coarse:
        a, b = np.round(a, 0), np.round(b, 0)
        b[:, -1] = b[:, 0]
    pa, pb, dist = closest.closest_points(a, b)
    for k in range(5):
        expected = _first_least_candidate(a[k], b[k])
        np.testing.assert_array_equal(pa[k], expected[0])
        np.testing.assert_array_equal(pb[k], expected[1])
        assert dist[k] == expected[2]


@pytest.mark.parametrize("rows", [1, 3, 20, 200, 2000])
@pytest.mark.parametrize("k", [1, 2, 4, 8, 16])
def test_short_axis_reductions_equal_numpys_on_either_side_of_the_switch(rows, k):
    from sephyr.shapes.kernels import _amax, _amin, _any

    x = np.random.default_rng(rows * k).normal(size=(rows, k))
    x[0, 0] = np.nan if rows > 1 else x[0, 0]  # NaN propagates through both
    np.testing.assert_array_equal(_amin(x), x.min(axis=-1))
    np.testing.assert_array_equal(_amax(x), x.max(axis=-1))
    np.testing.assert_array_equal(_any(x > 1.0), (x > 1.0).any(axis=-1))
