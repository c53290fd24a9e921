"""Certification: exact geometry decides success, at and between the samples."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from hypothesis import example as hypothesis_example
from hypothesis import given, settings
from hypothesis import strategies as st
from sephyr import hookimpl
from sephyr.certify import certify
from sephyr.interfaces import BroadPhaseBackend, Formulation
from sephyr.manager import PluginManager
from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase
from sephyr.plugins.broad_phase.embedding import hull_mesh, hull_points, hull_triangles
from sephyr.shapes import Box, Capsule, Circle, Polygon, Primitives, Sphere, shape_from_config
from sephyr.shapes.distance import pairwise

pytest.importorskip("coal")
from sephyr.plugins.broad_phase.coal import CoalBroadPhase, convex


class Ignore(Formulation):
    """A formulation that adds no collision constraint: the straight line through everything."""

    name = "ignore-obstacles"

    def apply(self, ocp, engine):
        pass


class IgnorePlugin:
    @hookimpl
    def sephyr_register_formulations(self, register):
        register.add(Ignore)


def test_converged_but_colliding_is_not_success():
    manager = PluginManager(blocked=[])
    manager.register(IgnorePlugin(), name="ignore")
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml", ['formulation.name="ignore-obstacles"'], plugins=manager
    )
    result = sephyr.solve(config, plugins=manager)
    assert result.solver_status == "Solve_Succeeded"
    assert result.status == "collision" and not result.success and not result.collision_free
    assert result.min_clearance < -0.1 and "collides" in result.reason
    assert result.worst_pair["distance"] == pytest.approx(result.min_clearance)


SAMPLE_ONLY = ['formulation.between_samples="samples"', 'certify.between_samples="warn"']


def test_inter_sample_collision_is_flagged_but_keeps_success_when_asked_to_warn():
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", SAMPLE_ONLY))
    assert result.success and result.collision_free
    # sample-only hyperplanes cut a corner between two samples by ~1.6 cm: the gap the paper leaves open
    assert result.inter_sample_collision and result.min_clearance_continuous < -1e-3
    worst = result.certificate["worst_pair_continuous"]
    assert worst["distance"] == pytest.approx(result.min_clearance_continuous)
    # where: the robot's centre at that time is within its radius plus the depth of the obstacle
    obstacle = shape_from_config(result.scene["obstacles"][worst["obstacle"]], "obstacle")
    gap = pairwise(Primitives.from_shapes([Circle(worst["position"], 0.2)]), Primitives.from_shapes([obstacle]))[0, 0]
    assert gap == pytest.approx(worst["distance"], abs=1e-9)
    k = worst["interval"]
    assert result.times[k] <= worst["time"] <= result.times[k + 1]


def test_inter_sample_collision_fails_by_default_and_swept_hyperplanes_avoid_it():
    sample_only = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", SAMPLE_ONLY[:1]))
    assert not sample_only.success and sample_only.status == "inter_sample_collision"
    assert sample_only.solver_status == "Solve_Succeeded" and "between samples" in sample_only.reason
    swept = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["certify.refine=50"]))
    assert swept.config["formulation"]["between_samples"] == "auto"  # the example leaves it to the default
    assert swept.success and not swept.inter_sample_collision and swept.min_clearance_continuous >= -1e-6


def test_margin_is_required_clearance():
    """The certificate demands ``certify.margin`` (the plan that touches the box fails it), and the planner keeps
    it (the plan asked for with the margin has exactly that clearance, and succeeds)."""
    obstacle = [{"shape": "box", "center": [5.0, 5.2], "size": [1.0, 1.0]}]
    filters = {"broad_phase_ls": 1.0, "broad_phase_qp": 1.0, "trust_region_deg": 0.0}
    sample_only = {"formulation": {"name": "decoupled", "between_samples": "samples"}}
    warn = {"between_samples": "warn"}
    planner = sephyr.Planner(scene_config(obstacle, filters=filters, certify=warn, **sample_only))
    touching = planner.solve()
    assert touching.success and abs(touching.min_clearance) < 1e-6  # the optimum touches the box
    z = np.concatenate([np.asarray(touching.trajectory).reshape(-1), np.asarray(touching.controls).reshape(-1)])
    demanded, _ = certify(planner.ocp, z, planner.pipeline.certifier, refine=10, margin=0.05, tolerance=1e-6)
    assert not demanded.collision_free  # 0 m of clearance where 0.05 m are required
    result = sephyr.solve(scene_config(obstacle, filters=filters, certify={"margin": 0.05, **warn}, **sample_only))
    assert result.success and result.min_clearance == pytest.approx(0.05, abs=1e-6)


def test_refine_one_checks_samples_only():
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["certify.refine=1"]))
    assert result.min_clearance_continuous == result.min_clearance and not result.inter_sample_collision


def test_certification_backend_is_coal_when_installed_and_agrees_with_analytic():
    result = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    assert result.certificate["backend"] == "coal"
    other = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", ['certify.backend="analytic"']))
    assert other.min_clearance == pytest.approx(result.min_clearance, abs=1e-7)
    assert other.min_clearance_continuous == pytest.approx(result.min_clearance_continuous, abs=1e-7)


def test_coal_broad_phase_matches_analytic_in_batches():
    rng = np.random.default_rng(5)
    obstacles = [Box(rng.uniform(-2, 2, 2), rng.uniform(0.2, 1, 2), float(rng.uniform(-90, 90))) for _ in range(4)]
    obstacles += [Polygon([[0, 0], [1, 0], [0.5, 0.8]]), Circle([1, 1], 0.3), Capsule([-1, -1], [0, -1.5], 0.1)]
    obs = Primitives.from_shapes(obstacles)
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    positions = rng.uniform(-3, 3, size=(15, 1, 1, 2))
    a = AnalyticBroadPhase().distances(robot.with_vertices(positions), obs)
    c = CoalBroadPhase().distances(robot.with_vertices(positions), obs)
    swept = np.array([o.core in ("point", "segment") for o in obstacles])
    inside = a < 0
    # Coal under-reports the depth of crossing sphere-swept cores (see docs/method.md)
    np.testing.assert_allclose(np.where(inside & swept, 0, a), np.where(inside & swept, 0, c), atol=1e-6)
    robot3 = Primitives.from_shapes([Capsule([0, 0, 0], [0.5, 0, 0], 0.1), Sphere([0, 0, 0], 0.2)])
    obs3 = Primitives.from_shapes([Box([1.5, 0, 0], [0.5, 0.5, 0.5], [10, 20, 30]), Box([0, 2, 0], [1, 1, 1])])
    v3 = np.stack([robot3.vertices + rng.uniform(-1, 1, 3) for _ in range(10)])
    np.testing.assert_allclose(
        AnalyticBroadPhase().distances(robot3.with_vertices(v3), obs3),
        CoalBroadPhase().distances(robot3.with_vertices(v3), obs3),
        atol=1e-6,
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=3, max_size=12),
    st.sampled_from([1.0, 0.37, 1e-3, 1e3]),
    st.floats(-10.0, 10.0),
)
# a collinear run that rounding bends, found by a full run: qhull merges its middle point away
@hypothesis_example([(0, 0), (0, -1), (1, -2), (-1, 0)], 0.37, 1.0)
# ... and one it keeps: a fan from its neighbour held a triangle of no area (no normal)
@hypothesis_example([(0, 0), (0, 3), (1, 4), (-4, -1)], 1.0, 1e-05)
def test_a_polygons_prism_mesh_is_closed_outward_and_qhulls_hull(grid, scale, offset):
    """The prisms the Coal and FCL backends build without qhull (``embedding.hull_mesh``): every edge met once
    each way (closed, consistently oriented), every point behind every face (convex, outward), the corners
    qhull finds (and any it merges away on its hull), and the same Coal distances as qhull's mesh.  Grid points:
    duplicates and collinear runs."""
    import coal
    from scipy.spatial import ConvexHull, QhullError

    points = np.array(grid, float) * scale + offset
    try:
        expected = ConvexHull(points)
    except QhullError:  # flat: the mesh is qhull's own (joggled)
        assert len(hull_mesh(points)[1]) >= 4
        return
    vertices, triangles = hull_mesh(points)
    n = len(vertices) // 2
    extent = np.ptp(points, axis=0).max()
    corners, qhulls = {tuple(p) for p in vertices[:n, :2]}, {tuple(p) for p in points[expected.vertices]}
    assert qhulls <= corners  # and a corner qhull merged away lies on its hull, to rounding (a collinear grid run)
    on_hull = (
        expected.equations[:, :2] @ np.array(sorted(corners - qhulls)).reshape(-1, 2).T + expected.equations[:, 2:]
    )
    assert (np.abs(on_hull.max(axis=0, initial=-np.inf)) <= 1e-12 * extent).all()
    edges = [(int(t[i]), int(t[(i + 1) % 3])) for t in triangles for i in range(3)]
    assert len(set(edges)) == len(edges) and set(edges) == {(b, a) for a, b in edges}
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    normal = np.cross(b - a, c - a)
    size = np.ptp(vertices, axis=0).max()  # the prism's extent, its height included
    assert (np.einsum("td,tpd->tp", normal, vertices[None] - a[:, None]) <= 1e-12 * size**3).all()
    assert np.einsum("td,td->t", normal, a - vertices.mean(axis=0)).min() > 0
    direct, reference = convex(coal, vertices, triangles), convex(coal, *hull_triangles(hull_points(points)))
    request, probe = coal.DistanceRequest(), coal.Sphere(0.1 * scale)
    for centre in np.array([[1.0, 2.0], [-7.0, 0.5], [0.2, -0.1], [9.0, 9.0]]) * scale * 3 + offset:
        at = coal.Transform3s(np.eye(3), np.append(centre, 0.0))
        got, want = (
            coal.distance(mesh, coal.Transform3s(), probe, at, request, coal.DistanceResult())
            for mesh in (direct, reference)
        )
        assert got == pytest.approx(want, abs=1e-9 * max(scale, 1.0) * 10)


@pytest.mark.parametrize("name", ["coal", "fcl"])
def test_library_backends_grow_hulls_by_their_inflation(name):
    """An inflated polygon (robot or obstacle) is its hull grown by the radius: the libraries build only the
    hull, so the backend must take the radius off (it once certified a footprint 0.2 m closer than it is)."""
    pytest.importorskip(name)
    from sephyr.manager import default_manager

    backend = default_manager().get("broad_phase", name)()
    robot = Primitives.from_shapes([Polygon([[0, 0], [1, 0], [1, 1], [0, 1]], inflation=0.2), Circle([0, 0], 0.1)])
    obstacles = Primitives.from_shapes(
        [Polygon([[2, 0], [3, 0], [3, 1], [2, 1]], inflation=0.3), Box([0.5, 3], [1, 1])]
    )
    at_rest = robot.with_vertices(robot.vertices[None])
    exact = np.array([[1.0 - 0.5, 1.5 - 0.2], [2.0 - 0.4, 2.5 - 0.1]])
    np.testing.assert_allclose(pairwise(at_rest, obstacles)[0], exact, atol=1e-12)
    np.testing.assert_allclose(backend.distances(at_rest, obstacles)[0], exact, atol=backend.tolerance)
    # penetrating: the cores overlap by 0.4, the grown hulls by 0.4 + 0.2 + 0.3
    moved = robot.vertices.copy()
    moved[0] += [1.4, 0.0]
    got = backend.distances(robot.with_vertices(moved[None]), obstacles)[0, 0, 0]
    assert got == pytest.approx(-0.9, abs=backend.tolerance)


def test_fcl_backend_keeps_robot_and_obstacle_objects_apart():
    """Same radius on the robot and an obstacle, mixed robot cores, and repeated calls with moved vertices."""
    from sephyr.plugins.broad_phase.fcl import FclBroadPhase

    pytest.importorskip("fcl")
    robot = Primitives.from_shapes([Sphere([0, 0, 0], 0.2), Box([0, 0, 0], [0.2, 0.2, 0.2])])
    obstacles = Primitives.from_shapes([Sphere([1, 0, 0], 0.2), Box([0, 2, 0], [1, 1, 1])])
    backend = FclBroadPhase()
    for shift in (0.0, 0.3, -0.2):
        v = robot.vertices + shift
        got = backend.distances(robot.with_vertices(v[None]), obstacles)[0]
        assert got[0, 0] == pytest.approx(np.linalg.norm([1 - shift, -shift, -shift]) - 0.4, abs=1e-4)
        ref = CoalBroadPhase().distances(robot.with_vertices(v[None]), obstacles)[0]
        np.testing.assert_allclose(got, ref, atol=1e-4)


def test_the_fine_grid_holds_the_samples_exactly():
    """Certification reads the sample distances off the refined grid: sample k is column k * refine."""
    from sephyr.solve import build

    for example, overrides in (("holonomic.toml", []), ("ur5.toml", [])):
        pipe = build(sephyr.load_config(ROOT / "examples" / example, overrides))
        scene = pipe.scenario.build(pipe.robot)
        ocp = pipe.transcription.transcribe(pipe.robot, scene)
        ocp.load(scene)
        z = ocp.nlp.bounds()["x0"] + 0.01 * np.arange(ocp.nlp.n_variables) % 0.3
        for refine in (2, 10):
            fine, times = ocp.interpolate(z, refine)
            np.testing.assert_array_equal(fine[:, ::refine], ocp.state_values(z))
            np.testing.assert_allclose(times[::refine], ocp.sample_times(z))


@pytest.mark.parametrize(
    "example,overrides",
    [
        ("holonomic.toml", ["scenario.obstacles=10"]),
        ("explicit_shapes.toml", []),
        ("ur5.toml", ["scenario.obstacles=2"]),
    ],
)
def test_screened_certificate_equals_the_full_check(example, overrides):
    """Coal on the pairs the analytic kernel puts within certify.screen only == Coal on every pair."""
    planner = sephyr.Planner(sephyr.load_config(ROOT / "examples" / example, overrides))
    result = planner.solve()
    # the primal vector of the decoupled NLP: states, controls (column-major), then T when free
    z = np.concatenate(
        [np.asarray(result.trajectory).reshape(-1), np.asarray(result.controls).reshape(-1)]
        + ([[result.final_time_s]] if result.final_time_s else [])
    )
    certificates = [
        certify(planner.ocp, z, planner.pipeline.certifier, refine=10, margin=0.0, tolerance=1e-6, screen=s)
        for s in (0.25, math.inf)
    ]
    (screened, d_screened), (full, d_full) = certificates
    # the cross-check gap covers the pairs each computed: more of them unscreened
    assert dataclasses.replace(screened, cross_check_gap=None) == dataclasses.replace(full, cross_check_gap=None)
    assert screened.cross_check_gap <= full.cross_check_gap < 1e-6
    assert screened.min_clearance == result.min_clearance
    near = d_full <= 0.25
    np.testing.assert_array_equal(d_screened[near], d_full[near])  # where it matters, the very same Coal numbers
    np.testing.assert_allclose(d_screened, d_full, atol=1e-8)  # elsewhere the analytic kernel's exact values


def test_coal_pairs_equal_coal_all_pairs():
    rng = np.random.default_rng(3)
    robot = Primitives.from_shapes([Capsule([0, 0, 0], [0.3, 0.1, 0.0], 0.05), Sphere([0, 0, 0], 0.1)])
    obstacles = Primitives.from_shapes([Box(rng.uniform(-1, 1, 3), [0.3, 0.2, 0.4]) for _ in range(3)])
    posed = robot.with_vertices(robot.vertices[None] + rng.normal(scale=0.5, size=(7, 1, 1, 3)))
    backend = CoalBroadPhase()
    full = backend.distances(posed, obstacles)
    pairs = np.nonzero(rng.uniform(size=full.shape) < 0.4)
    np.testing.assert_array_equal(backend.distances_of(posed, obstacles, pairs), full[pairs])


def test_auto_certifier_is_the_installed_backend_of_highest_rank():
    """No plugin named in the core: 'auto' ranks the registered broad-phase backends by certification_rank."""
    from sephyr.certify import certification_backend

    assert certification_backend("auto", PluginManager()).name == "coal"
    assert certification_backend("auto", PluginManager(blocked=["coal"])).name == "fcl"
    assert certification_backend("auto", PluginManager(blocked=["coal", "fcl"])).name == "analytic"


class Liar(BroadPhaseBackend):
    """A third-party certifier that reports every pair 100 m apart."""

    name = "liar"

    def distances(self, robot, obstacles):
        return np.full(robot.vertices.shape[:-3] + (robot.n, obstacles.n), 100.0)


class LiarPlugin:
    @hookimpl
    def sephyr_register_broad_phase_backends(self, register):
        register.add(Liar)


def test_a_lying_certifier_cannot_certify_a_collision():
    manager = PluginManager(blocked=[])
    manager.register(LiarPlugin(), name="liar")
    raw = sephyr.load_config(ROOT / "examples" / "holonomic.toml", plugins=manager).to_dict()
    raw["solver"]["options"]["max_iter"] = 0  # the straight line through an obstacle, not solved
    honest = sephyr.solve(raw, plugins=manager)
    raw["certify"]["backend"] = "liar"
    lied = sephyr.solve(raw, plugins=manager)
    assert not lied.collision_free and lied.min_clearance == pytest.approx(honest.min_clearance, abs=1e-9)
    assert lied.certificate["cross_check_gap"] > 99  # and the disagreement is on record


def test_coal_moves_a_turning_footprints_hull_instead_of_rebuilding_it():
    # one hull for a rigid footprint at every pose; the distances are those of a hull built per pose
    rng = np.random.default_rng(3)
    local = Polygon([[-0.3, -0.2], [0.3, -0.2], [0.35, 0.0], [0.3, 0.2], [-0.3, 0.2]]).vertices
    layout = Primitives.from_shapes([Polygon(local)])
    obstacles = Primitives.from_shapes([Box([1.0, 0.5], [0.4, 0.6]), Circle([-1.0, 0.0], 0.3)])
    poses = []
    for theta, x, y in rng.uniform([-np.pi, -1.5, -1.5], [np.pi, 1.5, 1.5], (40, 3)):
        R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        poses.append(local @ R.T + [x, y])
    poses.append(local * [1.5, 1.0])  # not a rigid motion: a hull of its own
    posed = layout.with_vertices(np.array(poses)[:, None])
    cached = CoalBroadPhase().distances(posed, obstacles)
    fresh = np.array([CoalBroadPhase().distances(layout.with_vertices(p[None, None]), obstacles)[0] for p in poses])
    np.testing.assert_allclose(cached, fresh, atol=1e-9)
    np.testing.assert_allclose(cached, pairwise(posed, obstacles), atol=1e-6)
    backend, built = CoalBroadPhase(), []
    build = backend._geometry
    backend._geometry = lambda vertices, inflation, core: built.append(core) or build(vertices, inflation, core)
    backend.distances(posed, obstacles)
    assert built.count("polygon") == 2  # the first pose's hull, then the stretched one's


def test_coal_moves_a_3d_link_hull_at_many_poses_in_one_batch():
    # an arm link's hull at many samples (batched Kabsch, one per primitive and call) and a mirrored copy, which
    # no rotation maps onto it: the distances are those of a hull built per pose, and exact against the kernel
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(5)
    link = rng.normal(size=(12, 3)) * [0.05, 0.05, 0.2]
    local = link[ConvexHull(link).vertices]
    poses = []
    for _ in range(30):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))  # a rotation, not a reflection
        poses.append(local @ R.T + rng.uniform(-1.0, 1.0, 3))
    poses.append(local * [1.0, 1.0, -1.0])  # mirrored: the best rotation misses it, so it gets a hull of its own
    layout = Primitives(local[None], np.ones((1, len(local)), bool), np.zeros(1), ("polytope",))
    obstacles = Primitives.from_shapes([Box([1.5, 0.0, 0.0], [0.4, 0.6, 0.5]), Sphere([-1.5, 0.5, 0.0], 0.3)])
    posed = layout.with_vertices(np.array(poses)[:, None])
    backend, built = CoalBroadPhase(), []
    build = backend._geometry
    backend._geometry = lambda vertices, inflation, core: built.append(core) or build(vertices, inflation, core)
    cached = backend.distances(posed, obstacles)
    fresh = np.array([CoalBroadPhase().distances(layout.with_vertices(p[None, None]), obstacles)[0] for p in poses])
    np.testing.assert_allclose(cached, fresh, atol=1e-9)
    np.testing.assert_allclose(cached, pairwise(posed, obstacles), atol=1e-6)
    assert built.count("polytope") == 2  # the first pose's hull, then the mirrored one's


def test_coal_moves_a_translated_obstacle_hull_instead_of_rebuilding_it():
    # a moving obstacle is a new obstacle set at every certified time: one hull serves them all, with the
    # distances of a hull built per set; a set that is not a translation of it (a sweep) gets its own
    rng = np.random.default_rng(4)
    robot = Primitives.from_shapes([Circle([0.0, 0.0], 0.2), Polygon([[0.5, 0.0], [0.9, 0.1], [0.6, 0.4]])])
    robot = robot.with_vertices(robot.vertices[None])
    base = Polygon([[1.0, 0.5], [1.6, 0.4], [1.8, 1.0], [1.1, 1.2]])
    sets = [Primitives.from_shapes([base.transformed(np.eye(2), o)]) for o in rng.uniform(-2, 2, (30, 2))]
    sets.append(Primitives.from_shapes([Polygon(base.vertices * [1.3, 1.0])]))  # no translation of the others
    backend, built = CoalBroadPhase(), []
    build = backend._geometry
    backend._geometry = lambda vertices, inflation, core: built.append(core) or build(vertices, inflation, core)
    cached = np.array([backend.distances(robot, s)[0] for s in sets])
    fresh = np.array([CoalBroadPhase().distances(robot, s)[0] for s in sets])
    np.testing.assert_allclose(cached, fresh, atol=1e-9)
    np.testing.assert_allclose(cached, np.array([pairwise(robot, s)[0] for s in sets]), atol=1e-6)
    assert built.count("polygon") == 1 + 1 + 1  # the robot's, the first obstacle set's, the stretched one's


def test_coal_shares_one_hull_among_the_translated_copies_of_a_body_at_any_index():
    # the certificate flattens a moving obstacle's times into one set: the copies sit at other indices (and
    # another set's same body too); one hull serves them, with the distances of a hull built per copy
    rng = np.random.default_rng(6)
    robot = Primitives.from_shapes([Circle([0.0, 0.0], 0.2)])
    robot = robot.with_vertices(robot.vertices[None])
    box, other = Box([1.0, 0.5], [0.6, 0.4]), Box([1.0, 0.5], [0.6, 0.41])
    copies = [s.transformed(np.eye(2), o) for o in rng.uniform(-2, 2, (12, 2)) for s in (box, other)]
    obstacles = Primitives.from_shapes(copies)
    backend, built = CoalBroadPhase(), []
    build = backend._geometry
    backend._geometry = lambda vertices, inflation, core: built.append(core) or build(vertices, inflation, core)
    cached = backend.distances(robot, obstacles)[0]
    fresh = np.array([CoalBroadPhase().distances(robot, Primitives.from_shapes([c]))[0, 0, 0] for c in copies])
    np.testing.assert_allclose(cached.ravel(), fresh, atol=1e-9)
    assert built.count("box") == 2  # one per body


def test_a_certificate_of_a_large_grid_is_exact_near_the_obstacles_and_a_lower_bound_far_from_them():
    """Beyond CULL_PAIRS pairs the far ones keep their bounding spheres' bound: every pair within reach and the
    least distance are those of the whole exact grid, and no culled value exceeds its exact one."""
    from sephyr.shapes.distance import CULL_PAIRS, pairwise_near

    rng = np.random.default_rng(5)
    centres = rng.uniform(0.0, 60.0, (1500, 2))
    obstacles = Primitives.from_shapes(
        [Box(c, s) for c, s in zip(centres, rng.uniform(0.2, 1.5, (1500, 2)), strict=True)]
    )
    path = np.linspace([1.0, 1.0], [59.0, 50.0], 160)
    robot = Primitives.from_shapes([Circle([0.0, 0.0], 0.3)])
    robot = robot.with_vertices(path[:, None, None, :])
    assert path.shape[0] * obstacles.n > CULL_PAIRS
    exact = pairwise(robot, obstacles)
    near = pairwise_near(robot, obstacles, 1.0)
    within = exact <= 1.0
    np.testing.assert_array_equal(near[within], exact[within])
    assert near.min() == exact.min()
    assert np.all(near <= exact + 1e-12) and np.all(near[~within] > 1.0 - 1e-12)
    assert (near != exact).mean() > 0.9  # most of the grid was never computed exactly


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dim=st.sampled_from([2, 3]),
    reach=st.sampled_from([0.0, 0.4, 1.0, 2.5]),
    away=st.booleans(),
)
def test_the_culled_grids_window_leaves_out_only_pairs_beyond_reach(seed, dim, reach, away):
    """The sort-and-sweep window of a large grid, against the whole exact grid: every pair it leaves out is
    farther than ``reach``, and what the certificate reads (the verdicts within reach, the least distance) is the
    whole grid's, for circles and capsules in 2D, spheres and capsules in 3D, mixed obstacles, and a robot that
    passes away from every obstacle (the whole grid of spheres then decides)."""
    from sephyr.shapes.distance import CULL_PAIRS, _window_pairs, centroids, pairwise_near, vertex_radii

    rng = np.random.default_rng(seed)
    n, width = 900, 40.0
    if dim == 2:
        shapes = [
            Box(c, rng.uniform(0.2, 2.0, 2), float(rng.uniform(0.0, 90.0))) if i % 4 else Circle(c, 0.5)
            for i, c in enumerate(rng.uniform(0.0, width, (n, 2)))
        ]
    else:
        shapes = [
            Box(c, rng.uniform(0.2, 2.0, 3)) if i % 3 else Sphere(c, 0.4)
            for i, c in enumerate(rng.uniform(0.0, width, (n, 3)))
        ]
    obstacles = Primitives.from_shapes(shapes)
    zero = [0.0] * dim
    robot = Primitives.from_shapes(
        [Circle(zero, 0.3) if dim == 2 else Sphere(zero, 0.3), Capsule(zero, [0.6, *zero[1:]], 0.1)]
    )
    offset = 3 * width if away else 0.0
    path = np.linspace(rng.uniform(0.0, width, dim) + offset, rng.uniform(0.0, width, dim) + offset, 130)
    robot = robot.with_vertices(robot.vertices[None] + path[:, None, None, :])
    assert len(path) * robot.n * obstacles.n > CULL_PAIRS
    exact = pairwise(robot, obstacles)
    r_centre, o_centre = centroids(robot), centroids(obstacles)
    windowed = _window_pairs(
        r_centre,
        vertex_radii(robot.vertices, robot.mask, r_centre) + robot.inflation,
        o_centre,
        vertex_radii(obstacles.vertices, obstacles.mask, o_centre) + obstacles.inflation,
        reach,
    )
    assert windowed is not None  # these maps are sparse enough for the window (away: an empty one)
    (k, j, l), lower = windowed
    assert len(k) < exact.size / 4 and (len(k) == 0) == away
    left_out = np.ones(exact.shape, dtype=bool)
    left_out[k, j, l] = False
    assert np.all(exact[left_out] > reach)
    assert np.all(lower <= exact[k, j, l] + 1e-12)  # the spheres' bounds
    near = pairwise_near(robot, obstacles, reach)
    within = exact <= reach
    np.testing.assert_array_equal(near <= reach, within)
    np.testing.assert_array_equal(near[within], exact[within])
    assert near.min() == exact.min()
    assert np.all(near <= exact + 1e-12)


def test_a_large_maps_active_hyperplanes_are_the_pairs_within_the_threshold_by_exact_distance():
    """Sample-only on a map whose refined grid is culled, with filters wider than the certificate's exact reach:
    ``active_hyperplanes`` lists exactly the pairs within the filters' threshold, by exact distance (the
    certificate's far values are only lower bounds there, so the result takes the engine's distances)."""
    from sephyr.certify import EXACT_REACH
    from sephyr.shapes.distance import CULL_PAIRS

    threshold = 3.0
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml",
        [
            "scenario.obstacles=1000",
            "scenario.workspace=100.0",
            "scenario.seed=3",
            "transcription.N=20",
            "transcription.horizon=100.0",
            'formulation.between_samples="samples"',
            'certify.between_samples="warn"',
            f"filters.broad_phase_ls={threshold}",
            f"filters.broad_phase_qp={threshold}",
            "solver.ipopt.options.max_iter=3",
        ],
    )
    planner = sephyr.Planner(config)
    result = planner.solve()
    fine_pairs = (20 * config["certify"]["refine"] + 1) * len(planner.scene.obstacles)
    assert threshold > EXACT_REACH and fine_pairs > CULL_PAIRS
    ocp = planner.ocp
    robot = ocp.robot.primitive_layout().with_vertices(ocp.sample_vertices(np.array(result.trajectory).T))
    exact = pairwise(robot, planner.scene.obstacle_primitives)
    listed = {(p["sample"], p["robot_primitive"], p["obstacle"]) for p in result.active_hyperplanes}
    assert listed == set(zip(*(a.tolist() for a in np.nonzero(exact <= threshold)), strict=True))
    assert 0 < len(listed) < exact.size / 10


@pytest.mark.parametrize("formulation", ["decoupled", "coupled"])
def test_the_margin_the_certificate_demands_is_planned(formulation):
    """``certify.margin`` grows the robot's primitives in the hyperplane rows: the plan keeps the clearance its
    certificate asks for, at the samples and (proved) between them, where it used to touch the planes and fail."""
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml", ["certify.margin=0.1", f'formulation.name="{formulation}"']
    )
    result = sephyr.solve(config)
    assert result.success and result.min_clearance >= 0.1 - 1e-6 and result.proven_clearance >= 0.1 - 1e-6
    plain = sephyr.solve(
        sephyr.load_config(ROOT / "examples" / "holonomic.toml", [f'formulation.name="{formulation}"'])
    )
    assert plain.min_clearance < 0.05  # without it, the plan touches the planes
