"""A fixed budget of plane rows (formulation.plane_budget): which obstacles get rows, and what it keeps."""

from __future__ import annotations

import numpy as np
import pytest
import sephyr
from conftest import ROOT, manager_with_robots
from sephyr.engine import Filters, HyperplaneEngine
from sephyr.errors import ConfigError
from sephyr.plane_budget import PlaneBudget
from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase
from sephyr.plugins.hyperplanes.closest_points import ClosestPoints
from sephyr.plugins.hyperplanes.lssvm import LSSVM
from sephyr.plugins.robots.unicycle import Unicycle
from sephyr.shapes import Box, Circle, Primitives

SCENE_OF_TEN = ["scenario.obstacles=10", "scenario.seed=11", "scenario.pair=3"]


def engine_among_boxes(samples: int = 2) -> HyperplaneEngine:
    robot = Primitives.from_shapes([Circle([0, 0], 0.2)])
    boxes = [Box([x, 0.0], [0.5, 0.5]) for x in (1.0, 2.0, 3.0, 4.0, 5.0)]
    return HyperplaneEngine(
        robot,
        Primitives.from_shapes(boxes),
        samples,
        LSSVM(tau=1000.0),
        ClosestPoints(),
        AnalyticBroadPhase(),
        Filters.default(broad_phase_ls=0.6, broad_phase_qp=0.6, trust_region_deg=0.0),
    )


def at(*points):
    return np.array(points, float).reshape(len(points), 1, 1, 2)


def test_rows_go_to_the_planes_of_least_slack_and_keep_their_obstacle_while_it_stays():
    engine = engine_among_boxes()
    x = at([1.5, 1.0], [3.5, 1.0])  # sample 0 over boxes 0 and 1, sample 1 over boxes 2 and 3
    engine.initialise(x, engine.collision_free)
    budget = PlaneBudget(engine, 2)
    budget.assign(x)
    assert sorted(budget.assigned[0, 0].tolist()) == [0, 1] and sorted(budget.assigned[1, 0].tolist()) == [2, 3]
    values = budget.values()
    normals = values[: 2 * 2 * 2].reshape(2, 1, 2, 2)
    for k in range(2):
        for row, l in enumerate(budget.assigned[k, 0]):
            np.testing.assert_array_equal(normals[k, 0, row], engine.w[k, 0, l])
            assert values[8 + 2 * k + row] == engine.offset[k, 0, l]
    assert engine.stats.budget_reassigned == 2  # both rows of sample 1 left boxes 0 and 1
    before = budget.assigned.copy()
    moved = x + [0.1, 0.0]  # sample 0 nearer box 1, still over boxes 0 and 1: no row changes hands
    engine.update(moved)
    budget.assign(moved)
    np.testing.assert_array_equal(budget.assigned, before)
    assert engine.stats.budget_reassigned == 2
    moved = at([4.5, 1.0], [3.5, 1.0])  # sample 0 moves over boxes 3 and 4: both its rows change hands
    engine.update(moved)
    budget.assign(moved)
    assert sorted(budget.assigned[0, 0].tolist()) == [3, 4] and engine.stats.budget_reassigned == 4
    np.testing.assert_array_equal(budget.assigned[1, 0], before[1, 0])
    assert engine.stats.budget_unassigned_slack > 0.0


def test_more_obstacles_within_reach_than_rows_is_counted():
    engine = engine_among_boxes(samples=1)
    x = at([2.5, 0.3])  # between boxes 1 and 2, 0.055 from each: two obstacles within reach of one row
    engine.initialise(x, engine.collision_free)
    budget = PlaneBudget(engine, 1)
    budget.assign(x)
    assert engine.stats.budget_overflows == 1
    assert engine.stats.budget_most_within_reach == 2


def test_a_solve_that_fails_after_its_budget_overflowed_is_solved_once_more_with_the_rows_it_needed():
    """Sample-only, a budget of 1 on a held-out paper scene: the first solve ends in Error_In_Step_Computation
    with two obstacles within reach of one row; the second, on a planner with 2 rows, is the solve a budget of 2
    gives from the start, bit for bit, and the result records both; ``report`` keeps the failure."""
    scene = ["scenario.obstacles=10", "scenario.seed=17", "scenario.pair=5"]
    mode = [*scene, 'formulation.between_samples="samples"', 'certify.between_samples="warn"']
    load = lambda *extra: sephyr.load_config(ROOT / "examples" / "holonomic.toml", [*mode, *extra])  # noqa: E731
    reported = sephyr.solve(load("formulation.plane_budget=1", 'formulation.budget_overflow="report"'))
    assert not reported.success and reported.status == "Error_In_Step_Computation", reported.summary()
    assert reported.hyperplanes["budget_overflows"] > 0 and reported.hyperplanes["budget_most_within_reach"] == 2
    assert reported.finish == {}
    grown = sephyr.solve(load("formulation.plane_budget=1"))
    two = sephyr.solve(load("formulation.plane_budget=2"))
    assert grown.success and two.success
    assert grown.finish == {
        "first_status": "Error_In_Step_Computation",
        "first_iterations": reported.iterations,
        "then": "retry",
        "retry": {"plane_budget": 2, "budget_overflow": "report"},
    }
    assert grown.trajectory == two.trajectory and grown.objective == two.objective
    assert grown.iterations == reported.iterations + two.iterations
    assert grown.hyperplanes["budget"] == 2 and grown.config["formulation"]["plane_budget"] == 1
    assert "ended in Error_In_Step_Computation after" in grown.summary()
    assert "then solved again with plane_budget = 2" in grown.summary() and "first solve" not in two.summary()


def test_a_reused_planner_retries_as_a_fresh_one_does():
    """Two scenes whose budget of 1 overflows and fails, alternated on one cached planner (and its kept retry
    planner): every result is the fresh build's, bit for bit."""
    mode = ['formulation.between_samples="samples"', 'certify.between_samples="warn"', "formulation.plane_budget=1"]

    def load(seed, pair):
        scene = ["scenario.obstacles=10", f"scenario.seed={seed}", f"scenario.pair={pair}"]
        return sephyr.load_config(ROOT / "examples" / "holonomic.toml", [*scene, *mode])

    cache = sephyr.PlannerCache(size=2)
    for seed, pair in ((17, 5), (19, 1), (17, 5)):
        reused, fresh = cache.solve(load(seed, pair)), sephyr.solve(load(seed, pair))
        assert reused.finish["then"] == "retry" and reused.success
        assert reused.trajectory == fresh.trajectory and reused.iterations == fresh.iterations


def test_a_budget_solve_that_fails_falls_back_to_every_row_when_asked():
    """The car backing into a parallel slot (seed 7, from the line): with a budget of 2 it fails, sample-wise and
    then swept, without an overflow; with ``budget_fallback`` the result is then the every-row solve, bit for bit,
    whose own swept re-solve follows, and the second planners (swept, every row) fall back to nothing themselves.
    A budget solve that succeeds is not repeated."""
    scene = [
        'scenario.slot="parallel"',
        'scenario.entry="reverse"',
        "scenario.seed=7",
        'initial_guess.name="straight_line"',
    ]
    load = lambda *extra: sephyr.load_config(ROOT / "examples" / "parking.toml", [*scene, *extra])  # noqa: E731
    every = sephyr.solve(load())
    budget = sephyr.solve(load("formulation.plane_budget=2"))
    assert every.success and not budget.success, (every.summary(), budget.summary())
    assert budget.hyperplanes["budget_overflows"] == 0 and budget.finish["then"] == "swept"
    fallen = sephyr.solve(load("formulation.plane_budget=2", "formulation.budget_fallback=true"))
    assert fallen.success and fallen.trajectory == every.trajectory and fallen.objective == every.objective
    assert fallen.finish == {
        "first_status": budget.status,
        "first_iterations": budget.iterations,
        "then": "retry",
        "retry": {"plane_budget": "all"},
        "first_finish": budget.finish,
        "retry_finish": every.finish,
    }
    assert fallen.iterations == budget.iterations + every.iterations
    assert fallen.config["formulation"]["plane_budget"] == 2
    assert "then solved again with plane_budget = 'all'" in fallen.summary()
    solved = sephyr.solve(holonomic("formulation.plane_budget=2", "formulation.budget_fallback=true"))
    assert solved.success and "retry" not in solved.finish
    assert solved.trajectory == sephyr.solve(holonomic("formulation.plane_budget=2")).trajectory


def holonomic(*extra):
    return sephyr.load_config(ROOT / "examples" / "holonomic.toml", [*SCENE_OF_TEN, *extra])


def collision_rows(config) -> int:
    planner = sephyr.Planner(config)
    return planner.ocp.nlp.constraint_blocks["collision"].size


@pytest.mark.parametrize("between_samples", ["samples", "swept"])
def test_a_budget_of_two_planes_solves_the_paper_scene_of_ten_as_all_rows_do(between_samples):
    mode = [f'formulation.between_samples="{between_samples}"', 'certify.between_samples="warn"']
    every = sephyr.solve(holonomic(*mode))
    budget = sephyr.solve(holonomic(*mode, "formulation.plane_budget=2"))
    assert every.success and budget.success, (every.summary(), budget.summary())
    # not the same iterates (Ipopt's barrier sees every row), and the planes follow the iterates: a nearby local
    # optimum (0.1-0.25 % here; the spread over scenes is in docs/scaling.md)
    assert budget.objective == pytest.approx(every.objective, rel=5e-3)
    assert budget.hyperplanes["budget"] == 2 and every.hyperplanes["budget"] is None
    assert budget.hyperplanes["budget_unassigned_slack"] > 0.0  # the left-out rows would be inactive
    assert collision_rows(holonomic(*mode, "formulation.plane_budget=2")) * 5 == collision_rows(holonomic(*mode))


def test_a_budget_of_at_least_the_obstacle_count_is_all_rows():
    assert sephyr.solve(holonomic("formulation.plane_budget=10")).hyperplanes["budget"] is None


@pytest.mark.parametrize("value", [0, "some", 1.5, True])
def test_a_bad_budget_names_its_key(value):
    text = f'"{value}"' if isinstance(value, str) else str(value).lower()
    with pytest.raises(ConfigError, match=r"formulation\.plane_budget.*accepted: 'all' or a whole number >= 1"):
        sephyr.solve(holonomic(f"formulation.plane_budget={text}"))


@pytest.mark.parametrize(
    "example, overrides",
    [
        ("holonomic.toml", ["formulation.plane_budget=2"]),
        # grown hulls: a chord margin per row; a row per corner (not the rectangle's one support row per plane)
        ("unicycle.toml", ['formulation.between_samples="swept"', "formulation.zonotope_smoothing=0"]),
        ("ur5.toml", ['formulation.between_samples="samples"']),  # six primitives of two vertices
    ],
)
def test_the_rows_are_each_vertex_against_each_plane_of_its_slot(monkeypatch, example, overrides):
    """``plane_rows`` builds every row in a few vectorised calls; row by row it is ``w·p + b − (D_j + δ)`` in the
    documented order (slot, its samples, primitive, vertex, plane), evaluated here against that formula."""
    import casadi as ca
    import sephyr.plugins.formulations.decoupled as decoupled
    from sephyr.slots import plane_rows, row_margin

    seen = {}
    monkeypatch.setattr(decoupled, "plane_rows", lambda *args: seen.setdefault("rows", (args, plane_rows(*args)))[1])
    sephyr.Planner(sephyr.load_config(ROOT / "examples" / example, overrides))
    (engine, vertices, planes, margins, columns, zonotopes, smoothing), rows = seen["rows"]
    assert zonotopes is None or smoothing == 0
    K, Nr, _ = engine.shape
    d, mask = engine.layout.dim, engine.sample_robot.mask
    W, B = planes[: K * Nr * columns * d], planes[K * Nr * columns * d :]
    expected = [
        ca.dot(vertices[k][j * mask.shape[-1] + v, :].T, W[((slot * Nr + j) * columns + p) * d :][:d])
        + B[(slot * Nr + j) * columns + p]
        - (float(engine.layout.inflation[j]) + row_margin(margins, slot, j))
        for slot in range(K)
        for k in engine.slots.samples(slot)
        for j in range(Nr)
        for v in np.nonzero(mask[j])[0]
        for p in range(columns)
    ]
    symbols = ca.symvar(ca.vertcat(rows, *expected))
    both = ca.Function("both", symbols, [rows, ca.vertcat(*expected)])
    values = [np.random.default_rng(i).normal(size=s.shape) for i, s in enumerate(symbols)]
    got, want = (np.asarray(x).ravel() for x in both(*values))
    assert len(got) == len(want) > 0
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("between_samples, budget", [("samples", '"all"'), ("swept", '"all"'), ("swept", "2")])
def test_a_rectangle_has_one_row_per_plane_at_most_its_least_corner_row_and_eps_per_side_below(between_samples, budget):
    """The unicycle's footprint is a zonotope (Robot.zonotopes): its support row ``w·c − Σ sqrt((w·g)² + ε²) + b``
    lies between the least of its four corner rows minus 2ε and that least row, for unit normals, so it keeps every
    corner clear; evaluated at random states and planes against the corner rows plane_rows builds without it."""
    import casadi as ca
    from sephyr.slots import plane_rows

    eps = 3e-3
    planner = sephyr.Planner(
        sephyr.load_config(
            ROOT / "examples" / "unicycle.toml",
            [
                f'formulation.between_samples="{between_samples}"',
                f"formulation.plane_budget={budget}",  # TOML: "all" or a number
                "scenario.obstacles=4",
            ],
        )
    )
    engine, ocp = planner.engine, planner.ocp
    K, Nr, No = engine.shape
    columns = No if budget == '"all"' else int(budget)
    d = engine.layout.dim
    vertices = [ocp.symbolic_vertices(k) for k in range(ocp.n_samples)]
    zonotopes = [ocp.symbolic_zonotopes(k) for k in range(ocp.n_samples)]
    planes = type(vertices[0]).sym("planes", K * Nr * columns * (d + 1))
    corner = plane_rows(engine, vertices, planes, None, columns)
    support = plane_rows(engine, vertices, planes, None, columns, zonotopes, eps)
    assert support.numel() * 4 == corner.numel()  # four corners, one row
    symbols = [s for s in ca.symvar(ca.vertcat(corner, support)) if not ca.depends_on(s, planes)]
    rows = ca.Function("rows", [*symbols, planes], [corner, support])
    rng = np.random.default_rng(7)
    for _ in range(20):
        normals = rng.normal(size=(K * Nr * columns, d))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        if rng.random() < 0.5:  # a side facing the plane: the generator across it is orthogonal to the normal
            normals[:, 0] = 0.0
            normals[:, 1] = 1.0
        values = [rng.uniform(-3, 3, size=s.shape) for s in symbols]
        if rng.random() < 0.5:  # headings of 0: the side facing the plane above
            values = [np.zeros(s.shape) if v.size else v for s, v in zip(symbols, values, strict=True)]
        plane_values = np.concatenate([normals.ravel(), rng.normal(size=K * Nr * columns)])
        got_corner, got_support = (np.asarray(x).ravel() for x in rows(*values, plane_values))
        least = got_corner.reshape(-1, 4, columns).min(axis=1).ravel()  # rows: (slot, sample, primitive), corner, plane
        assert np.all(got_support <= least + 1e-12)
        assert np.all(got_support >= least - 2 * eps - 1e-12)


class _WrongZonotope(Unicycle):
    name = "unicycle-with-a-wrong-zonotope"

    def zonotopes(self, x):
        centre, generators = super().zonotopes(x)[0]
        return [(centre, 1.01 * generators)]  # 1 % larger than the footprint


def test_a_robot_whose_zonotope_is_not_its_footprint_is_refused():
    manager = manager_with_robots(_WrongZonotope)
    config = sephyr.load_config(
        ROOT / "examples" / "unicycle.toml", [f'robot.name="{_WrongZonotope.name}"'], plugins=manager
    )
    with pytest.raises(sephyr.PluginError, match="primitive 0 is not its vertices"):
        sephyr.Planner(config, plugins=manager)


def test_a_reused_planner_solves_a_new_scene_as_a_new_planner_does():
    """The rows are handed out afresh for every scene: a planner kept from other scenes (a study's cache, a
    loop) solves as one built for this scene. Before, the last scene's rows carried over, and the same scene
    took other iterations (here 14 against 17) or failed where a new planner solved it."""
    base = ROOT / "examples" / "holonomic.toml"
    scene = ["scenario.obstacles=10", "scenario.seed=10", "formulation.plane_budget=2"]
    cache = sephyr.PlannerCache(size=2)
    for pair in (0, 1, 2):  # other scenes of the same structure first
        cache.solve(sephyr.load_config(base, [*scene, f"scenario.pair={pair}"]))
    reused = cache.solve(sephyr.load_config(base, [*scene, "scenario.pair=3"]))
    fresh = sephyr.solve(sephyr.load_config(base, [*scene, "scenario.pair=3"]))
    assert reused.iterations == fresh.iterations and reused.objective == pytest.approx(fresh.objective, rel=1e-12)
    assert reused.hyperplanes["budget_reassigned"] == fresh.hyperplanes["budget_reassigned"]


# -- the coupled formulation's budget: planes assigned at the guess, fixed for the solve ---------------------------


@pytest.mark.parametrize("pair", [3, 5])
def test_a_coupled_budget_reaches_the_every_plane_optimum_and_its_nlp_no_longer_grows_with_the_map(pair):
    """Two planes per slot, each for one of the two obstacles nearest the guess there: where the optimum's active
    obstacles are among them, the optimum is the every-plane one (the left-out constraints are inactive)."""
    scene = ["scenario.obstacles=10", "scenario.seed=11", f"scenario.pair={pair}", 'formulation.name="coupled"']
    base = ROOT / "examples" / "holonomic.toml"
    every = sephyr.solve(sephyr.load_config(base, scene))
    budget = sephyr.solve(sephyr.load_config(base, [*scene, "formulation.plane_budget=2"]))
    assert every.success and budget.success, (every.summary(), budget.summary())
    assert budget.objective == pytest.approx(every.objective, rel=1e-6)
    assert budget.hyperplanes["budget"] == 2 and every.hyperplanes["budget"] is None
    sizes = []
    for m in (10, 40):
        planner = sephyr.Planner(
            sephyr.load_config(base, [*scene[1:], f"scenario.obstacles={m}", "formulation.plane_budget=2"])
        )
        nlp = planner.ocp.nlp
        sizes.append((nlp.variable_blocks["W"].size, nlp.constraint_blocks["collision_robot"].size))
    assert sizes[0] == sizes[1]


def test_a_coupled_budget_hands_each_plane_its_obstacle_and_reports_every_normal():
    """Each plane holds its assigned obstacle's vertices; the solution's normals come back for every pair (the
    planes without an obstacle keep their initial ones), as a warm start takes them."""
    config = holonomic('formulation.name="coupled"', "formulation.plane_budget=2")
    planner = sephyr.Planner(config)
    result = planner.solve()
    assert result.success, result.summary()
    budget = planner.pipeline.formulation._budget
    obstacles = planner.engine.obstacles
    nlp = planner.ocp.nlp
    block = nlp.parameter_blocks["pair_obstacle_vertices"]
    held = nlp.parameter_values()[block.start : block.start + block.size].reshape(budget.assigned.shape + (-1, 2))
    np.testing.assert_array_equal(held, obstacles.vertices[budget.assigned])
    assert planner.final_normals.shape == planner.engine.w.shape
    again = planner.solve(warm_start=result)
    assert again.success and again.objective == pytest.approx(result.objective, rel=1e-6)


def test_a_coupled_budget_among_moving_obstacles_holds_each_slots_positions():
    config = sephyr.load_config(
        ROOT / "examples" / "moving.toml", ['formulation.name="coupled"', "formulation.plane_budget=2"]
    )
    result = sephyr.solve(config)
    assert result.success and result.between_samples == "bound", result.summary()


def test_a_coupled_budget_solves_again_when_the_plan_comes_near_an_obstacle_without_a_plane():
    """m = 160 in 40 x 40 m (a tuning scene of docs/robots.md's table, seed 40, pair 7), from OMPL's path: the
    planes assigned at the guess leave out a box that the plan then cuts (a collision the certificate finds);
    handed to the boxes nearest the plan, one more solve from it gives a plan certified clear."""
    pytest.importorskip("ompl")
    overrides = [
        "scenario.obstacles=160",
        "scenario.workspace=40.0",
        "scenario.seed=40",
        "scenario.pair=7",
        "transcription.N=120",
        "transcription.horizon=40.0",
        'formulation.name="coupled"',
        "formulation.plane_budget=2",
        'initial_guess.name="ompl"',
    ]
    base = ROOT / "examples" / "holonomic.toml"
    fixed = sephyr.solve(sephyr.load_config(base, [*overrides, "formulation.budget_resolves=0"]))
    again = sephyr.solve(sephyr.load_config(base, overrides))
    assert not fixed.success and fixed.status == "collision"
    assert again.success and again.between_samples == "bound", again.summary()
    assert again.solver_stats["reassigned_solves"] == 1 and again.hyperplanes["budget_reassigned"] > 0
    assert again.solver_stats["initial_guess"]["status"] == "found"  # the cold start's record stays


def test_an_assignment_at_an_unchanged_iterate_is_skipped_and_a_stored_plane_redoes_it():
    engine = engine_among_boxes(samples=1)
    x = at([2.5, 0.3])  # two obstacles within reach of one row: each assignment counts an overflow
    engine.initialise(x, engine.collision_free)
    budget = PlaneBudget(engine, 1)
    budget.assign(x)
    budget.assign(x.copy())  # the same vertices, no plane stored since: the same rows, nothing counted again
    assert engine.stats.budget_overflows == 1
    engine.seed(x, engine.w.copy())  # the same vertices, planes stored again: the assignment runs
    budget.assign(x)
    assert engine.stats.budget_overflows == 2
    budget.assign(x + 1e-3)  # other vertices: it runs
    assert engine.stats.budget_overflows == 3
