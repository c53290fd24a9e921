"""Build once, solve many: a reused planner gives the very result of a fresh build."""

from __future__ import annotations

import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from sephyr.errors import ConfigError
from sephyr.shapes import Box, Circle

HOLONOMIC = ROOT / "examples" / "holonomic.toml"


def same_solution(a: sephyr.Result, b: sephyr.Result) -> None:
    """Bit for bit: the same iterates, hence the same trajectory, objective, counts and certificate."""
    assert (a.status, a.iterations, a.n_ls, a.n_qp, a.n_qp_fallback) == (
        b.status,
        b.iterations,
        b.n_ls,
        b.n_qp,
        b.n_qp_fallback,
    )
    assert a.trajectory == b.trajectory
    assert a.controls == b.controls
    assert a.objective == b.objective
    assert a.min_clearance == b.min_clearance and a.min_clearance_continuous == b.min_clearance_continuous
    assert a.active_hyperplanes == b.active_hyperplanes


@pytest.mark.slow
@pytest.mark.parametrize("formulation", ["decoupled", "coupled"])
def test_cached_planner_equals_fresh_build(formulation):
    """Cases that differ in scene data only (seed, pair) share one build and give the fresh results."""
    cache = sephyr.PlannerCache()
    cases = [(1, 2), (0, 3), (4, 7), (1, 2)]  # the last repeats the first: no state survives a solve
    for seed, pair in cases:
        config = sephyr.load_config(
            HOLONOMIC, [f'formulation.name="{formulation}"', f"scenario.seed={seed}", f"scenario.pair={pair}"]
        )
        reused = cache.solve(config)
        fresh = sephyr.solve(config)
        same_solution(reused, fresh)
        assert reused.config == fresh.config and reused.scene == fresh.scene
    assert cache.builds == 1


def test_cache_builds_one_planner_per_obstacle_layout():
    cache = sephyr.PlannerCache()
    for m in (1, 2, 1):
        cache.solve(sephyr.load_config(HOLONOMIC, [f"scenario.obstacles={m}"]))
    assert cache.builds == 2
    cache.solve(sephyr.load_config(HOLONOMIC, ["scenario.obstacles=1", "transcription.N=20"]))  # another structure
    assert cache.builds == 3


def test_planner_scene_arguments_equal_an_explicit_config():
    """start/goal/obstacles handed to solve() == the same scene written as an explicit config."""
    obstacles = [Box([5.0, 5.0], [1.0, 2.0]), Circle([2.0, 6.0], 0.5)]
    base = scene_config([o.to_config() for o in obstacles])
    planner = sephyr.Planner(base)
    moved = [Box([4.0, 5.0], [2.0, 1.0]), Circle([6.0, 3.0], 0.8)]
    reused = planner.solve(start=[0.5, 9.0], goal=[9.0, 0.5], obstacles=moved)
    config = scene_config([o.to_config() for o in moved], start=(0.5, 9.0), goal=(9.0, 0.5))
    fresh = sephyr.solve(config)
    same_solution(reused, fresh)
    assert reused.success and reused.scene == fresh.scene
    assert (
        reused.config["scenario"] == sephyr.load_config(config).data["scenario"]
    )  # the result says which scene it solved


def test_planner_refuses_another_structure():
    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    with pytest.raises(ConfigError, match="does not match the built structure"):
        planner.solve(obstacles=[Circle([5.0, 5.0], 1.0)])  # one circle instead of four rectangles
    with pytest.raises(ConfigError, match=r"scenario\.goal"):
        planner.solve(goal=[1.0, 2.0, 3.0])


def test_warm_start_from_the_previous_result():
    """Re-planning: a warm start replaces the straight line; from the previous optimum it ends no worse.

    (Better, in fact: the initial hyperplanes along the optimum no longer hold
    the trajectory back as those of the straight line did.  A primal warm
    start does not cut Ipopt's iterations: its barrier starts at mu_init again.)
    """
    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    first = planner.solve()
    again = planner.solve(warm_start=first)
    assert again.success
    assert again.objective <= first.objective * (1 + 1e-9)
    x0 = planner.ocp.state_values(planner.ocp.nlp.bounds()["x0"])
    np.testing.assert_array_equal(x0, np.asarray(first.trajectory).T)
    guess = sephyr.InitialGuess(np.asarray(first.trajectory).T)  # states only: controls follow from them
    assert planner.solve(warm_start=guess).success
    with pytest.raises(ConfigError, match="warm_start"):
        planner.solve(warm_start=sephyr.InitialGuess(np.zeros((2, 5))))


@pytest.mark.slow
def test_ur5_planner_new_goal_equals_fresh_build():
    """The arm: the goal is an NLP parameter; another goal on a built planner == a fresh build for it."""
    sampled = sephyr.Planner(
        sephyr.load_config(ROOT / "examples" / "ur5.toml", ["scenario.obstacles=2"])
    ).scene.to_dict()

    def explicit(goal) -> dict:
        return {"name": "explicit", "start": sampled["start"], "goal": list(goal), "obstacles": sampled["obstacles"]}

    base = sephyr.load_config(ROOT / "examples" / "ur5.toml").to_dict()
    planner = sephyr.Planner({**base, "scenario": explicit(sampled["goal"])})
    assert planner.solve().success
    goal = np.asarray(sampled["goal"]) + np.array([0.0, 0.05, -0.05])
    reused = planner.solve(goal=goal)
    fresh = sephyr.solve({**base, "scenario": explicit(goal.tolist())})
    same_solution(reused, fresh)


@pytest.mark.parametrize("example", ["holonomic.toml", "ur5.toml"])
def test_buffered_vertices_equal_the_vertex_map(example):
    """The update's hot path (one compiled function of z, through a FunctionBuffer) == the plain map, and it copies."""
    planner = sephyr.Planner(sephyr.load_config(ROOT / "examples" / example))
    ocp = planner.ocp
    ocp.load(planner.scene)
    vertices_at = ocp.vertex_evaluator()
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = ocp.nlp.bounds()["x0"] + rng.normal(scale=0.1, size=ocp.nlp.n_variables)
        first = vertices_at(z)
        np.testing.assert_array_equal(first, ocp.sample_vertices(ocp.state_values(z)))
        vertices_at(z + 1.0)
        np.testing.assert_array_equal(
            first, ocp.sample_vertices(ocp.state_values(z))
        )  # not overwritten by the next call


def test_solver_timings_are_per_solve():
    """A built solver's CasADi timers add up over solves; each result reports its own solve's share."""
    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    for _ in range(3):
        result = planner.solve()
        assert 0 < result.solver_stats["t_wall_callback"] < result.wall_time_s
        assert 0 < result.solver_stats["t_wall_nlp_g"] < result.wall_time_s


@pytest.mark.parametrize("mode", [[], ["--warm"]])
def test_replanning_example_runs(mode):
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "replanning.py"), "--steps", "3", *mode],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("Solve_Succeeded") == 4 and "built once" in out.stdout


def test_results_own_their_config():
    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    first, second = planner.solve(), planner.solve()
    first.config["robot"]["radius"] = 99.0
    assert second.config["robot"]["radius"] == 0.2 and planner.solve().config["robot"]["radius"] == 0.2


def test_threads_sharing_a_planner_wait_for_each_other_and_get_the_sequential_results():
    """Two threads on one planner crashed the process (exit 139) before the planner held a lock."""
    import threading

    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    starts = [[0.5, 0.5], [1.0, 4.5], [0.5, 1.5], [1.5, 0.5]]
    sequential = [planner.solve(start=s) for s in starts]
    results: dict[int, sephyr.Result] = {}

    def work(i: int) -> None:
        results[i] = planner.solve(start=starts[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(starts))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, expected in enumerate(sequential):
        same_solution(results[i], expected)
    cache = sephyr.PlannerCache()
    configs = [sephyr.load_config(HOLONOMIC, [f"scenario.pair={k}"]) for k in range(3)]
    shared = [None] * 3

    def cached(k: int) -> None:
        shared[k] = cache.solve(configs[k])

    threads = [threading.Thread(target=cached, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(3):
        same_solution(shared[k], sephyr.Planner(configs[k]).solve())


@pytest.mark.parametrize(
    ("arguments", "fragment"),
    [
        ({"start": "ab"}, "start: got 'ab'"),
        ({"start": [True, False]}, "start: got [True, False]"),
        ({"goal": [[1.0, 2.0]]}, "goal: got an array of shape (1, 2)"),
        ({"obstacles": [1, 2, 3, 4]}, "obstacles[0]: got 1"),
        ({"obstacles": "boxes"}, "obstacles: got str"),
        ({"scene": "a scene"}, "scene: got str"),
    ],
)
def test_planner_solve_refuses_what_is_not_a_scene(arguments, fragment):
    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    with pytest.raises(ConfigError) as info:
        planner.solve(**arguments)
    assert fragment in str(info.value)


def test_obstacles_beyond_the_coordinate_limit_are_refused_however_they_were_made():
    from sephyr.shapes import GeometryError
    from sephyr.shapes.shapes import _rebuild

    planner = sephyr.Planner(sephyr.load_config(HOLONOMIC))
    with pytest.raises(GeometryError, match="magnitude above"):
        planner.scene.obstacles[0].transformed(np.eye(2), [1e300, 0.0])
    far = [_rebuild(o, o.vertices + 1e300) for o in planner.scene.obstacles]  # bypassing every constructor
    with pytest.raises(ConfigError, match=r"obstacles\[0\]: a box reaching 1e\+300 m"):
        planner.solve(obstacles=far)
