"""The hyperplane update (Algorithms 2-3): backend choice, filters, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from hypothesis import given, settings
from hypothesis import strategies as st
from sephyr.engine import Filters, HyperplaneEngine
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase
from sephyr.plugins.hyperplanes.lssvm import LSSVM
from sephyr.plugins.hyperplanes.qp import QPSVM, installed_qp_backends
from sephyr.shapes import Box, Circle, Primitives
from svm_reference import constraint_values

QP = installed_qp_backends()[0]


class FailingQP(HyperplaneBackend):
    """A backend whose every answer is flagged untrustworthy (as a failed QP would be)."""

    name = "failing-qp"
    allows_penetration = False

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        n, _, d = robot_vertices.shape
        return HyperplaneBatch(np.full((n, d), np.nan), np.zeros(n), np.zeros(n, bool), ["injected failure"] * n)


def make_engine(filters: Filters | None = None, collision_free=None, samples=3):
    filters = filters or Filters.default()
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    obstacles = Primitives.from_shapes([Box([0, 0], [1, 1]), Box([5, 5], [1, 1])])
    return HyperplaneEngine(
        robot, obstacles, samples, LSSVM(tau=1000.0), collision_free or QPSVM(solver=QP), AnalyticBroadPhase(), filters
    )


def positions(*points):
    return np.array(points, float).reshape(len(points), 1, 1, 2)


def test_initialisation_solves_every_pair_with_lssvm():
    engine = make_engine()
    engine.initialise(positions([1.0, 0], [0, 1.0], [0.3, 0]))
    assert engine.stats.n_ls_init == 6 and engine.stats.n_ls == 0
    np.testing.assert_allclose(np.linalg.norm(engine.w, axis=-1), 1.0)


def test_collision_selects_lssvm_and_free_selects_qp():
    engine = make_engine(Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0))
    engine.initialise(positions([1.0, 0], [0, 1.0], [0.3, 0]))
    assert engine.update(positions([0.9, 0.1], [0.1, 0.9], [0.3, 0.1]))  # sample 2 penetrates
    assert engine.stats.n_ls == 3 and engine.stats.n_qp == 0  # 3 samples near obstacle 0
    assert not engine.update(positions([0.9, 0.2], [0.2, 0.9], [1.0, 1.0]))
    assert engine.stats.n_qp == 3 and engine.stats.n_ls == 3


def test_broad_phase_keeps_far_pairs():
    engine = make_engine(Filters.default(broad_phase_ls=0.15, broad_phase_qp=0.15, trust_region_deg=0.0))
    engine.initialise(positions([1.0, 0], [0, 1.0], [0.8, 0.2]))
    before = engine.w.copy()
    engine.update(positions([0.9, 0.3], [0.3, 0.9], [0.8, 0.25]))
    # only sample 2 is within 0.15 of obstacle 0 (distance 0.3 - 0.2 = 0.1)
    assert engine.stats.n_qp == 1
    np.testing.assert_array_equal(engine.w[:2], before[:2])
    np.testing.assert_array_equal(engine.w[:, :, 1], before[:, :, 1])  # obstacle 1 is far from all


def test_trust_region_keeps_a_normal_that_barely_turned():
    engine = make_engine(Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=10.0), samples=1)
    engine.initialise(positions([1.0, 0.0]))
    before = engine.w.copy()
    engine.update(positions([1.0, 0.05]))  # normal turns by a few degrees at most
    np.testing.assert_array_equal(engine.w, before)
    assert engine.stats.n_kept_trust_region >= 1
    engine.update(positions([0.0, 1.0]))  # a 90 degree turn is accepted
    assert np.degrees(np.arccos(engine.w[0, 0, 0] @ before[0, 0, 0])) > 45


def test_failed_qp_falls_back_to_lssvm_and_is_counted():
    engine = make_engine(
        Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0),
        collision_free=FailingQP(),
        samples=2,
    )
    engine.initialise(positions([1.0, 0], [0, 1.0]))
    engine.update(positions([1.0, 0.1], [0.1, 1.0]))
    assert engine.stats.n_qp == 2 and engine.stats.n_qp_fallback == 2 and engine.stats.n_ls == 2
    assert np.all(np.isfinite(engine.w)) and np.allclose(np.linalg.norm(engine.w, axis=-1), 1.0)
    assert engine.stats.qp_failures == ["injected failure", "injected failure"]


def test_same_iterate_twice_is_not_recomputed():
    engine = make_engine(Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0))
    x = positions([1.0, 0], [0, 1.0], [0.3, 0])
    engine.initialise(x)
    engine.update(x)
    assert engine.stats.n_updates == 0


def test_constraints_hold_exactly_where_the_robot_clears_the_plane():
    """w·p + offset − D >= 0 for the robot implies exact clearance >= 0 (a supporting plane)."""
    engine = make_engine(Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0))
    x = positions([1.5, 0.2], [0.1, 1.2], [-0.9, -0.6])
    engine.initialise(x)
    engine.update(x + 1e-3)
    g = constraint_values(engine, x + 1e-3)[:, :, 0, :]
    dist = engine.distances(x + 1e-3)
    assert np.all(dist[g >= 0] >= -1e-12)


@pytest.mark.parametrize("pairs", [1, 10, 200])
def test_values_layout_matches_arrays(pairs):
    engine = make_engine(samples=pairs)
    engine.initialise(np.random.default_rng(0).uniform(2, 4, size=(pairs, 1, 1, 2)))
    v = engine.values()
    n = engine.w.size
    np.testing.assert_array_equal(v[:n], engine.w.reshape(-1))
    np.testing.assert_array_equal(v[n:], engine.offset.reshape(-1))


def test_collision_tolerance_ignores_solver_tolerance_penetration():
    """An iterate 1e-9 m inside an obstacle (Ipopt's tolerance) is not 'in collision' by default."""
    x = positions([0.7 - 1e-9, 0.0])  # circle of radius 0.2 against the unit box: distance -1e-9
    default = make_engine(Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0), samples=1)
    default.initialise(positions([1.0, 0.0]))
    assert not default.update(x)
    strict = make_engine(
        Filters.default(broad_phase_ls=1.0, broad_phase_qp=1.0, trust_region_deg=0.0, collision_tolerance=0.0),
        samples=1,
    )
    strict.initialise(positions([1.0, 0.0]))
    assert strict.update(x)


@pytest.mark.parametrize(
    "example, overrides",
    [
        ("ur5.toml", ["scenario.obstacles=3"]),  # swept: hulls of two capsule poses, screened by the poses' distances
        ("ur5.toml", ["scenario.obstacles=3", 'formulation.between_samples="samples"']),
        ("holonomic.toml", ['formulation.between_samples="swept"']),
        ("unicycle.toml", []),  # hulls of two rectangle poses
    ],
)
def test_culled_update_decides_as_the_full_one(monkeypatch, example, overrides):
    """Culling (bounding spheres, or for hulls the poses' own distances) only skips pairs beyond the filters'
    reach: the same solve."""
    config = sephyr.load_config(ROOT / "examples" / example, overrides)
    culled = sephyr.solve(config)
    monkeypatch.setattr(HyperplaneEngine, "cull", False)
    full = sephyr.solve(config)
    assert culled.trajectory == full.trajectory and culled.objective == full.objective
    assert (culled.n_ls, culled.n_qp, culled.iterations) == (full.n_ls, full.n_qp, full.iterations)


@pytest.mark.parametrize("eligible, moved", [("distance", False), ("distance_or_slack", True)])
def test_a_plane_that_binds_while_its_obstacle_is_far_moves_only_with_the_slack_rule(eligible, moved):
    """A sample 2 m from the box, held by a plane tilted through its own position (slack 0, distance 2)."""
    engine = make_engine(
        Filters.default(broad_phase_ls=0.15, broad_phase_qp=0.15, trust_region_deg=0.0, eligible=eligible), samples=1
    )
    x = positions([2.7, 0.0])
    engine.initialise(x)
    tilted = np.array([np.cos(1.0), np.sin(1.0)])
    engine.w[0, 0, 0] = tilted
    engine.offset[0, 0, 0] = 0.2 - tilted @ x[0, 0, 0]  # w·p + offset - D = 0: the constraint binds
    engine._values = None
    assert engine.distances(x)[0, 0, 0] > 1.5
    engine.update(x + 1e-3)
    assert (not np.allclose(engine.w[0, 0, 0], tilted)) is moved


@pytest.mark.parametrize(
    "overrides",
    [
        ["formulation.plane_budget=2"],  # swept: segments, screened by the samples' own distances
        ['formulation.between_samples="samples"', 'certify.between_samples="warn"', "formulation.plane_budget=2"],
    ],
)
def test_neighbour_lists_decide_as_a_pass_over_every_pair(monkeypatch, overrides):
    """A map of 200 boxes (24 000 pairs): the neighbour lists only skip pairs that cannot be within the filters'
    reach since their last full pass, so the solve is the one of a full pass at every update."""
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml",
        ["scenario.obstacles=200", "scenario.workspace=44.0", "scenario.seed=3", "scenario.pair=5"]
        + ["transcription.N=120", "transcription.horizon=44.0", *overrides],
    )
    planner = sephyr.Planner(config)
    assert planner.engine._near is not None  # the lists are on
    listed = planner.solve()
    monkeypatch.setattr(HyperplaneEngine, "lists_from", 10**12)
    full = sephyr.solve(config)
    assert listed.success and listed.trajectory == full.trajectory and listed.objective == full.objective
    assert (listed.n_ls, listed.n_qp, listed.iterations) == (full.n_ls, full.n_qp, full.iterations)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_neighbour_lists_are_exact_within_reach_and_lower_bounds_beyond(seed):
    """A random walk of a swept disc among random boxes, the lists on: at every step each pair's distance and
    slack are the exact ones wherever those are within the filters' reach, elsewhere a bound above the reach
    and below the exact value; the walk's steps are a fraction of the skin, so most steps use the lists."""
    from sephyr.slots import SweptSlots

    rng = np.random.default_rng(seed)
    boxes = [Box(rng.uniform(-4, 4, 2), rng.uniform(0.2, 1.0, 2)) for _ in range(30)]
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    filters = Filters.default(broad_phase_ls=0.3, broad_phase_qp=0.3)
    engine = HyperplaneEngine(
        robot,
        Primitives.from_shapes(boxes),
        41,
        LSSVM(tau=1000.0),
        QPSVM(solver=QP),
        AnalyticBroadPhase(),
        filters,
        SweptSlots(),
    )
    engine.lists_from = 1
    engine.reset(engine.obstacles)
    points = rng.uniform(-4, 4, (41, 1, 1, 2))
    engine.initialise(points)
    reach = 0.3
    for _ in range(8):
        points = points + rng.normal(0, 0.05, points.shape)
        engine.update(points)
        vertices = engine.slots.vertices(points)
        got, slack = engine._distances(vertices), engine.slack(vertices)
        exact = engine.broad_phase.distances(engine.layout.with_vertices(vertices), engine.obstacles)
        every_slack = engine._every_slack(vertices)
        for value, truth in ((got, exact), (slack, every_slack)):
            near = truth <= reach
            np.testing.assert_allclose(value[near], truth[near], rtol=0, atol=1e-12)
            assert (value[~near] > reach).all() and (value[~near] <= truth[~near] + 1e-12).all()


@pytest.mark.parametrize("gap", [0.01, 0.02])
def test_the_trust_region_never_keeps_a_plane_that_cuts_the_start(gap):
    """The start is fixed: a kept plane whose row the start violates leaves the NLP infeasible. Measured: the
    swept holonomic robot starting 1-2 cm below a box ended in Infeasible_Problem_Detected, the trust region
    having kept such planes; a plane that cuts a fixed sample is now always replaced."""
    obstacle = [{"shape": "box", "center": [0.5, 1.2 + gap], "size": [1.0, 1.0]}]
    config = scene_config(obstacle, formulation={"name": "decoupled", "between_samples": "swept"})
    planner = sephyr.Planner(config)
    assert planner.engine.fixed_samples == (0,)
    result = planner.solve()
    assert result.success and result.min_clearance == pytest.approx(gap, abs=1e-6)


def test_the_analytic_broad_phase_keeps_each_obstacle_sets_own_edges():
    """Obstacle sets met in turn, for few pairs or all: each call gets the distances of its own set, exactly those
    of a new broad phase."""
    rng = np.random.default_rng(2)
    sets = [
        Primitives.from_shapes([Box(rng.uniform(-3, 3, 2), rng.uniform(0.2, 1.0, 2)) for _ in range(8)])
        for _ in range(6)
    ]
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    kept = AnalyticBroadPhase()
    for turn in range(30):
        obstacles = sets[turn % len(sets)] if turn < 12 else sets[turn % 2]
        points = robot.with_vertices(rng.uniform(-3, 3, (5, 1, 1, 2)))
        few = (np.arange(3), np.zeros(3, int), rng.integers(0, 8, 3))
        np.testing.assert_array_equal(
            kept.distances_of(points, obstacles, few), AnalyticBroadPhase().distances_of(points, obstacles, few)
        )
        np.testing.assert_array_equal(
            kept.distances(points, obstacles), AnalyticBroadPhase().distances(points, obstacles)
        )
