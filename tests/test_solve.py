"""End to end: configs in, certified trajectories out."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from sephyr.motion import MOTION_KEYS, motion_from_config
from sephyr.shapes import Box, Circle, Primitives, shape_from_config
from sephyr.solve import build

coal_reference = pytest.importorskip("coal_reference")
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))


def exact_min_clearance(result: sephyr.Result) -> float:
    """Clearance of the holonomic robot's circle at the samples, from Coal (moving obstacles where they are then)."""
    radius = result.config["robot"]["radius"]
    best = np.inf
    for state, t in zip(result.trajectory, result.times, strict=True):
        for table in result.scene["obstacles"]:
            ob = shape_from_config({k: v for k, v in table.items() if k not in MOTION_KEYS}, "obstacle")
            motion = motion_from_config(table, "obstacle", ob.dim)
            shift = motion.displacement(t + result.scene.get("time", 0.0))[0] if motion else 0.0
            best = min(
                best,
                coal_reference.signed_distance(
                    np.array([state[:2]]), radius, "point", ob.vertices + shift, ob.inflation, ob.core
                ),
            )
    return best


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_examples_solve_and_are_collision_free(example):
    result = sephyr.solve(example)
    assert result.success, result.summary()
    assert result.min_clearance >= -1e-6
    start = np.array(result.scene["start"])
    np.testing.assert_allclose(
        np.array(result.trajectory[0])[: len(start)], start, atol=1e-8
    )  # rows start with the configuration
    if result.config["robot"]["name"] == "holonomic2d":  # arms: tests/test_robots.py checks them link by link with Coal
        assert exact_min_clearance(result) == pytest.approx(result.min_clearance, abs=1e-6)
        np.testing.assert_allclose(result.trajectory[-1], result.scene["goal"], atol=1e-6)


def test_holonomic_example_starts_in_collision_and_ends_free():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml")
    pipe = build(config)
    scene = pipe.scenario.build(pipe.robot)
    ocp = pipe.transcription.transcribe(pipe.robot, scene)
    ocp.load(scene)
    from sephyr.certify import distances

    initial = distances(ocp, ocp.state_values(ocp.nlp.bounds()["x0"]), pipe.certifier)
    assert initial.min() < -0.1  # the straight line runs through an obstacle
    result = sephyr.solve(config)
    assert result.success and result.n_ls + result.hyperplanes["n_ls_init"] > 0


def test_decoupled_nlp_is_sparse():
    """The live parameters (hyperplanes) must not densify the Jacobian or the Hessian (pitfalls.md)."""
    from sephyr.casadi_bridge import casadi_problem
    from sephyr.engine import HyperplaneEngine

    pipe = build(sephyr.load_config(ROOT / "examples" / "holonomic.toml"))
    scene = pipe.scenario.build(pipe.robot)
    ocp = pipe.transcription.transcribe(pipe.robot, scene)
    engine = HyperplaneEngine(
        pipe.robot.primitive_layout(),
        scene.obstacle_primitives,
        ocp.n_samples,
        pipe.in_collision,
        pipe.collision_free,
        pipe.broad_phase,
        pipe.filters,
    )
    pipe.formulation.apply(ocp, engine)
    problem = casadi_problem(ocp.nlp)
    x, p, g = problem["x"], problem["p"], problem["g"]
    assert x.is_symbolic() and isinstance(g, ca.SX)  # one SX problem: no Python inside function evaluations
    jac = ca.Function("j", [x, p], [ca.jacobian(g, x)]).sparsity_out(0)
    # each collision row depends on the 2 position variables of one sample only
    block = ocp.nlp.constraint_blocks["collision"]
    rows = np.array(jac.get_triplet()[0])
    assert np.count_nonzero((rows >= block.start) & (rows < block.start + block.size)) == 2 * block.size
    lam = ca.SX.sym("lam", g.numel())
    hess = ca.Function("h", [x, p, lam], [ca.hessian(problem["f"] + ca.dot(lam, g), x)[0]]).sparsity_out(0)
    assert hess.nnz() <= 2 * 30  # only the control cost Σ‖v‖² is curved
    assert jac.nnz() < 0.05 * jac.numel()


def test_casadi_reads_parameters_through_the_buffer():
    """The hyperplane update writes into the solver's parameter array mid-solve: CasADi must read it in place."""
    from sephyr.casadi_bridge import parameters_read_through_buffer

    assert parameters_read_through_buffer()


def test_polygon_and_circle_obstacles():
    obstacles = [
        {"shape": "polygon", "vertices": [[3, 3], [5, 3.5], [4.5, 5.5], [2.8, 4.6]]},
        {"shape": "circle", "center": [7.0, 6.8], "radius": 0.7},
        {"shape": "box", "center": [6.0, 2.0], "size": [1.0, 0.6], "rotation": 30.0},
    ]
    result = sephyr.solve(scene_config(obstacles))
    assert result.success, result.summary()
    assert exact_min_clearance(result) >= -1e-6


def test_no_obstacles_gives_the_straight_line():
    result = sephyr.solve(scene_config([]))
    assert result.success
    traj = np.array(result.trajectory)
    np.testing.assert_allclose(traj, np.linspace([0.5, 0.5], [9.5, 9.5], 31), atol=1e-6)
    assert result.objective == pytest.approx(30 * 2 * (0.9**2), rel=1e-6)


@pytest.mark.parametrize(
    ("obstacles", "seed", "workspace", "max_tries"),
    [(10, 3, 10.0, 100000), (100, 5, 10.0, 100000), (160, 13, 40.0, 100000), (30, 3, 10.0, 31), (30, 3, 10.0, 29)],
)
def test_random_rectangles_batched_placement_is_place_clears_one_by_one(obstacles, seed, workspace, max_tries):
    """The batched rejection sampling against :func:`place_clear`'s proposal by proposal, from the same seed: the
    same rectangles to the bit (m = 100 in 10 x 10 m rejects many), or the same error when the tries run out."""
    from sephyr.plugins.scenarios.random_rectangles import N_PAIRS, place_clear, placed_rectangles, start_goal

    size_min, size_max, margin, clearance = 0.3, 0.8, 0.05, 0.25
    rng = np.random.default_rng(seed)
    points = [p for i in range(N_PAIRS) for p in start_goal(i, workspace)]
    keep_out = Primitives.from_shapes([Circle(p, clearance + margin) for p in points])

    def propose(_placed):
        side = rng.uniform(size_min, size_max, size=2)
        return Box(rng.uniform(side / 2, workspace - side / 2), side)

    def placed(place):
        try:
            return [box.vertices.tolist() for box in place()]
        except sephyr.ConfigError as exc:
            return str(exc)

    one_by_one = placed(lambda: place_clear(obstacles, propose, keep_out, max_tries, "the start/goal points"))
    batched = placed(
        lambda: placed_rectangles.__wrapped__(
            obstacles, seed, size_min, size_max, workspace, margin, max_tries, clearance
        )
    )
    assert batched == one_by_one
    assert isinstance(batched, str) == (max_tries < obstacles)


def test_random_rectangles_are_deterministic_and_clear_of_endpoints():
    from sephyr.plugins.scenarios.random_rectangles import RandomRectangles, placed_rectangles, start_goal

    a = RandomRectangles(obstacles=10, seed=3).rectangles(0.2)
    shared = RandomRectangles(obstacles=10, seed=3, pair=7).rectangles(0.2)
    assert all(x is y for x, y in zip(a, shared, strict=True))  # placed once a process, for every pair
    with pytest.raises(ValueError, match="read-only"):
        shared[0].vertices[0, 0] = 5.0  # a scene cannot move the other scenes' rectangles
    placed_rectangles.cache_clear()
    b = RandomRectangles(obstacles=10, seed=3, pair=7).rectangles(0.2)
    assert [x.to_config() for x in a] == [x.to_config() for x in b]
    assert [x.to_config() for x in a] != [x.to_config() for x in RandomRectangles(obstacles=10, seed=4).rectangles(0.2)]
    for box in a:
        sides = np.ptp(box.vertices, axis=0)
        assert np.all((sides >= 0.3 - 1e-12) & (sides <= 0.8 + 1e-12))
        assert box.vertices.min() >= 0 and box.vertices.max() <= 10
    np.testing.assert_allclose(start_goal(0, 10.0)[0], [0, 0])
    np.testing.assert_allclose(start_goal(9, 10.0)[0], [10, 10])
    np.testing.assert_allclose(start_goal(3, 10.0), [[0, 20 / 3], [10, 10 - 20 / 3]])


def test_solve_is_deterministic():
    a = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    b = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    assert a.iterations == b.iterations and a.objective == pytest.approx(b.objective, abs=1e-9)


def test_every_qp_backend_solves_the_example():
    """Every qpsolvers backend, and the closest-point plane that needs none, reach the same optimum."""
    from sephyr.plugins.hyperplanes.qp import installed_qp_backends

    objectives = {}
    tables = {s: f'{{backend="qp", solver="{s}"}}' for s in installed_qp_backends()} | {
        "closest_points": '{backend="closest_points"}'
    }
    for name, table in tables.items():
        r = sephyr.solve(
            sephyr.load_config(ROOT / "examples" / "holonomic.toml", [f"hyperplanes.collision_free={table}"])
        )
        assert r.success, (name, r.summary())
        objectives[name] = r.objective
    values = np.array(list(objectives.values()))
    assert values.max() - values.min() < 1e-3 * values.min(), objectives


# -- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "override, fragment",
    [
        ("transcription.N=0", "transcription.N"),
        ("transcription.horizon=-1.0", "transcription.horizon"),
        ("robot.radius=-0.1", "robot.radius"),
        ('robot.name="hexapod"', "'holonomic2d'"),
        ("filters.trust_region_deg=-5.0", "filters.trust_region_deg"),
        ("filters.broad_phase_ls=nan", "filters.broad_phase_ls"),
        ("scenario.pair=10", "scenario.pair"),
        ("scenario.colour=1", "scenario.colour"),
        ("robots.radius=1.0", "robots"),
        ('hyperplanes.collision_free.solver="gurobi"', "hyperplanes.collision_free.solver"),
        ('solver.ipopt.options.linear_solver="ma27"', "HSL"),
        # a close name is suggested; the problem says what is wrong
        ('hyperplanes.in_collision.backend="lsvm"', "did you mean 'lssvm'?"),
        ('robot.name="holonomic"', "did you mean 'holonomic2d'?"),
        ("transcription.horizn=3", "did you mean 'horizon'?"),
        ("filtres.x=1", "did you mean 'filters'?"),
        (
            'hyperplanes.collision_free={backend="qp", solver="proxqpp"}',
            "qpsolvers has no backend 'proxqpp'; did you mean 'proxqp'?",
        ),
        ("transcription.N=30.5", "got 30.5 (float), not an integer; accepted: an integer (in [1, 10000])"),
    ],
)
def test_bad_values_name_the_key(override, fragment):
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", [override]))
    assert fragment in str(info.value)


def test_start_inside_an_obstacle_is_bad_input():
    config = scene_config([{"shape": "box", "center": [0.5, 0.5], "size": [1, 1]}])
    with pytest.raises(sephyr.ConfigError, match=r"scenario\.start"):
        sephyr.solve(config)


def test_velocity_bound_is_respected():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["robot.max_speed=1.2"])
    result = sephyr.solve(config)
    assert result.success
    assert np.abs(np.array(result.controls)).max() <= 1.2 + 1e-7
    assert result.config["robot"]["max_speed"] == 1.2


def test_solver_failure_is_a_result_not_an_exception():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["solver.ipopt.options.max_iter=1"])
    result = sephyr.solve(config)
    assert not result.success and result.status == "Maximum_Iterations_Exceeded"
    assert result.reason and result.iterations == 1 and result.finish == {}


def test_a_failed_decoupled_solve_gets_one_frozen_finish_and_reports_both_statuses():
    finish = ["solver.ipopt.options.max_iter=3", "formulation.frozen_finish=true"]
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", finish))
    assert result.finish["first_status"] == "Maximum_Iterations_Exceeded" and result.finish["first_iterations"] == 3
    assert "ended in Maximum_Iterations_Exceeded after 3 iterations; then finished with the hyperplanes frozen" in (
        result.summary()
    )
    assert result.iterations > 3  # both solves counted
    assert result.first_solver_status == "Maximum_Iterations_Exceeded"
    if not result.success:
        assert "then with the hyperplanes frozen" in result.reason
    coupled = sephyr.solve(
        sephyr.load_config(
            ROOT / "examples" / "holonomic.toml", ["solver.ipopt.options.max_iter=3", 'formulation.name="coupled"']
        )
    )
    assert coupled.finish == {}  # planes that are variables never move between iterations: nothing to freeze


def test_strict_collision_test_flip_flop_regression():
    """With the paper's strict 'distance < 0' test this scene ends in Ipopt's restoration failure
    (LS-SVM and QP-SVM planes alternate while iterates sit 1e-9 m inside); the default tolerance solves it."""
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["scenario.seed=5", "scenario.pair=0"])
    result = sephyr.solve(config)
    assert result.success and result.iterations < 20


def test_a_single_interval_solves():
    """N = 1: per-row bounds of a one-column variable block (found by the config fuzzer)."""
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["transcription.N=1"]))
    assert len(result.controls) == 1 and result.status


def test_an_absent_qp_backend_gets_no_suggestion():
    """'gurobi' is a real qpsolvers backend, just not installed: no 'did you mean'."""
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.solve(
            sephyr.load_config(
                ROOT / "examples" / "holonomic.toml", ['hyperplanes.collision_free={backend="qp", solver="gurobi"}']
            )
        )
    assert "qpsolvers backend 'gurobi' is not installed" in str(info.value) and "did you mean" not in str(info.value)
