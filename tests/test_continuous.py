"""The proof between samples: the robots' chord-deviation bounds and the proven clearance, against dense checks.

A bound is tested where it could fail: random motions (hypothesis draws the
seeds), each checked against exact geometry at hundreds of sub-steps per
interval.  Dense sampling only ever over-estimates the true minimum, so a
sound lower bound must lie below it.
"""

from __future__ import annotations

import functools
import tomllib

import numpy as np
import pytest
import sephyr
from conftest import ROOT, manager_with_robots, scene_config
from hypothesis import given, settings
from hypothesis import strategies as st
from sephyr.certify import distances
from sephyr.continuous import prove_clearance
from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase
from sephyr.plugins.robots.bicycle import Bicycle
from sephyr.plugins.robots.holonomic2d import Holonomic2D
from sephyr.plugins.robots.unicycle import Unicycle
from sephyr.plugins.transcriptions.multiple_shooting import integrator_step
from sephyr.shapes import Box

DENSE = 200  # sub-steps per interval of the reference check
SEEDS = st.integers(0, 2**32 - 1)


def _chord_error(points: np.ndarray) -> np.ndarray:
    """Largest distance of each point's path (T, n, d) from its chord, run at the same fraction of time."""
    s = np.linspace(0.0, 1.0, len(points))[:, None, None]
    chord = points[0][None] * (1 - s) + points[-1][None] * s
    return np.sqrt(((points - chord) ** 2).sum(axis=-1)).max(axis=0)


@functools.cache
def _ur5():
    pytest.importorskip("pinocchio")
    from sephyr.plugins.robots.ur5 import UR5

    return UR5()


@settings(max_examples=40, deadline=None)
@given(SEEDS)
def test_the_arm_bound_holds_on_random_motions(seed):
    robot = _ur5()
    rng = np.random.default_rng(seed)
    q, qd, qdd = rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6), rng.uniform(-10, 10, 6)
    h = rng.uniform(0.01, 0.4)
    t = np.linspace(0.0, h, 401)
    states = np.vstack([q[:, None] + qd[:, None] * t + qdd[:, None] * t**2 / 2, qd[:, None] + qdd[:, None] * t])
    layout = robot.primitive_layout()
    points = np.asarray(robot.vertex_function.map(len(t))(states)).T.reshape(len(t), layout.n, -1, 3)
    actual = _chord_error(points.reshape(len(t), -1, 3)).reshape(layout.n, -1).max(axis=1)
    bound = robot.chord_deviation(states[:, [0, -1]], qdd[:, None], np.array([h]))[0]
    assert np.all(actual <= bound + 1e-12), (actual, bound)


@settings(max_examples=60, deadline=None)
@given(SEEDS)
def test_the_unicycle_bound_holds_on_random_arcs(seed):
    rng = np.random.default_rng(seed)
    robot = Unicycle(length=rng.uniform(0.2, 2.0), width=rng.uniform(0.1, 1.0), offset=rng.uniform(-0.5, 0.5))
    x0, v, w, h = rng.uniform(-5, 5, 3), rng.uniform(-3, 3), rng.uniform(-4, 4), rng.uniform(0.01, 1.0)
    t = np.linspace(0.0, h, 801)
    theta = x0[2] + w * t
    if abs(w) < 1e-9:
        xy = x0[:2, None] + v * t * np.array([[np.cos(x0[2])], [np.sin(x0[2])]])
    else:  # the exact arc of the held control
        xy = x0[:2, None] + v / w * np.array([np.sin(theta) - np.sin(x0[2]), np.cos(x0[2]) - np.cos(theta)])
    states = np.vstack([xy, theta])
    points = np.asarray(robot.vertex_function.map(len(t))(states)).T.reshape(len(t), -1, 2)
    bound = robot.chord_deviation(states[:, [0, -1]], np.array([[v], [w]]), np.array([h]))[0, 0]
    assert _chord_error(points).max() <= bound + 1e-12


@pytest.mark.parametrize("steering_as_state", [True, False])
@pytest.mark.parametrize("speed_as_state", [True, False])
@settings(max_examples=40, deadline=None)
@given(seed=SEEDS)
def test_the_bicycle_bound_holds_on_random_motions(steering_as_state, speed_as_state, seed):
    """Each variant of the car (δ and v states or controls), forward and reverse, near its steering limit: the
    corners' distance from their chords along a motion integrated in 800 RK4 steps stays within the bound."""
    rng = np.random.default_rng(seed)
    robot = Bicycle(
        length=rng.uniform(0.2, 5.0),
        width=rng.uniform(0.1, 2.0),
        offset=rng.uniform(-1.0, 2.0),
        wheelbase=rng.uniform(0.2, 3.0),
        max_steering=rng.uniform(0.1, 1.45),
        steering_as_state=steering_as_state,
        speed_as_state=speed_as_state,
    )
    h = rng.uniform(0.01, 1.0)
    x0 = np.concatenate([rng.uniform(-5, 5, 3), np.zeros(robot.nx - 3)])
    if steering_as_state:
        x0[3] = rng.uniform(-1, 1) * robot.max_steering
    if speed_as_state:
        x0[-1] = rng.uniform(-3, 3)
    u = np.array([rng.uniform(-3, 3), rng.uniform(-1, 1) * robot.max_steering])
    if steering_as_state:  # a rate that keeps δ within its bound to the motion's end
        u[1] = (np.clip(x0[3] + rng.uniform(-2, 2) * h, -robot.max_steering, robot.max_steering) - x0[3]) / h
    step = integrator_step(robot, "rk4", 1)
    states = [x0]
    for _ in range(800):
        states.append(np.asarray(step(states[-1], u, h / 800)).ravel())
    states = np.array(states).T
    points = np.asarray(robot.vertex_function.map(states.shape[1])(states)).T.reshape(states.shape[1], -1, 2)
    bound = robot.chord_deviation(states[:, [0, -1]], u[:, None], np.array([h]))[0, 0]
    assert np.isfinite(bound) and _chord_error(points).max() <= bound + 1e-9


def test_the_holonomic_robot_moves_along_its_chords():
    robot = Holonomic2D()
    assert np.array_equal(robot.chord_deviation(np.zeros((2, 4)), np.ones((2, 3)), np.ones(3)), np.zeros((3, 1)))


@functools.cache
def _planner(kind: str) -> sephyr.Planner:
    if kind == "ur5":
        _ur5()
        return sephyr.Planner(sephyr.load_config(ROOT / "examples" / "ur5.toml", ["transcription.N=10"]))
    raw = tomllib.loads((ROOT / "examples" / "holonomic.toml").read_text())
    raw["robot"] = {"name": kind}
    return sephyr.Planner(sephyr.load_config(raw, ["transcription.N=12"]))


def _random_motion(kind: str, rng) -> tuple[np.ndarray, np.ndarray, float]:
    """States (nx, N + 1), controls (nu, N) and a final time of a random motion the transcription integrates."""
    ocp = _planner(kind).ocp
    robot, N = ocp.robot, ocp.N
    if kind == "ur5":
        T = rng.uniform(0.5, 2.5)
        x0 = np.concatenate([rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)])
        U = rng.uniform(-4, 4, (6, N))
    else:
        T = 10.0
        x0 = np.clip(np.concatenate([rng.uniform(1, 9, 2), rng.uniform(-3, 3, robot.nx - 2)]), *robot.state_bounds())
        U = np.clip(rng.uniform(-1.5, 1.5, (robot.nu, N)), *(bound[:, None] for bound in robot.control_bounds()))
    # the samples integrated finely: the proof and the dense check then see one motion (the transcription's
    # own one-step RK4 error, which the proof adds, is test_the_proven_clearance_covers_the_integrators_own_error's)
    step = integrator_step(robot, "rk4", 50)
    X = [x0]
    for k in range(N):
        if kind == "bicycle":  # a steering rate that keeps δ within its bound, as every plan's does
            low, high = robot.state_bounds()
            U[1, k] = (np.clip(X[-1][3] + U[1, k] * T / N, low[3], high[3]) - X[-1][3]) / (T / N)
        X.append(np.asarray(step(X[-1], U[:, k], T / N)).ravel())
    return np.array(X).T, U, T


@pytest.mark.parametrize("kind", ["holonomic2d", "unicycle", "bicycle", "ur5"])
@settings(max_examples=12, deadline=None)
@given(seed=SEEDS)
def test_the_proven_clearance_is_below_every_dense_sample(kind, seed):
    planner = _planner(kind)
    ocp = planner.ocp
    X, U, T = _random_motion(kind, np.random.default_rng(seed))
    proof, dense = _proof_and_dense_minimum(ocp, X, U, T, ocp.scene)
    assert proof.proven_clearance <= dense + 1e-9
    if kind == "holonomic2d" and np.isfinite(proof.proven_clearance):  # exact: no chord error to give away
        speed = np.abs(U).max() * np.sqrt(2)
        assert proof.proven_clearance >= dense - speed * T / ocp.N / DENSE - 1e-9


@pytest.mark.parametrize("kind", ["holonomic2d", "unicycle", "bicycle"])
@settings(max_examples=12, deadline=None)
@given(seed=SEEDS)
def test_the_proven_clearance_among_obstacles_whose_paths_bend_between_samples_is_below_every_dense_sample(kind, seed):
    """Obstacles on random piecewise-linear paths, their waypoints anywhere in time (inside intervals, several in
    one): the bound takes the robot relative to each translation at a waypoint, and must stay below exact
    distances at 200 sub-steps per interval, each obstacle where its path puts it then."""
    rng = np.random.default_rng(seed)
    planner = _planner(kind)
    ocp = planner.ocp
    X, U, T = _random_motion(kind, rng)
    obstacles = []
    for shape in ({"shape": "box", "size": [0.6, 0.4]}, {"shape": "circle", "radius": 0.3}):
        times = np.sort(rng.uniform(0.0, T, 4))
        offsets = np.cumsum(rng.uniform(-1.5, 1.5, (4, 2)), axis=0)
        centre = rng.uniform(1.0, 9.0, 2).tolist()
        obstacles.append({**shape, "center": centre, "waypoints": np.column_stack([times, offsets]).tolist()})
    scene = sephyr.Planner(scene_config(obstacles, start=(0.0, 0.0), goal=(10.0, 0.0))).scene
    proof, dense = _proof_and_dense_minimum(ocp, X, U, T, scene)
    assert proof.proven_clearance <= dense + 1e-9


def _ode_motion(kind: str, robot, X: np.ndarray, U: np.ndarray, h: float) -> np.ndarray:
    """States (nx, N (DENSE + 1)) of the robot's own ODE from each sample, its control held, interval by interval:
    the unicycle's exact arcs, the car's motion in 2 000 RK4 steps an interval (not the proof's step counts)."""
    t = np.linspace(0.0, h, DENSE + 1)
    out = []
    for k in range(U.shape[1]):
        if kind == "unicycle":
            x0, (v, w) = X[:, k], U[:, k]
            theta = x0[2] + w * t
            if abs(w) < 1e-12:
                xy = x0[:2, None] + v * t * np.array([[np.cos(x0[2])], [np.sin(x0[2])]])
            else:
                xy = x0[:2, None] + v / w * np.array([np.sin(theta) - np.sin(x0[2]), np.cos(x0[2]) - np.cos(theta)])
            out.append(np.vstack([xy, theta]))
        else:
            step = integrator_step(robot, "rk4", 10)
            states = [X[:, k]]
            for _ in range(DENSE):
                states.append(np.asarray(step(states[-1], U[:, k], h / DENSE)).ravel())
            out.append(np.array(states).T)
    return np.hstack(out)


@pytest.mark.parametrize("kind", ["unicycle", "bicycle"])
@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_the_proven_clearance_covers_the_integrators_own_error(kind, seed):
    """Samples as the transcription makes them, one RK4 step per 0.83 s interval (a turning body's states then sit
    millimetres to centimetres off its own motion), and a small disc just beyond where the robot's own motion
    takes a corner by the last sample, on the side away from the integrated state: the proof, grown by the
    integration error, stays below exact distances of the robot's ODE motion from every sample (the unicycle's
    exact arcs; the car's in 2 000 RK4 steps)."""
    rng = np.random.default_rng(seed)
    ocp = _planner(kind).ocp
    robot, N = ocp.robot, ocp.N
    X, U, T = _random_motion(kind, rng)
    step = integrator_step(robot, "rk4", 1)  # the transcription's own (transcription.steps = 1)
    for k in range(N):
        X[:, k + 1] = np.asarray(step(X[:, k], U[:, k], T / N)).ravel()
    motion = _ode_motion(kind, robot, X, U, T / N)
    own = ocp.sample_vertices(motion[:, -1:])[0].reshape(-1, 2)  # the corners where the ODE ends
    integrated = ocp.sample_vertices(X[:, -1:])[0].reshape(-1, 2)  # and where the samples put them
    gap = np.linalg.norm(integrated - own, axis=1)
    c = int(np.argmax(gap))
    away = (own[c] - integrated[c]) / max(gap[c], 1e-12)
    radius = 0.02
    disc = {"shape": "circle", "radius": radius, "center": (own[c] + away * (gap[c] / 2 + radius)).tolist()}
    scene = sephyr.Planner(scene_config([disc], start=(-50.0, -50.0), goal=(50.0, 50.0))).scene
    proof, _ = _proof_and_dense_minimum(ocp, X, U, T, scene)
    own_scene, ocp.scene = ocp.scene, scene
    try:
        dense = float(distances(ocp, motion, AnalyticBroadPhase()).min())
    finally:
        ocp.scene = own_scene
    assert proof.proven_clearance <= dense + 1e-9, (proof.proven_clearance, dense, gap[c], proof.integration_error)


def _proof_and_dense_minimum(ocp, X, U, T, scene):
    """The proof of the motion (X, U, T) among ``scene``'s obstacles, and the exact minimum at DENSE sub-steps;
    the OCP (a cached planner's) keeps its own scene afterwards."""
    own = ocp.scene
    ocp.scene = scene
    try:
        ocp.nlp.set_initial("X", X)
        ocp.nlp.set_initial("U", U)
        if ocp.time_block:
            ocp.nlp.set_initial("T", T)
        z = ocp.nlp.bounds()["x0"]
        proof = prove_clearance(ocp, z, refine=10, margin=0.0, tolerance=1e-6)
        assert proof.method == "bound"
        fine, times = ocp.interpolate(z, DENSE)
        return proof, float(distances(ocp, fine, AnalyticBroadPhase(), times=times).min())
    finally:
        ocp.scene = own


@pytest.mark.parametrize(
    "example, seed",
    [("unicycle.toml", 11), ("unicycle.toml", 12), ("unicycle_moving.toml", 41), ("unicycle_moving.toml", 42)],
)
def test_plans_of_the_rectangles_support_rows_are_clear_at_every_dense_sub_step(example, seed):
    """The turning rectangle's one support row per plane (the default) against an independent check: each proved
    plan, swept, at DENSE sub-steps per interval, exact distances of the analytic kernels (not Coal, which
    certified it) stay at or above the proven clearance."""
    overrides = [f"scenario.seed={seed}", 'formulation.between_samples="swept"']
    planner = sephyr.Planner(sephyr.load_config(ROOT / "examples" / example, overrides))
    assert planner.config["formulation"]["zonotope_smoothing"] > 0
    result = planner.solve()
    assert result.success and result.between_samples == "bound"
    fine, times = planner.ocp.interpolate(planner.final_x, DENSE)
    dense = float(distances(planner.ocp, fine, AnalyticBroadPhase(), times=times).min())
    assert dense >= result.proven_clearance - 1e-9 and dense >= 0.0


WALL = {"shape": "box", "center": [5.1, 0.0], "size": [0.05, 4.0]}


def _thin(obstacle: dict, N: int) -> dict:
    return scene_config(
        [obstacle],
        start=(0.0, 0.0),
        goal=(10.0, 0.0),
        robot={"name": "holonomic2d", "radius": 0.01},
        transcription={"name": "multiple_shooting", "N": N, "horizon": 10.0},
        formulation={"name": "decoupled", "between_samples": "samples"},
    )


def test_a_wall_between_sub_steps_is_a_collision_not_a_success():
    # samples at x = 0, 2, ..., 10 and sub-steps every 0.2 m all miss the wall at 5.075..5.125
    result = sephyr.solve(sephyr.load_config(_thin(WALL, 5)))
    assert not result.success and result.status == "inter_sample_collision"
    assert result.min_clearance > 0.8 and result.min_clearance_continuous < -0.03
    assert result.certificate["worst_pair_continuous"]["time"] == pytest.approx(5.1, abs=0.02)


def test_a_fast_obstacle_between_sub_steps_is_a_collision():
    # 100 m/s: 3.3 m between two sub-steps; it crosses the robot's path at t = 5.05 s, where the robot is
    box = {"shape": "box", "center": [5.05, 505.0], "size": [0.3, 0.3], "velocity": [0.0, -100.0]}
    result = sephyr.solve(sephyr.load_config(_thin(box, 30)))
    assert not result.success and result.status == "inter_sample_collision"
    assert result.min_clearance > 4.0 and result.min_clearance_continuous < -0.1


def test_swept_holonomic_plans_are_proved_for_every_instant():
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml"))
    assert result.success and result.between_samples == "bound"
    assert result.proven_clearance >= -1e-6 and result.certificate["between_samples"]["refine"] == 1
    assert "at every instant (proved" in result.summary()


class NoBound(Holonomic2D):
    name = "holonomic-without-bound"
    moves_straight = False  # what a third-party robot that says nothing looks like

    def chord_deviation(self, states, controls, durations):
        return None


def _no_bound_plugins():
    return manager_with_robots(NoBound, name="no-bound")


def test_swept_hyperplanes_for_a_robot_without_a_bound_are_refused_with_the_key():
    manager = _no_bound_plugins()
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml",
        [f'robot.name="{NoBound.name}"', 'formulation.between_samples="swept"'],
        plugins=manager,
    )
    with pytest.raises(sephyr.ConfigError, match=r"formulation\.between_samples: robot 'holonomic-without-bound'"):
        sephyr.Planner(config, plugins=manager)


def test_a_robot_without_a_bound_is_sampled_and_says_so():
    manager = _no_bound_plugins()
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml", [f'robot.name="{NoBound.name}"', "certify.refine=50"], plugins=manager
    )
    result = sephyr.solve(config, plugins=manager)
    assert result.between_samples == "sampled" and np.isnan(result.proven_clearance)
    assert (
        "sampled only" in result.summary()
        and "no chord-deviation bound" in result.certificate["between_samples"]["reason"]
    )


@settings(max_examples=150, deadline=None)
@given(SEEDS)
def test_hull_distance_is_coals_when_apart_and_below_it_when_overlapping(seed):
    from coal_reference import signed_distance
    from sephyr.shapes.closest import hull_signed_distance

    rng = np.random.default_rng(seed)
    d = int(rng.choice([2, 3]))
    a = rng.normal(size=(int(rng.integers(d + 1, 9)), d))  # points in no order, some inside the hull
    b = rng.normal(size=(int(rng.integers(d + 1, 7)), d)) * rng.uniform(0.2, 2.0) + rng.uniform(-4, 4, d)
    if d == 3 and rng.random() < 0.5:  # a rotated box: the kernel then tries its 12 edges and faces only
        rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        b = Box(rng.uniform(-3, 3, 3), rng.uniform(0.1, 2.0, 3), rotation * np.sign(np.linalg.det(rotation))).vertices
    ours = float(hull_signed_distance(a[None], b[None])[0])
    reference = signed_distance(a, 0.0, "polytope", b, 0.0, "polytope")
    if reference > 1e-6:
        assert ours == pytest.approx(reference, abs=1e-6)
    else:  # overlapping: a lower bound (Coal's EPA gives the depth)
        assert ours <= reference + 1e-6


def test_hull_slots_keep_a_turning_rectangle_clear_in_both_formulations():
    raw = tomllib.loads((ROOT / "examples" / "holonomic.toml").read_text())
    raw["robot"] = {"name": "unicycle"}
    for name in ("decoupled", "coupled"):
        raw["formulation"] = {"name": name, "between_samples": "swept"}
        if name == "decoupled":  # a row per corner, as the coupled formulation keeps: the support rows' few mm of
            raw["formulation"]["zonotope_smoothing"] = 0.0  # extra clearance leave this sample-wise plan clear
        planner = sephyr.Planner(sephyr.load_config(raw))
        assert type(planner.engine.slots).__name__ == "HullSlots"
        result = planner.solve()
        assert result.success and result.between_samples == "bound" and result.proven_clearance >= -1e-6
        raw["formulation"]["between_samples"] = "samples"
        sample_only = sephyr.solve(sephyr.load_config(raw))
        assert sample_only.status == "inter_sample_collision"  # the turning corners cut between samples
        assert abs(result.objective - sample_only.objective) <= 0.01 * sample_only.objective


def test_auto_plans_a_turning_body_sample_wise_then_swept_where_that_plan_is_not_proved():
    """A turning rectangle's sample-wise plan cuts between samples: the default goes on to swept hyperplanes
    from it, and the result is that solve's, proved, with both solves counted; a holonomic robot is swept at once,
    and one without a bound keeps its samples."""
    from sephyr.slots import SampleSlots, SweptSlots, slots_for

    raw = tomllib.loads((ROOT / "examples" / "unicycle.toml").read_text())
    raw["scenario"].update(seed=1, pair=5)  # one whose sample-wise plan cuts a box between samples
    planner = sephyr.Planner(sephyr.load_config(raw))
    assert planner.engine.slots == SampleSlots(then_swept=True)
    result = planner.solve()
    assert result.success and result.between_samples == "bound" and result.proven_clearance >= -1e-6
    assert result.finish["then"] == "swept" and result.first_solver_status == "inter_sample_collision"
    assert "the first solve ended in inter_sample_collision after" in result.summary()
    assert "then solved again with swept hyperplanes" in result.summary()
    first = sephyr.solve(
        sephyr.load_config({**raw, "formulation": {**raw["formulation"], "between_samples": "samples"}})
    )
    assert first.status == "inter_sample_collision" and result.finish["first_iterations"] == first.iterations
    # both solves counted (their walls too, but walls of separate solves do not compare: CI caught one faster)
    assert result.iterations > first.iterations
    assert result.wall_per_iter_s == pytest.approx(result.wall_time_s / result.iterations)
    assert result.config["formulation"]["between_samples"] == "auto"  # the result reproduces the cascade
    assert planner.final_x is None and planner.final_normals is None  # the swept NLP's: no warm start for this one
    again = planner.solve()  # the second planner is kept
    assert again.success and again.objective == pytest.approx(result.objective, rel=1e-6)
    assert slots_for("auto", Holonomic2D(radius=0.2)) == SweptSlots()
    assert slots_for("samples_then_swept", Holonomic2D(radius=0.2)) == SampleSlots(then_swept=True)
    assert slots_for("auto", NoBound(radius=0.2)) == SampleSlots()
    with pytest.raises(sephyr.ConfigError, match="no bound"):
        slots_for("samples_then_swept", NoBound(radius=0.2))


def test_among_moving_obstacles_a_turning_body_is_swept_from_the_start():
    """Among moving obstacles nearly every sample-wise plan of a turning body cuts one: ``auto`` grows the hulls
    at once (docs/between_samples.md); among still ones it solves sample-wise first."""
    from sephyr.slots import HullSlots

    raw = tomllib.loads((ROOT / "examples" / "moving.toml").read_text())
    raw["robot"] = {"name": "unicycle"}
    planner = sephyr.Planner(sephyr.load_config(raw))
    assert isinstance(planner.engine.slots, HullSlots)
    still = sephyr.Planner(sephyr.load_config({**raw, "scenario": {"name": "random_rectangles", "obstacles": 2}}))
    assert still.engine.slots.then_swept


def test_a_proved_sample_wise_plan_is_the_answer():
    config = sephyr.load_config(ROOT / "examples" / "ur5.toml", ["scenario.pair=2"])  # its sample-wise plan is proved
    result = sephyr.solve(config)
    assert result.success and result.between_samples == "bound" and not result.finish


def test_a_closed_loop_refuses_two_nlps():
    config = sephyr.load_config(ROOT / "examples" / "moving.toml", ['formulation.between_samples="samples_then_swept"'])
    from sephyr.mpc import RecedingHorizon

    with pytest.raises(sephyr.ConfigError, match=r"formulation\.between_samples: a closed loop"):
        RecedingHorizon(config)


def test_the_closed_loop_follows_only_proved_plans_and_reports_their_bound():
    from sephyr.mpc import run_mpc

    wall = run_mpc(sephyr.load_config(_thin(WALL, 5)))  # its only plan cuts the wall between sub-steps
    assert wall.status == "no_safe_plan" and not wall.controls and "executed motion: none" in wall.summary()
    loop = run_mpc(sephyr.load_config(ROOT / "examples" / "moving.toml", ["mpc.steps=3"]))
    assert loop.proven_clearance >= -1e-6 and loop.proven_clearance <= loop.min_clearance
    assert all(s["proven_clearance"] >= -1e-6 for s in loop.steps)
    assert "proved for every plan followed" in loop.summary()
    warned = _thin(WALL, 5)
    warned["certify"], warned["mpc"] = {"between_samples": "warn"}, {"steps": 2}
    accepted = run_mpc(sephyr.load_config(warned))  # follows plans it could not prove, and says so
    assert accepted.controls and "NOT proved clear at every instant" in accepted.summary()


def test_a_summary_names_the_integrators_error_where_the_proof_included_it():
    turning = sephyr.solve(sephyr.load_config(ROOT / "examples" / "unicycle.toml"))
    drift = turning.certificate["between_samples"]["integration_error"]
    assert 0.0 < drift < 1e-6 and "the integrator's error of up to" in turning.summary()
    straight = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml"))  # RK4 is its exact motion
    assert straight.certificate["between_samples"]["integration_error"] == 0.0
    assert "(proved by a motion bound)" in straight.summary()
