"""Hyperplane backends against independent references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from sephyr.manager import PluginManager
from sephyr.plugins.hyperplanes.closest_points import ClosestPoints
from sephyr.plugins.hyperplanes.lssvm import LSSVM, lssvm_hyperplanes
from sephyr.plugins.hyperplanes.qp import QP_BACKENDS, QPSVM, installed_qp_backends
from sephyr.shapes import Box, Circle, Polygon, Primitives
from sephyr.shapes.closest import separating_direction
from sephyr.shapes.distance import pairwise
from svm_reference import cholesky_solve, lssvm_dense_reference, verify_svm_solution

coal_reference = pytest.importorskip("coal_reference")


def _pad(sets: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    vmax = max(len(s) for s in sets)
    out = np.zeros((len(sets), vmax, sets[0].shape[1]))
    mask = np.zeros((len(sets), vmax), bool)
    for i, s in enumerate(sets):
        out[i, : len(s)] = s
        out[i, len(s) :] = s[-1]
        mask[i, : len(s)] = True
    return out, mask


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([2, 3]), st.floats(1e-2, 1e5))
def test_batched_lssvm_equals_dense_eq6(seed, dim, tau):
    """One batched Schur-complement solve == Eq. 6 solved pair by pair with numpy.linalg.solve."""
    rng = np.random.default_rng(seed)
    pairs = 25
    robots = [rng.normal(size=(rng.integers(1, 3), dim)) for _ in range(pairs)]
    obstacles = [rng.normal(size=(rng.integers(1, 9), dim)) + 2.0 for _ in range(pairs)]
    rv, rm = _pad(robots)
    ov, om = _pad(obstacles)
    w, b = lssvm_hyperplanes(rv, rm, ov, om, tau)
    for i in range(pairs):
        w_ref, b_ref = lssvm_dense_reference(robots[i], obstacles[i], tau)
        scale = max(1.0, np.abs(w_ref).max(), abs(b_ref))
        np.testing.assert_allclose(w[i], w_ref, atol=1e-7 * scale, rtol=1e-6)
        assert b[i] == pytest.approx(b_ref, abs=1e-7 * scale, rel=1e-6)


def test_cholesky_solve_matches_numpy():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(50, 4, 4))
    M = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(4)
    r = rng.normal(size=(50, 4))
    np.testing.assert_allclose(cholesky_solve(M, r), np.linalg.solve(M, r[..., None])[..., 0], rtol=1e-10, atol=1e-12)


def test_lssvm_separates_penetrating_sets():
    """Overlapping sets still give a finite hyperplane (the point of Eq. 6)."""
    box = Box([0, 0], [1, 1]).vertices
    w, _ = lssvm_hyperplanes(np.array([[[0.2, 0.1]]]), np.ones((1, 1), bool), box[None], np.ones((1, 4), bool), 1000.0)
    assert np.all(np.isfinite(w)) and np.linalg.norm(w) > 0


# -- QP-SVM: every installed qpsolvers backend against the closed form ---------------------
def closest_point_normal(p: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Max-margin normal of a point vs a convex polygon: from the closest polygon point to p."""
    best, best_d = None, np.inf
    for i in range(len(polygon)):
        a, c = polygon[i], polygon[(i + 1) % len(polygon)]
        e = c - a
        t = np.clip((p - a) @ e / (e @ e), 0, 1)
        q = a + t * e
        if np.linalg.norm(p - q) < best_d:
            best, best_d = q, np.linalg.norm(p - q)
    n = p - best
    return n / np.linalg.norm(n)


QP_SOLVERS = installed_qp_backends()


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_qp_backend_matches_exact_max_margin(solver):
    rng = np.random.default_rng(42)
    backend = QPSVM(solver=solver)
    tol = QP_BACKENDS.get(solver).angle_tolerance_deg if solver in QP_BACKENDS else 1e-2
    polygons = [Box([0, 0], [0.6, 0.5]).vertices, Polygon([[0, 0], [1, 0.2], [0.6, 0.9], [-0.2, 0.6]]).vertices]
    cases = []
    for poly in polygons:
        for _ in range(15):
            ang = rng.uniform(0, 2 * np.pi)
            p = poly.mean(0) + rng.uniform(0.8, 2.5) * np.array([np.cos(ang), np.sin(ang)])
            cases.append((p, poly))
    rv = np.array([[c[0]] for c in cases])
    ov, om = _pad([c[1] for c in cases])
    batch = backend.solve(rv, np.ones((len(cases), 1), bool), ov, om)
    assert batch.ok.all(), batch.reasons
    for i, (p, poly) in enumerate(cases):
        w = batch.w[i]
        # hard margins hold: robot side >= 1, obstacle side <= -1
        assert w @ p + batch.b[i] >= 1 - 1e-6
        assert (poly @ w + batch.b[i]).max() <= -1 + 1e-6
        ref = closest_point_normal(p, poly)
        angle = np.degrees(np.arccos(np.clip(w @ ref / np.linalg.norm(w), -1, 1)))
        assert angle <= tol, f"{solver}: normal {angle:.2e} deg off the exact max-margin normal"


def test_qp_backends_agree_with_each_other():
    rng = np.random.default_rng(7)
    robot = rng.uniform(-3, 3, size=(40, 2, 2)) + np.array([3.0, 0])
    obstacle = np.broadcast_to(Polygon([[0, 0], [1, 0], [0.5, 1]]).vertices, (40, 3, 2))
    normals = {}
    for solver in QP_SOLVERS:
        batch = QPSVM(solver=solver).solve(robot, np.ones((40, 2), bool), obstacle, np.ones((40, 3), bool))
        keep = batch.ok
        w = np.where(keep[:, None], batch.w, 1.0)
        normals[solver] = (w / np.linalg.norm(w, axis=1, keepdims=True), keep)
    ref_name = QP_SOLVERS[0]
    ref, ref_ok = normals[ref_name]
    for solver, (w, ok) in normals.items():
        both = ok & ref_ok
        assert both.sum() >= 30
        cos = np.einsum("pd,pd->p", w[both], ref[both])
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.05, solver


def test_verification_rejects_a_wrong_answer():
    y = np.array([[2.0, 0.0], [0, 0], [0.5, 0.5], [0, 0.5]])
    labels = np.array([1, -1, -1, -1.0])
    G = -labels[:, None] * np.hstack([y, np.ones((4, 1))])
    h = -np.ones(4)
    P = np.diag([1.0, 1.0, 0.0])
    import warnings

    import qpsolvers

    warnings.simplefilter("ignore")
    sol = qpsolvers.solve_problem(
        qpsolvers.Problem(P, np.zeros(3), G, h), solver=QP_SOLVERS[0], **QP_BACKENDS.get(QP_SOLVERS[0]).settings
    )
    assert verify_svm_solution(P, G, h, sol.x, sol.z, 1e-6) == ""
    assert "margin" in verify_svm_solution(P, G, h, sol.x * 0.5, sol.z, 1e-6)  # infeasible margins
    assert verify_svm_solution(P, G, h, sol.x * 1.5, sol.z, 1e-6)  # feasible, not optimal
    assert "dual" in verify_svm_solution(P, G, h, sol.x, None, 1e-6)
    assert verify_svm_solution(P, G, h, None, None, 1e-6)


def test_qp_on_overlapping_sets_is_flagged_not_trusted():
    batch = QPSVM(solver=QP_SOLVERS[0]).solve(
        np.array([[[0.2, 0.2]]]), np.ones((1, 1), bool), Box([0, 0], [1, 1]).vertices[None], np.ones((1, 4), bool)
    )
    assert not batch.ok[0]


def test_unknown_qp_solver_is_a_config_error():
    from sephyr.errors import ConfigError

    with pytest.raises(ConfigError, match="proxqp"):
        QPSVM(solver="cplex-that-is-not-here")


def test_registry_has_both_backends():
    registry = PluginManager().registry("hyperplane")
    assert registry.get("lssvm") is LSSVM and registry.get("qp") is QPSVM
    assert LSSVM.allows_penetration and not QPSVM.allows_penetration


def test_offsets_touch_the_obstacle_support():
    """After normalisation the offset puts the plane on the obstacle's closest vertex."""
    from sephyr.engine import Filters, HyperplaneEngine
    from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase

    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    obstacles = Primitives.from_shapes([Box([2, 0], [1, 1]), Circle([0, 3], 0.5)])
    engine = HyperplaneEngine(
        robot, obstacles, 1, LSSVM(), QPSVM(solver=QP_SOLVERS[0]), AnalyticBroadPhase(), Filters.default()
    )
    engine.initialise(np.zeros((1, 1, 1, 2)))
    w, off = engine.w[0, 0], engine.offset[0, 0]
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0)
    assert (obstacles.vertices[0] @ w[0] + off[0]).max() == pytest.approx(0.0, abs=1e-12)
    # a circle obstacle: the plane is tangent to it
    assert obstacles.vertices[1, 0] @ w[1] + off[1] == pytest.approx(-0.5, abs=1e-12)
    # the robot at the origin satisfies its constraint w·p + offset >= D
    assert np.all(off - 0.2 >= 0)
    assert pairwise(robot.with_vertices(np.zeros((1, 1, 1, 2))), obstacles).min() > 0


def test_chunked_batches_equal_one_block(monkeypatch):
    from sephyr.plugins.hyperplanes import lssvm

    rng = np.random.default_rng(3)
    rv = rng.normal(size=(5000, 2, 3))
    ov = rng.normal(size=(5000, 8, 3)) + 3
    rm, om = np.ones((5000, 2), bool), np.ones((5000, 8), bool)
    w, b = lssvm.lssvm_hyperplanes(rv, rm, ov, om, 100.0)
    monkeypatch.setattr(lssvm, "CHUNK", 10**9)
    w1, b1 = lssvm.lssvm_hyperplanes(rv, rm, ov, om, 100.0)
    np.testing.assert_allclose(w, w1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, b1, rtol=1e-12, atol=1e-12)


# -- closest points: the exact max-margin normal without a QP -------------------------------
ACCURATE_QP = {"daqp", "osqp", "proxqp"}  # at sephyr's settings these reach the exact normal to ~2e-8 rad


def _separable_pairs(rng, dim: int, va: int, vb: int, n: int = 80):
    """Random vertex sets of ``va`` and ``vb`` points, the second shifted 1.5-4 units away (mostly separable)."""
    a = rng.normal(size=(n, va, dim)) * 0.5
    direction = rng.normal(size=(n, 1, dim))
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    b = rng.normal(size=(n, vb, dim)) * 0.5 + direction * rng.uniform(1.5, 4.0, size=(n, 1, 1))
    return a, np.ones((n, va), bool), b, np.ones((n, vb), bool)


def _margin(w, a, b):
    return np.einsum("pvd,pd->pv", a, w).min(axis=1) - np.einsum("pvd,pd->pv", b, w).max(axis=1)


LAYOUTS = [(2, 1, 4), (2, 2, 4), (2, 4, 5), (3, 1, 8), (3, 2, 8), (3, 8, 8)]  # point, segment, box/polygon cores


@pytest.mark.parametrize("solver", QP_SOLVERS)
@pytest.mark.parametrize("dim,va,vb", LAYOUTS, ids=lambda v: str(v))
def test_closest_points_is_the_qp_svm_normal(solver, dim, va, vb):
    """Same normal as every installed qpsolvers backend, and a margin no QP answer beats."""
    a, am, b, bm = _separable_pairs(np.random.default_rng(dim * 100 + va * 10 + vb), dim, va, vb)
    exact = ClosestPoints().solve(a, am, b, bm)
    qp = QPSVM(solver=solver).solve(a, am, b, bm)
    both = exact.ok & qp.ok
    assert both.sum() >= 0.9 * len(a)
    qw = qp.w / np.maximum(np.linalg.norm(qp.w, axis=1, keepdims=True), 1e-300)  # failed answers are zero
    angle = np.arccos(np.clip(np.einsum("pd,pd->p", exact.w, qw), -1.0, 1.0))[both]
    tolerance = (
        1e-6 if solver in ACCURATE_QP else np.radians(QP_BACKENDS.get(solver, QP_BACKENDS["piqp"]).angle_tolerance_deg)
    )
    assert angle.max() <= tolerance, f"{solver}: {angle.max():.2e} rad"
    # optimality without trusting any solver: the margin of the closest-point normal is the hull distance,
    # the largest any unit normal can have, so a QP answer is never wider
    _, _, dist, _ = separating_direction(a, am, b, bm)
    np.testing.assert_allclose(_margin(exact.w, a, b)[exact.ok], dist[exact.ok], atol=1e-12)
    assert (_margin(exact.w, a, b)[both] >= _margin(qw, a, b)[both] - 1e-12).all()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(LAYOUTS), st.floats(0.0, 3.0))
def test_closest_points_distance_is_coal_distance(seed, layout, shift):
    """The kernel's hull distance against Coal's GJK on the same hulls (zero radii); overlaps are not ok."""
    dim, va, vb = layout
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(1, va, dim))
    b = rng.normal(size=(1, vb, dim)) + shift * np.eye(dim)[0]
    cores = {1: "point", 2: "segment"}
    a_core, b_core = (
        cores.get(va, "polytope" if dim == 3 else "polygon"),
        cores.get(vb, "polytope" if dim == 3 else "polygon"),
    )
    ref = coal_reference.signed_distance(a[0], 0.0, a_core, b[0], 0.0, b_core)
    _, _, dist, ok = separating_direction(a, np.ones((1, va), bool), b, np.ones((1, vb), bool))
    if ref > 1e-6:
        assert ok[0]
        assert dist[0] == pytest.approx(ref, abs=1e-6)
    elif ref < -1e-6:
        assert not ok[0]


def test_closest_points_flags_touching_and_overlapping_pairs():
    box = Box([0.0, 0.0], [2.0, 2.0]).vertices
    robots = np.array([[[1.0, 0.3]], [[0.2, 0.1]], [[1.5, 0.0]]])  # on the edge, inside, clear
    batch = ClosestPoints().solve(robots, np.ones((3, 1), bool), np.broadcast_to(box, (3, 4, 2)), np.ones((3, 4), bool))
    assert batch.ok.tolist() == [False, False, True]
    assert len(batch.reasons) == 2 and "touch or overlap" in batch.reasons[0]
    np.testing.assert_allclose(batch.w[2], [1.0, 0.0])
    # a segment through a box whose end points are both outside: overlapping although no vertex is inside
    seg = np.array([[[-2.0, 0.2], [2.0, -0.1]]])
    assert not ClosestPoints().solve(seg, np.ones((1, 2), bool), box[None], np.ones((1, 4), bool)).ok[0]


def test_closest_points_ignores_padding_vertices():
    triangle = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    padded = np.vstack([triangle, triangle[-1:], triangle[-1:]])  # rows past the real ones repeat the last
    robot = np.array([[[2.0, 2.0]]])
    one = ClosestPoints().solve(robot, np.ones((1, 1), bool), triangle[None], np.ones((1, 3), bool))
    two = ClosestPoints().solve(
        robot, np.ones((1, 1), bool), padded[None], np.array([[True, True, True, False, False]])
    )
    np.testing.assert_array_equal(one.w, two.w)
    np.testing.assert_allclose(one.w[0], np.array([1.0, 1.0]) / np.sqrt(2))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1, 2]))
@example(seed=3646270, va=2)  # daqp's plane 1.1e-5 rad off for a pair 4.2 m apart (proxqp, quadprog: 1e-7)
def test_box_fast_path_equals_the_general_kernel(seed, va):
    """3D points/segments against rotated boxes: the box-frame minimiser == the all-features kernel == daqp."""
    from sephyr.shapes import closest

    rng = np.random.default_rng(seed)
    n = 12
    boxes = np.array(
        [Box(rng.uniform(-1, 1, 3), rng.uniform(0.1, 1.0, 3), rng.uniform(-180, 180, 3)).vertices for _ in range(n)]
    )
    robots = rng.normal(size=(n, va, 3)) * 0.3 + rng.normal(size=(n, 1, 3)) * 2.5
    fast = closest.closest_points(robots, boxes)
    general = closest.general_closest_points(robots, boxes)
    assert closest._boxes(boxes)[3].all()
    apart = fast[2] > 1e-6  # the box-frame minimiser is exact inside too: 0 where they overlap
    np.testing.assert_allclose(fast[2][apart], general[2][apart], atol=1e-10)
    np.testing.assert_allclose(fast[0][apart] - fast[1][apart], general[0][apart] - general[1][apart], atol=1e-9)
    w, _, _, ok = separating_direction(robots, np.ones((n, va), bool), boxes, np.ones((n, 8), bool))
    assert not ok[~apart].any()  # overlapping pairs are never trusted
    if "daqp" in QP_SOLVERS:
        qp = QPSVM(solver="daqp").solve(robots, np.ones((n, va), bool), boxes, np.ones((n, 8), bool))
        both = ok & qp.ok & (general[2] > 0.05)
        qw = qp.w[both] / np.linalg.norm(qp.w[both], axis=1, keepdims=True)
        # the QP's own accuracy bounds the agreement: daqp's active-set answer drifts by ~1e-5 rad on far pairs
        assert np.arccos(np.clip(np.einsum("pd,pd->p", w[both], qw), -1, 1)).max(initial=0.0) <= 1e-4


def test_a_parallelepiped_is_not_taken_for_a_box():
    from sephyr.shapes import closest

    box = Box([0, 0, 0], [1.0, 1.0, 1.0]).vertices
    sheared = box + np.outer(box[:, 2], [0.3, 0.0, 0.0])  # eight corners in Box's order, axes not orthogonal
    assert closest._boxes(np.stack([box, sheared]))[3].tolist() == [True, False]
    robot = np.array([[[2.0, 0.2, 0.1]], [[2.0, 0.2, 0.1]]])
    fast = closest.closest_points(robot, np.stack([box, sheared]))
    general = closest.general_closest_points(robot, np.stack([box, sheared]))
    np.testing.assert_allclose(fast[2], general[2], atol=1e-12)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_the_qp_svm_normal_does_not_depend_on_the_scene_scale(solver):
    """The QP is solved on centred, unit-size data: micrometre and kilometre scenes get the metre scene's normal."""
    rng = np.random.default_rng(3)
    robot = rng.uniform(-3, 3, size=(20, 1, 2)) + np.array([4.0, 0.0])
    obstacle = np.broadcast_to(Polygon([[0, 0], [1, 0], [0.5, 1]]).vertices, (20, 3, 2))
    masks = np.ones((20, 1), bool), np.ones((20, 3), bool)
    normals = {}
    for scale in (1e-6, 1.0, 1e3):
        batch = QPSVM(solver=solver).solve(robot * scale, masks[0], obstacle * scale, masks[1])
        assert batch.ok.all(), (scale, batch.reasons[:1])
        normals[scale] = batch.w / np.linalg.norm(batch.w, axis=1, keepdims=True)
    for scale in (1e-6, 1e3):
        cos = np.clip((normals[scale] * normals[1.0]).sum(axis=1), -1.0, 1.0)
        assert np.degrees(np.arccos(cos)).max() < 1e-3, scale


@pytest.mark.parametrize("robot_vertices", [[[3.0, 0.7]], [[2.6, -0.4], [3.0, 0.7]]])  # the first vertex binds
def test_the_first_order_term_of_a_max_margin_plane_vanishes(robot_vertices):
    """Issue 10's "first-order hyperplanes": the constraint w(p)·p + b(p) − D of the max-margin plane (offset at
    the obstacle's support, as the engine stores it) has the gradient w(p₀) at its binding vertex — the
    sensitivity of w and b adds nothing to first order (envelope theorem: the margin is the distance)."""
    box = Box([0.0, 0.0], [1.0, 1.0], 20.0).vertices
    backend = ClosestPoints()

    def binding_constraint(p: np.ndarray) -> tuple[float, np.ndarray]:
        vertices = np.array(robot_vertices, float)
        vertices[0] = p
        batch = backend.solve(vertices[None], np.ones((1, len(vertices)), bool), box[None], np.ones((1, 4), bool))
        w = batch.w[0] / np.linalg.norm(batch.w[0])
        offset = -(box @ w).max()
        return float(min(vertices @ w + offset)), w

    p0 = np.array(robot_vertices[0], float)
    _, w0 = binding_constraint(p0)
    h = 1e-6
    gradient = np.array(
        [(binding_constraint(p0 + h * e)[0] - binding_constraint(p0 - h * e)[0]) / (2 * h) for e in np.eye(2)]
    )
    np.testing.assert_allclose(gradient, w0, atol=1e-6)


@pytest.mark.parametrize("tau", ["0.0", "1e13", "1e300"])
def test_a_tau_out_of_range_names_its_key(tau):
    """Beyond 1e12 the LS-SVM planes no longer change (3e-12 from 1e12 to 1e300, 50 random pairs) and the fuzzer's τ
    overflowed the solve: a config error naming the key, not a run of non-finite planes."""
    import sephyr
    from conftest import ROOT
    from sephyr.errors import ConfigError

    with pytest.raises(ConfigError, match=r"hyperplanes\.in_collision\.tau.*accepted: a number > 0 and <= 1e\+12"):
        sephyr.load_config(ROOT / "examples" / "holonomic.toml", [f"hyperplanes.in_collision.tau={tau}"])
