"""The closed loop (`sephyr mpc`): goal reached, every executed motion clear of the moving obstacles by Coal."""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from sephyr.motion import MOTION_KEYS, motion_from_config
from sephyr.mpc import MPCResult, RecedingHorizon, run_mpc
from sephyr.nlp import SolverOutput
from sephyr.plugins.robots.holonomic2d import Holonomic2D
from sephyr.shapes import shape_from_config

coal_reference = pytest.importorskip("coal_reference")
MOVING = ROOT / "examples" / "moving.toml"


def executed_clearance(result: MPCResult, refine: int = 10) -> float:
    """Coal's distance of the executed motion (straight between recorded states: ṗ = v) to the obstacles where they
    really are (the result's ``world``: the true motions)."""
    radius = result.config["robot"]["radius"]
    states, times = np.asarray(result.states), np.asarray(result.times)
    fine_t = np.linspace(times[0], times[-1], (len(times) - 1) * refine + 1)
    fine = np.column_stack([np.interp(fine_t, times, states[:, i]) for i in range(2)])
    best = np.inf
    for i, table in enumerate(result.world["obstacles"]):
        shape = shape_from_config({k: v for k, v in table.items() if k not in MOTION_KEYS}, f"o{i}")
        motion = motion_from_config(table, f"o{i}", 2)
        shifts = motion.displacement(fine_t) if motion else np.zeros_like(fine)
        for p, s in zip(fine, shifts, strict=True):
            moved = shape.vertices + s
            best = min(
                best, coal_reference.signed_distance(p[None], radius, "point", moved, shape.inflation, shape.core)
            )
    return best


@pytest.fixture(scope="module")
def loop() -> MPCResult:
    return run_mpc(sephyr.load_config(MOVING))


def test_the_closed_loop_reaches_the_goal_without_ever_touching_an_obstacle(loop):
    assert loop.success and loop.status == "goal_reached", loop.summary()
    assert np.linalg.norm(np.asarray(loop.states[-1]) - np.asarray(loop.scene["goal"])) <= 0.05
    assert loop.min_clearance > 0
    assert executed_clearance(loop) >= -1e-6  # independent of sephyr's own check, between samples too
    # a shrinking plan's intervals are shorter than the period (its first interval): a piece per interval crossed
    assert len(loop.controls) == len(loop.states) - 1 > len(loop.steps)


def test_the_robot_dodges_where_the_straight_line_would_be_hit(loop):
    y = np.asarray(loop.states)[:, 1]
    assert np.abs(y - y[0]).max() > 0.3


def test_every_step_is_recorded_with_its_solve_and_clearance(loop):
    step = loop.steps[3]
    keys = {"index", "time", "status", "iterations", "rounds", "solve_time_s", "step_time_s", "clearance", "horizon"}
    assert set(step) >= keys
    # a shrinking horizon: 10 s first, then what is left of it; one period (the first plan's interval) per step
    assert [s["time"] for s in loop.steps] == pytest.approx(0.5 * np.arange(len(loop.steps)))
    assert all(s["horizon"] == pytest.approx(10.0 - s["time"]) for s in loop.steps)
    assert loop.times[-1] == pytest.approx(10.0)  # arrives when first planned
    timing = loop.timing()
    assert timing["resolves"] == len(loop.steps) - 1
    assert timing["p99_solve_ms"] >= timing["median_solve_ms"] > 0


def test_warm_starts_cut_the_sqp_iterations():
    sets = ['solver.name="sqpmethod"', 'solver.qpsol="hpipm"', "mpc.steps=30"]
    warm = run_mpc(sephyr.load_config(MOVING, sets))
    cold = run_mpc(sephyr.load_config(MOVING, [*sets, "mpc.warm_start=false"]))
    median = lambda r: statistics.median(s["iterations"] for s in r.steps[1:])  # noqa: E731
    assert median(warm) <= 3
    assert median(warm) < median(cold)


@pytest.mark.parametrize("solver", ["fatrop", "ipopt", "sqpmethod"])
def test_a_receding_horizon_arrives_when_first_planned_and_every_plan_rests_at_the_goal(solver):
    """The receding horizon keeps the full 10 s, must reach the goal by the first plan's time and rest there to its
    end (zero controls): the loop arrives at 10 s, as the shrinking one does (it used to reach the goal at 52 s),
    and every plan it followed sits at the goal from its rest on."""
    sets = [f'solver.name="{solver}"', 'mpc.horizon="receding"']
    receding = run_mpc(sephyr.load_config(MOVING, sets))
    assert receding.success, receding.summary()
    assert receding.times[-1] == pytest.approx(10.0)
    assert all(s["horizon"] == 10.0 for s in receding.steps)
    goal = np.asarray(receding.scene["goal"])
    for step in (s for s in receding.steps[1:] if s["followed"] == "new plan"):
        assert step["rest_from"] == pytest.approx(max(10.0, step["time"] + 0.5))
        # the plan from where the robot was: samples every 0.5 s after the step's time; those at or after the rest
        at = step["time"] + 0.5 * np.arange(len(step["plan"]))
        resting = np.asarray(step["plan"])[at >= step["rest_from"] - 1e-9]
        assert len(resting) and np.abs(resting - goal).max() < 1e-6
    assert executed_clearance(receding) >= -1e-6


def test_following_an_earlier_plan_under_a_shrinking_horizon_keeps_that_plans_clock():
    """A failed re-plan keeps the last certified plan, whose time steps are its own horizon's, not the new one's.

    Eight crossing rectangles (seed 23), each re-plan from the last plan's shifted planes: 5 of Fatrop's re-plans
    fail (measured; 1 with the planes classified along the shifted plan, the default) and the robot follows the
    plan before. Checked by Coal on the executed states at their times (this caught the executed
    motion being replayed on the new horizon's clock: a 7 cm "penetration" of a motion that was clear).
    """
    sets = ["scenario.seed=23", "scenario.obstacles=8", 'solver.name="fatrop"', 'mpc.warm_planes="shifted"']
    config = sephyr.load_config(MOVING, sets)
    result = run_mpc(config)
    assert sum(s["followed"] == "previous plan" for s in result.steps) >= 3
    assert result.status == "goal_reached" and result.min_clearance >= 0.0
    assert executed_clearance(result) >= -1e-6
    times = np.asarray(result.times)
    assert np.all(np.diff(times) > 0)


def test_a_solve_with_its_own_horizon_is_a_fresh_build_with_that_horizon():
    planner = sephyr.Planner(sephyr.load_config(MOVING))
    shorter = planner.solve(horizon=8.0)
    fresh = sephyr.Planner(sephyr.load_config(MOVING, ["transcription.horizon=8.0"])).solve()
    assert shorter.trajectory == fresh.trajectory and shorter.objective == fresh.objective
    assert shorter.config["transcription"]["horizon"] == 8.0 and shorter.times[-1] == pytest.approx(8.0)
    assert planner.solve().times[-1] == pytest.approx(10.0)  # the next solve is the config's again


def test_a_solve_that_rests_from_a_time_holds_its_controls_at_zero_from_the_next_sample_then_lets_go():
    # Ipopt: the solve after is bit for bit the one before (Fatrop's differs by 3e-6 m after a solve with
    # fixed controls: it keeps some state of its own between solves)
    planner = sephyr.Planner(sephyr.load_config(MOVING, ['solver.name="ipopt"']))
    free = planner.solve()
    rested = planner.solve(rest_from=6.2)  # samples every 0.5 s: at rest from 6.5 s, sample 13
    assert rested.success, rested.reason
    controls, states = np.asarray(rested.controls), np.asarray(rested.trajectory)
    assert np.all(controls[13:] == 0.0) and np.abs(controls[12]).max() > 1e-3
    assert np.abs(states[13:] - np.asarray(rested.scene["goal"])).max() < 1e-6  # at the goal from 6.5 s
    assert rested.objective > free.objective  # the same motion in 6.5 s instead of 10 costs more
    assert rested.config["transcription"]["rest_from"] == 6.2  # the result reproduces:
    assert sephyr.Planner(sephyr.load_config(rested.config)).solve().trajectory == rested.trajectory
    again = planner.solve()  # the bounds are the transcription's again
    assert again.trajectory == free.trajectory and again.objective == free.objective
    for bad in (-1.0, 10.5, float("nan"), "6", True):
        with pytest.raises(sephyr.ConfigError) as info:
            planner.solve(rest_from=bad)
        assert info.value.key == "rest_from"


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (["transcription.rest_from=12.0"], "horizon of 10 s"),
        (["transcription.rest_from=5.0", "transcription.free_time=true"], "free final time"),
    ],
)
def test_a_rest_outside_the_fixed_horizon_is_refused_naming_the_key(sets, words):
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.Planner(sephyr.load_config(MOVING, sets))
    assert info.value.key.endswith("rest_from") and words in str(info.value)


def test_a_waypoint_a_later_re_plan_puts_inside_an_interval_is_refused_when_the_loop_starts_not_at_that_step():
    """On the first grid (0.5 s) the box bends at a sample; the shrinking horizon's second grid (from 0.3 s, steps
    of 0.485 s) has it inside an interval, which the coupled formulation's swept rows cannot hold: refused when the
    loop is built, naming the step. The decoupled formulation takes it, and the loop runs to the goal."""
    box = {"shape": "box", "center": [2.0, 1.5], "size": [0.4, 0.4], "waypoints": [[0.0, 0.0, 0.0], [5.0, 0.0, -1.0]]}
    config = scene_config([box], start=(0.0, 0.0), goal=(4.0, 0.0))
    config["transcription"] = {"name": "multiple_shooting", "N": 20, "horizon": 10.0}
    config["mpc"] = {"period": 0.3}
    config["formulation"] = {"name": "coupled"}
    with pytest.raises(sephyr.ConfigError) as info:
        RecedingHorizon(sephyr.load_config(config))
    assert info.value.key == "scenario.obstacles[0].waypoints" and "t = 0.3 s (step 1)" in str(info.value)
    config["formulation"] = {"name": "decoupled"}
    result = run_mpc(sephyr.load_config(config))
    assert result.success, result.summary()
    assert executed_clearance(result) >= -1e-6


@pytest.mark.parametrize("qpsol", ["hpipm", "qpoases"])
def test_real_time_iterations_take_one_qp_a_re_plan_and_follow_only_certified_motions(qpsol):
    sets = ['solver.name="sqpmethod"', f'solver.qpsol="{qpsol}"', "mpc.real_time=true"]
    result = run_mpc(sephyr.load_config(MOVING, sets))
    assert result.success and result.times[-1] == pytest.approx(10.0), result.summary()
    first, *rest = result.steps
    assert not first["real_time"] and all(s["real_time"] and s["iterations"] == 1 for s in rest)
    assert all(s["followed"] == "new plan" or not s["success"] for s in result.steps)
    assert executed_clearance(result) >= -1e-6
    assert result.proven_clearance >= -1e-6  # every plan followed was proved at every instant


def test_real_time_iterations_through_daqp_after_a_first_plan_through_hpipm_reach_the_goal():
    sets = ['solver.name="sqpmethod"', 'solver.qpsol="hpipm"', 'solver.real_time_qpsol="daqp"', "mpc.real_time=true"]
    result = run_mpc(sephyr.load_config(MOVING, sets))
    assert result.success and result.times[-1] == pytest.approx(10.0), result.summary()
    assert all(s["real_time"] and s["iterations"] == 1 and s["preparation_time_s"] > 0 for s in result.steps[1:])
    assert executed_clearance(result) >= -1e-6


def test_ipopt_warm_started_from_the_previous_plans_multipliers_takes_at_most_half_the_cold_iterations():
    median = lambda r: statistics.median(s["iterations"] for s in r.steps[1:])  # noqa: E731
    loops = {
        name: run_mpc(sephyr.load_config(MOVING, ['solver.name="ipopt"', *sets]))
        for name, sets in {
            "duals": [],
            "primal": ["mpc.warm_duals=false"],
            "cold": ["mpc.warm_start=false"],
        }.items()
    }
    assert all(loop.success for loop in loops.values())
    assert all(s["warm_duals"] for s in loops["duals"].steps[1:]) and not loops["duals"].steps[0]["warm_duals"]
    assert not any(s["warm_duals"] for s in loops["primal"].steps)
    assert median(loops["duals"]) <= 0.5 * median(loops["cold"])  # measured: 5 against 12 (primal alone: 10)
    assert median(loops["duals"]) < median(loops["primal"])
    assert executed_clearance(loops["duals"]) >= -1e-6


def test_re_plans_start_from_the_planes_their_solver_prefers():
    """``mpc.warm_planes = "auto"`` is the solver plugin's choice: Ipopt's dual warm start keeps the shifted planes
    (their rows' multipliers come along), Fatrop classifies afresh along the shifted plan, which saves it
    iterations (measured on this example: a median 7 against 14)."""
    median = lambda r: statistics.median(s["iterations"] for s in r.steps[1:])  # noqa: E731
    loops = {
        (solver, planes): run_mpc(
            sephyr.load_config(MOVING, [f'solver.name="{solver}"', f'mpc.warm_planes="{planes}"'])
        )
        for solver in ("fatrop", "ipopt")
        for planes in ("auto", "classified", "shifted")
    }
    assert all(loop.success for loop in loops.values())
    for solver, chosen in (("fatrop", "classified"), ("ipopt", "shifted")):
        np.testing.assert_array_equal(loops[solver, "auto"].states, loops[solver, chosen].states)
        other = "shifted" if chosen == "classified" else "classified"
        assert not np.array_equal(loops[solver, "auto"].states, loops[solver, other].states)
    assert median(loops["fatrop", "classified"]) < median(loops["fatrop", "shifted"])
    assert median(loops["ipopt", "shifted"]) < median(loops["ipopt", "classified"])


def test_a_solver_plugin_with_a_warm_planes_it_cannot_mean_is_refused_when_the_loop_starts(monkeypatch):
    from sephyr.errors import PluginError
    from sephyr.plugins.solvers.fatrop import Fatrop

    monkeypatch.setattr(Fatrop, "warm_planes", "previous")
    with pytest.raises(PluginError, match="warm_planes is 'previous'"):
        sephyr.RecedingHorizon(sephyr.load_config(MOVING, ['solver.name="fatrop"']))
    sephyr.RecedingHorizon(sephyr.load_config(MOVING, ['solver.name="fatrop"', 'mpc.warm_planes="shifted"']))


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_a_solve_from_an_optimum_and_its_multipliers_stays_there(solver):
    planner = sephyr.Planner(sephyr.load_config(MOVING, [f'solver.name="{solver}"']))
    first = planner.solve()
    guess = sephyr.InitialGuess(
        np.asarray(first.trajectory).T, np.asarray(first.controls).T, None, planner.final_normals, planner.final_duals
    )
    again = planner.solve(warm_start=guess)
    assert again.success and again.objective == pytest.approx(first.objective, rel=1e-6)
    if solver == "ipopt":  # it takes them back
        assert again.solver_stats["warm_duals"] and again.iterations <= 3 < first.iterations
    else:  # Fatrop has no dual warm start: they are left out, and said so by their absence
        assert planner.final_duals is not None and "warm_duals" not in again.solver_stats


@pytest.mark.parametrize("duals", [[1.0, 2.0], {"lam_x0": np.zeros(3), "lam_g0": np.zeros(3)}, {}])
def test_multipliers_of_another_shape_are_refused_naming_the_key(duals):
    planner = sephyr.Planner(sephyr.load_config(MOVING, ['solver.name="ipopt"']))
    first = planner.solve()
    with pytest.raises(sephyr.ConfigError) as info:
        planner.solve(warm_start=sephyr.InitialGuess(np.asarray(first.trajectory).T, duals=duals))
    assert info.value.key == "warm_start.duals"


def test_a_real_time_iterates_preparation_leaves_the_plan_and_planes_of_one_sqp_iteration_that_updates_them():
    """The hyperplane update a real-time iteration leaves for after the solve (the preparation of the next
    re-plan) is the one an sqpmethod iteration's callback runs: the same plan and planes, bit for bit."""
    real_time = sephyr.Planner(sephyr.load_config(MOVING, ['solver.name="sqpmethod"']))
    calling_back = sephyr.Planner(
        sephyr.load_config(MOVING, ['solver.name="sqpmethod"', "solver.rounds=1", "solver.options={max_iter=1}"])
    )
    first = real_time.solve()
    rng = np.random.default_rng(3)
    states = np.asarray(first.trajectory).T
    states[:2, 1:-1] += rng.uniform(-0.05, 0.05, (2, states.shape[1] - 2))  # off the optimum: the step moves
    guess = sephyr.InitialGuess(states, np.asarray(first.controls).T, None, real_time.final_normals)
    prepared = real_time.solve(warm_start=guess, real_time=True)
    called_back = calling_back.solve(warm_start=guess)
    assert prepared.solver_stats["real_time"] and prepared.solver_stats["t_preparation_s"] > 0
    assert "t_preparation_s" not in called_back.solver_stats and prepared.iterations == called_back.iterations == 1
    assert np.array_equal(prepared.trajectory, called_back.trajectory)
    assert np.array_equal(real_time.final_normals, calling_back.final_normals)
    assert not np.array_equal(real_time.final_normals, guess.normals)  # the update did move them
    assert prepared.hyperplanes["n_updates"] == called_back.hyperplanes["n_updates"] == 1


def test_a_real_time_iterate_is_a_plan_only_where_its_states_are_a_motion():
    planner = sephyr.Planner(sephyr.load_config(MOVING, ['solver.name="sqpmethod"']))
    planner.solve()  # loads the scene: its straight-line guess is a motion (ṗ = v, from start to goal)
    nlp = planner.ocp.nlp
    x = nlp.bounds()["x0"]
    motion_rows = nlp.constraint_blocks["goal"].start + nlp.constraint_blocks["goal"].size  # the transcription's
    motion = ca.Function("g", [nlp.x, nlp.p], [nlp.g[:motion_rows]])

    def g(z):  # the collision rows past them: zero (their planes are live values, judged by exact geometry instead)
        return np.concatenate([np.asarray(motion(z, nlp.parameter_values())).ravel(), np.zeros(nlp.n_constraints)])

    unconverged = SolverOutput(x, 1.0, g(x), False, "Maximum_Iterations_Exceeded", 1, 0.001)
    verdict = planner._iterate_verdict(unconverged)
    assert verdict.success and verdict.status == "real_time_iterate" and verdict.stats["motion_violation"] < 1e-9
    broken = x.copy()
    broken[nlp.variable_blocks["X"].start + 10] += 0.01  # a state off its dynamics
    verdict = planner._iterate_verdict(
        SolverOutput(broken, 1.0, g(broken), False, "Maximum_Iterations_Exceeded", 1, 0.001)
    )
    assert not verdict.success and "no motion" in verdict.reason
    assert verdict.stats["motion_violation"] == pytest.approx(0.01)


@pytest.mark.parametrize(
    ("sets", "key"),
    [(['solver.name="fatrop"'], "solver.name"), (['solver.name="sqpmethod"', "mpc.warm_start=false"], "mpc.real_time")],
)
def test_real_time_iterations_without_a_real_time_solver_or_warm_start_are_refused_at_the_start(sets, key):
    with pytest.raises(sephyr.ConfigError) as info:
        RecedingHorizon(sephyr.load_config(MOVING, [*sets, "mpc.real_time=true"]))
    assert info.value.key == key


def test_a_receding_horizon_is_refused_for_a_robot_that_zero_controls_do_not_hold_still():
    class Drifting(Holonomic2D):  # a current pushes it along x
        def dynamics(self, x, u):
            return u + np.array([0.1, 0.0])

    scene = sephyr.Planner(sephyr.load_config(MOVING)).scene
    RecedingHorizon._check_rest(Holonomic2D(), scene)
    with pytest.raises(sephyr.ConfigError) as info:
        RecedingHorizon._check_rest(Drifting(), scene)
    assert info.value.key == "mpc.horizon" and "shrinking" in str(info.value)


def test_a_horizon_for_a_free_time_transcription_is_refused():
    planner = sephyr.Planner(sephyr.load_config(ROOT / "examples" / "ur5.toml"))
    with pytest.raises(sephyr.ConfigError) as info:
        planner.solve(horizon=1.0)
    assert info.value.key == "horizon" and "free_time" in str(info.value)


DISTURBED = ["mpc.state_noise=0.02", 'mpc.prediction="constant_velocity"', "mpc.obstacle_walk=0.1"]


@pytest.mark.parametrize("seed", [3, 4])
def test_noise_and_mispredicted_obstacles_are_judged_against_the_truth(seed):
    """Execution noise and obstacles on a random walk the planner only extrapolates: the executed motion is checked
    against the true obstacles, and Coal agrees with the loop's verdict; nothing is claimed proved."""
    result = run_mpc(sephyr.load_config(MOVING, [*DISTURBED, f"mpc.seed={seed}"]))
    truth = executed_clearance(result)
    assert (result.status == "collision") == (truth < -1e-6), (result.status, truth)
    assert result.min_clearance == pytest.approx(truth, abs=0.02)  # both sample the motion (10 sub-steps a period)
    assert math.isnan(result.proven_clearance)
    assert result.world["obstacles"] != result.scene["obstacles"]  # the walk is recorded: the truth checked
    assert any(s["drift"] > 0 for s in result.steps)
    again = run_mpc(sephyr.load_config(MOVING, [*DISTURBED, f"mpc.seed={seed}"]))
    assert again.states == result.states  # seeded


BOUNDED = ['mpc.disturbance="bounded"', *DISTURBED]


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_bounded_disturbances_and_a_margin_that_covers_them_never_touch_the_true_obstacles(seed):
    """Noise within ±2 cm per axis and velocity changes within ±0.1 m/s a period, extrapolated: a period moves
    the robot at most 0.028 m from its plan and an obstacle at most 0.071 m from its prediction, so plans that
    keep 0.1 m (certify.margin) execute clear, by Coal too, and a loop left with no such plan or hold stops before
    the period; without the margin nothing is promised."""
    result = run_mpc(sephyr.load_config(MOVING, [*BOUNDED, "certify.margin=0.1", f"mpc.seed={seed}"]))
    bound = 0.02 * math.sqrt(2) + 0.1 * math.sqrt(2) * 0.5
    assert result.safety == {"disturbance": "bounded", "bound": pytest.approx(bound), "margin": 0.1, "guaranteed": True}
    assert result.status in ("goal_reached", "no_safe_action"), result.summary()
    assert executed_clearance(result) >= -1e-6 and result.min_clearance >= -1e-6
    assert all(s["drift"] <= 0.02 * math.sqrt(2) + 1e-12 for s in result.steps if "drift" in s)
    bare = run_mpc(sephyr.load_config(MOVING, [*BOUNDED, f"mpc.seed={seed}"]))
    assert bare.safety["guaranteed"] is False and bare.safety["margin"] == 0.0
    normal = RecedingHorizon(sephyr.load_config(MOVING, DISTURBED))
    assert normal.safety == {"disturbance": "normal", "bound": math.inf, "margin": 0.0, "guaranteed": False}
    unproved = RecedingHorizon(
        sephyr.load_config(MOVING, [*BOUNDED, "certify.margin=0.1", 'certify.between_samples="warn"'])
    )
    assert unproved.safety["guaranteed"] is False  # plans only sampled between samples promise nothing


def test_constant_velocity_prediction_of_constant_velocity_obstacles_is_the_truth(loop):
    predicted = run_mpc(sephyr.load_config(MOVING, ['mpc.prediction="constant_velocity"']))
    assert predicted.success and len(predicted.steps) == len(loop.steps)
    assert np.abs(np.asarray(predicted.states) - np.asarray(loop.states)).max() < 1e-6


@pytest.mark.parametrize("seed", [0, 1])
def test_a_random_walk_the_planner_knows_exactly_is_never_touched_and_its_plans_proofs_hold(seed):
    """The walk bends the obstacles' paths every period, inside the shrinking plans' intervals: the decoupled
    formulation takes the bends, so the robot, executing its certified plans exactly, never touches the true
    obstacles (Coal), and the plans' proofs cover what was executed."""
    result = run_mpc(sephyr.load_config(MOVING, ["mpc.obstacle_walk=0.1", f"mpc.seed={seed}"]))
    assert result.status in ("goal_reached", "no_safe_plan"), result.summary()
    assert any("waypoints" in o for o in result.world["obstacles"])
    assert executed_clearance(result) >= -1e-6
    assert result.proven_clearance >= -1e-6


def test_with_no_plan_it_can_trust_the_robot_holds_still_and_that_too_is_certified_against_the_true_obstacles():
    """Noise and a walk the planner only extrapolates (m = 4, seed 3, re-plans from the shifted planes; measured):
    a re-plan fails, and the plan left would meet an obstacle as predicted now, so the robot stands still for a
    period (zero controls, moved by the noise only); what it executed is judged against the true obstacles as any
    motion, by Coal too."""
    sets = ["mpc.state_noise=0.02", 'mpc.prediction="constant_velocity"', "mpc.obstacle_walk=0.1"]
    sets.append('mpc.warm_planes="shifted"')  # with the planes classified afresh that re-plan succeeds
    result = run_mpc(sephyr.load_config(MOVING, [*sets, "scenario.obstacles=4", "scenario.seed=3", "mpc.seed=3"]))
    holds = [s for s in result.steps if s["followed"] == "hold"]
    assert holds, [s["followed"] for s in result.steps]
    times, controls = np.asarray(result.times), np.asarray(result.controls)
    for step in holds:
        piece = int(np.argmin(np.abs(times - step["time"])))  # the piece that starts when the step does
        assert np.all(controls[piece] == 0.0) and times[piece + 1] - times[piece] == pytest.approx(0.5)
        assert np.isnan(step["proven_clearance"])
    assert executed_clearance(result) == pytest.approx(result.min_clearance, abs=1e-6)
    assert math.isnan(result.proven_clearance)  # nothing is claimed of a world that left the plans


def test_a_first_plan_whose_goal_a_walk_known_exactly_blocks_is_a_failed_plan_not_bad_input():
    # m = 4, seed 10 (found by benchmarks/mpc.py, which stopped on the ConfigError): by the first plan's end the
    # walk has put an obstacle on the goal, which the config's own scene keeps clear
    sets = ["mpc.obstacle_walk=0.1", "scenario.obstacles=4", "scenario.seed=10", "mpc.seed=10", "mpc.steps=1"]
    result = run_mpc(sephyr.load_config(MOVING, sets))
    assert result.status == "no_safe_plan" and result.steps[0]["status"] == "endpoint_in_collision"


def test_a_random_walk_known_exactly_is_refused_at_the_start_by_the_coupled_formulation():
    with pytest.raises(sephyr.ConfigError) as info:
        RecedingHorizon(sephyr.load_config(MOVING, ["mpc.obstacle_walk=0.1", 'formulation.name="coupled"']))
    assert info.value.key.endswith(".waypoints") and "step" in str(info.value)


def test_two_intervals_per_plan():
    result = run_mpc(
        sephyr.load_config(MOVING, ["mpc.period=0", "mpc.apply=2", "mpc.steps=5", 'mpc.horizon="receding"'])
    )
    assert result.status == "step_budget_exhausted"
    assert len(result.controls) == 2 * len(result.steps) == 10  # a piece per interval executed
    assert result.times[-1] == pytest.approx(5.0)


@pytest.mark.parametrize("period", [0.3, 0.8])
def test_a_period_across_and_within_intervals_arrives_on_time(period):
    """A control period that is not a whole number of intervals: each step executes the plan for that long (the
    pieces between its samples recorded), re-plans, and the shrinking horizon arrives when first planned (10 s),
    within one period; the executed motion is clear by Coal between every recorded state."""
    result = run_mpc(sephyr.load_config(MOVING, [f"mpc.period={period}"]))
    assert result.success, result.summary()
    steps = np.array([s["time"] for s in result.steps])
    assert steps == pytest.approx(period * np.arange(len(steps)))
    assert abs(result.times[-1] - 10.0) <= period + 1e-9
    assert len(result.controls) == len(result.states) - 1 >= len(result.steps)
    assert executed_clearance(result) >= -1e-6
    # the pieces chain: each control moves the robot from one recorded state to the next (ṗ = v)
    states, times, controls = (np.asarray(a) for a in (result.states, result.times, result.controls))
    assert np.abs(states[:-1] + controls * np.diff(times)[:, None] - states[1:]).max() < 1e-6


def test_a_first_plan_that_fails_stops_the_loop_with_no_safe_plan():
    result = run_mpc(sephyr.load_config(MOVING, ['solver.name="ipopt"', "solver.options.max_iter=1"]))
    assert result.status == "no_safe_plan" and not result.success
    assert len(result.steps) == 1 and result.controls == []


def test_an_interrupt_keeps_the_steps_run_so_far(tmp_path):
    out = tmp_path / "loop.json"
    loop = RecedingHorizon(sephyr.load_config(MOVING))

    def stop_after_three(record):
        if record["index"] == 2:
            raise KeyboardInterrupt

    result = loop.run(out=out, progress=stop_after_three)
    assert result.status == "interrupted"
    written = json.loads(out.read_text())
    assert written["status"] == "interrupted" and len(written["steps"]) == 3


def test_an_arm_is_refused_with_the_reason():
    with pytest.raises(sephyr.ConfigError) as info:
        RecedingHorizon(sephyr.load_config(ROOT / "examples" / "ur5.toml", ["transcription.free_time=false"]))
    assert info.value.key == "mpc" and "state" in str(info.value)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "sephyr.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_the_cli_runs_the_loop_writes_it_and_plots_it(tmp_path):
    pytest.importorskip("matplotlib")
    out, plot = tmp_path / "loop.json", tmp_path / "loop.png"
    proc = run_cli("mpc", str(MOVING), "--set", "mpc.steps=4", "--out", str(out), "--plot", str(plot))
    assert proc.returncode == 1, proc.stderr  # the budget of 4 steps ends before the goal
    assert "step_budget_exhausted" in proc.stdout
    assert proc.stderr.count("step ") == 4  # one progress line per step
    assert json.loads(out.read_text())["status"] == "step_budget_exhausted"
    assert plot.stat().st_size > 0


def test_the_loop_animates_one_frame_per_plan(tmp_path):
    pytest.importorskip("matplotlib")
    from PIL import Image

    gif = tmp_path / "loop.gif"
    proc = run_cli("mpc", str(MOVING), "--set", "mpc.steps=3", "--animate", str(gif), "--quiet")
    assert proc.returncode == 1, proc.stderr
    with Image.open(gif) as movie:
        assert movie.format == "GIF" and movie.n_frames == 3


def test_an_animation_path_that_is_no_gif_exits_2_before_the_loop(tmp_path):
    proc = run_cli("mpc", str(MOVING), "--animate", str(tmp_path / "loop.mp4"))
    assert proc.returncode == 2 and "--animate" in proc.stderr and ".gif" in proc.stderr
    assert "step " not in proc.stderr


def test_a_mistyped_mpc_key_exits_2_with_a_suggestion():
    proc = run_cli("mpc", str(MOVING), "--set", "mpc.aply=2")
    assert proc.returncode == 2
    assert "mpc.aply" in proc.stderr and "apply" in proc.stderr


def _wait_for_steps(path, n: int, proc, limit: float = 240.0) -> dict:
    import time

    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        try:
            data = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            data = {}
        if len(data.get("steps", [])) >= n:
            return data
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} steps written in {limit} s")


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGKILL"])
def test_the_file_says_running_until_the_loop_ends_and_sigterm_ends_it_like_ctrl_c(tmp_path, signal_name):
    import signal

    out = tmp_path / "loop.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sephyr.cli", "mpc", str(MOVING), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        during = _wait_for_steps(out, 2, proc)
        assert during["status"] == "running" and not during["success"]  # was step_budget_exhausted
        proc.send_signal(getattr(signal, signal_name))
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    final = json.loads(out.read_text())
    if signal_name == "SIGKILL":  # nothing could run: the file still says the loop did not end
        assert proc.returncode == -9 and final["status"] == "running"
        return
    assert proc.returncode == 143 and final["status"] == "interrupted", stderr
    printed = [line for line in stderr.splitlines() if line.startswith("step ")]
    assert len(printed) == len(final["steps"])  # every step printed is in the file, and the other way round
    assert "interrupted after" in stdout


def test_an_error_mid_loop_writes_what_was_executed_and_says_error(tmp_path):
    out = tmp_path / "loop.json"
    loop = RecedingHorizon(sephyr.load_config(MOVING))
    solve = loop.planner.solve
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("a plugin's bug")
        return solve(*args, **kwargs)

    loop.planner.solve = failing
    with pytest.raises(RuntimeError, match="a plugin's bug"):
        loop.run(out=out)
    written = json.loads(out.read_text())
    assert written["status"] == "error" and "RuntimeError: a plugin's bug" in written["reason"]
    assert len(written["steps"]) == 2 and len(written["controls"]) == len(written["states"]) - 1 >= 2


def test_a_goal_tolerance_that_ends_the_loop_at_once_is_refused():
    with pytest.raises(sephyr.ConfigError, match=r"mpc.goal_tolerance: got 1e\+09, but the start is only"):
        RecedingHorizon(sephyr.load_config(MOVING, ["mpc.goal_tolerance=1e9"]))


def test_an_obstacle_that_bends_where_it_is_only_extrapolated_voids_the_bounded_guarantee():
    """A config's waypoint inside a period is a prediction error the bound does not count: not guaranteed."""
    box = {"shape": "box", "center": [2.0, 1.5], "size": [0.4, 0.4], "waypoints": [[0.0, 0.0, 0.0], [5.0, 0.0, -1.0]]}
    config = scene_config([box], start=(0.0, 0.0), goal=(4.0, 0.0))
    config["transcription"] = {"name": "multiple_shooting", "N": 20, "horizon": 10.0}
    config["certify"] = {"margin": 0.1}
    bounded = {"disturbance": "bounded", "state_noise": 0.02, "prediction": "constant_velocity"}
    assert RecedingHorizon(sephyr.load_config({**config, "mpc": bounded})).safety["guaranteed"] is False
    known = {**bounded, "prediction": "exact"}
    assert RecedingHorizon(sephyr.load_config({**config, "mpc": known})).safety["guaranteed"] is True
