"""Vehicles: the kinematic car, the parking scenario and the global (OMPL) initial guess, checked against exact
geometry and against the robots' own definitions."""

from __future__ import annotations

import functools
import tomllib

import numpy as np
import pytest
import sephyr
from conftest import ROOT
from sephyr.errors import ConfigError
from sephyr.plugins.broad_phase.analytic import AnalyticBroadPhase
from sephyr.plugins.robots.bicycle import Bicycle
from sephyr.shapes import Circle, Polygon, Primitives
from sephyr.shapes.distance import pairwise

PARKING = ROOT / "examples" / "parking.toml"


def _footprint(robot, pose) -> np.ndarray:
    state = np.zeros(robot.nx)
    state[:3] = pose
    return np.asarray(robot.vertex_function(state), dtype=float).reshape(-1, 2)


def _scene(overrides=()):
    config = sephyr.load_config(PARKING, ['initial_guess.name="straight_line"', *overrides])
    pipe = sephyr.pipeline.build(config)
    return pipe.robot, pipe.scenario.build(pipe.robot)


@pytest.mark.parametrize("slot", ["parallel", "perpendicular"])
@pytest.mark.parametrize("entry", ["reverse", "forward"])
def test_the_goal_centres_the_footprint_in_the_slot_heading_as_the_entry_asks(slot, entry):
    robot, scene = _scene([f'scenario.slot="{slot}"', f'scenario.entry="{entry}"'])
    corners = _footprint(robot, scene.goal)
    depth = 1.8 if slot == "parallel" else 4.5  # the parked cars' extent across the row
    np.testing.assert_allclose((corners.min(axis=0) + corners.max(axis=0)) / 2, [0.0, 0.2 + depth / 2], atol=1e-9)
    heading = 0.0 if slot == "parallel" else (np.pi / 2 if entry == "reverse" else -np.pi / 2)
    assert scene.goal[2] == pytest.approx(heading)
    footprint = Primitives.from_shapes([Polygon(corners)])
    assert pairwise(footprint, scene.obstacle_primitives).min() >= 0.05  # room in the slot, exactly


def test_seeds_vary_the_scene_reproducibly_and_keep_the_slot_open():
    _, nominal = _scene()
    _, one = _scene(["scenario.seed=3"])
    _, again = _scene(["scenario.seed=3"])
    _, other = _scene(["scenario.seed=4"])
    vertices = [s.obstacle_primitives.vertices for s in (nominal, one, again, other)]
    assert np.array_equal(vertices[1], vertices[2]) and not np.array_equal(vertices[1], vertices[3])
    assert not np.array_equal(vertices[0], vertices[1])
    slot = 1.6 * 1.8  # the perpendicular default: 1.6 car widths
    for scene in (one, other):
        cars = scene.obstacle_primitives.vertices[2:]  # after the two curbs
        near = cars[np.abs(cars[:, :, 0].mean(axis=1)).argsort()[:2]]  # the slot's neighbours
        gap = near[:, :, 0].min(axis=1).max() - near[:, :, 0].max(axis=1).min()
        assert gap >= slot - 2 * 2.25 * np.sin(np.radians(3.0)) - 1e-9  # a corner of a car turned by 3° reaches in


def test_a_slot_too_short_for_the_robot_is_refused_with_the_key():
    with pytest.raises(ConfigError) as error:
        _scene(['scenario.slot="parallel"', "scenario.slot_length=4.3"])
    assert error.value.key == "scenario.slot_length" and "parked car" in str(error.value)


def test_parking_refuses_a_robot_without_a_pose():
    raw = tomllib.loads(PARKING.read_text())
    raw["robot"], raw["initial_guess"] = {"name": "holonomic2d"}, {"name": "straight_line"}
    with pytest.raises(ConfigError) as error:
        sephyr.Planner(sephyr.load_config(raw))
    assert error.value.key == "robot.name" and "bicycle" in str(error.value)


def test_bicycle_bounds_that_bound_nothing_are_refused():
    with pytest.raises(ConfigError) as error:
        Bicycle(speed_as_state=False, max_acceleration=2.0)
    assert "speed_as_state" in str(error.value)
    with pytest.raises(ConfigError):
        Bicycle(max_steering=1.6)


def test_the_bicycle_with_its_speed_a_state_stops_at_the_goal():
    raw = tomllib.loads((ROOT / "examples" / "unicycle.toml").read_text())
    raw["robot"] = {"name": "bicycle", "speed_as_state": True, "max_acceleration": 3.0}
    config = sephyr.load_config(raw)
    result = sephyr.solve(config)
    assert result.success and result.between_samples == "bound", result.summary()
    final = np.asarray(result.trajectory[-1])
    assert final[-1] == pytest.approx(0.0, abs=1e-6)  # v: the car stands still
    controls = np.asarray(result.controls)
    assert np.abs(controls[:, 0]).max() <= 3.0 + 1e-6  # the acceleration bound


ompl = pytest.importorskip("ompl")


def test_the_global_guess_is_clear_and_repeatable_and_recorded():
    planner = sephyr.Planner(sephyr.load_config(PARKING))
    guesser = planner.pipeline.initial_guess
    fractions = np.linspace(0.0, 1.0, 41)
    first = guesser.states(planner.robot, planner.scene, fractions)
    guesser._last = None  # search again, not from the cache
    second = guesser.states(planner.robot, planner.scene, fractions)
    assert guesser.report()["status"] == "found"
    np.testing.assert_array_equal(first, second)
    np.testing.assert_allclose(first[:, 0], planner.robot.initial_state(planner.scene), atol=1e-9)
    np.testing.assert_allclose(first[:3, -1], planner.scene.goal, atol=1e-6)
    layout = planner.robot.primitive_layout()
    posed = np.array([_footprint(planner.robot, pose) for pose in first[:3].T]).reshape(41, layout.n, -1, 2)
    clearance = AnalyticBroadPhase().distances(layout.with_vertices(posed), planner.scene.obstacle_primitives)
    assert clearance.min() > 0.0  # OMPL kept 0.05 m on its dense path; the samples lie between its states


def test_parking_from_the_global_guess_is_proved_at_every_instant():
    result = sephyr.solve(PARKING)
    assert result.success and result.between_samples == "bound" and result.proven_clearance >= -1e-6
    assert result.solver_stats["initial_guess"]["status"] == "found"
    assert result.solver_stats["initial_guess"]["curves"] == "reeds_shepp"


def test_coal_missing_is_refused_with_the_key_and_the_way_out(monkeypatch):
    import importlib.util

    found = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "coal" else found(name, *a))
    with pytest.raises(ConfigError) as error:
        sephyr.Planner(sephyr.load_config(PARKING))
    assert error.value.key == "initial_guess.ompl.collision_checker" and "sephyr" in str(error.value)
    monkeypatch.undo()
    config = sephyr.load_config(PARKING, ['initial_guess.ompl.collision_checker="sephyr"'])
    assert sephyr.Planner(config).pipeline.initial_guess.collision_checker == "sephyr"


def test_no_path_in_time_falls_back_or_fails_as_asked():
    base = ["initial_guess.ompl.time_limit=0.0001", 'scenario.slot="parallel"']
    planner = sephyr.Planner(sephyr.load_config(PARKING, base))
    guess = planner.pipeline.initial_guess.states(planner.robot, planner.scene, np.linspace(0, 1, 5))
    np.testing.assert_array_equal(guess, planner.robot.initial_guess(planner.scene, np.linspace(0, 1, 5)))
    assert planner.pipeline.initial_guess.report()["fallback"] == "straight_line"
    result = sephyr.solve(sephyr.load_config(PARKING, [*base, "initial_guess.ompl.fallback=false"]))
    assert not result.success and result.status == "plugin_error" and "no path" in result.reason


@pytest.mark.parametrize("robot", ["unicycle", "bicycle"])
def test_a_vehicle_closes_the_loop_from_a_position_start(robot):
    """The scenario starts a vehicle at a position; the loop completes it to the whole state (facing the goal, δ
    and v at rest) and re-plans from each executed state, as an explicit scene."""
    from sephyr.mpc import run_mpc

    raw = tomllib.loads((ROOT / "examples" / "unicycle_moving.toml").read_text())
    raw["robot"]["name"] = robot
    result = run_mpc(sephyr.load_config(raw, ["mpc.steps=3"]))
    assert result.status in ("step_budget_exhausted", "goal_reached"), result.reason
    assert len(result.steps) == 3 and all(step["status"] == "Solve_Succeeded" for step in result.steps)
    nx = {"unicycle": 3, "bicycle": 4}[robot]
    assert result.config["scenario"]["name"] == "explicit" and len(result.config["scenario"]["start"]) == nx
    assert all(len(state) == nx for state in result.states) and result.min_clearance > 0.0


def _checker(name, robot, scene, clearance, pose):
    """configurations (M, size) -> validity, from the named collision checker."""
    from sephyr.plugins.initial_guesses.coal_checks import CoalChecks
    from sephyr.plugins.initial_guesses.ompl import _rigid_footprint, _states_as_capsules, _swept_validity, _validity

    if name == "coal":
        checks = CoalChecks(robot, scene, _rigid_footprint(robot, pose), pose)
        return lambda configurations: np.array([checks.state(c, clearance) for c in configurations])
    swept = None if pose else _swept_validity(robot, scene, clearance)
    return _states_as_capsules(swept) if swept is not None else _validity(robot, scene, clearance, pose)


def _disc_among_parked_cars(radius=0.6, obstacles=None):
    obstacles = (
        obstacles or sephyr.Planner(sephyr.load_config(PARKING, ["scenario.seed=5"])).scene.to_dict()["obstacles"]
    )
    scenario = {"name": "explicit", "start": [8.0, 7.0], "goal": [0.0, 1.5], "obstacles": obstacles}
    return sephyr.Planner({"robot": {"name": "holonomic2d", "radius": radius}, "scenario": scenario})


@pytest.mark.parametrize("checker", ["coal", "sephyr"])
@pytest.mark.parametrize("robot", ["bicycle", "holonomic2d"])
def test_the_global_planners_validity_agrees_with_exact_distances(robot, checker):
    """Its answers are proofs: at 3 000 random configurations among the parked cars, a configuration is valid
    exactly when the exact distances keep the clearance (sephyr's quick answers, bounding boxes and separating
    axes, and Coal's broad-phase tree with its security margin alike)."""
    parking = sephyr.load_config(PARKING, ["scenario.seed=5"])
    planner = sephyr.Planner(parking) if robot == "bicycle" else _disc_among_parked_cars()
    pose = robot == "bicycle"
    valid = _checker(checker, planner.robot, planner.scene, 0.05, pose)
    layout, obstacles = planner.robot.primitive_layout(), planner.scene.obstacle_primitives
    rng = np.random.default_rng(0)
    low, high = [-9.0, -1.0, -np.pi][: 2 + pose], [9.0, 11.0, np.pi][: 2 + pose]
    configurations = rng.uniform(low, high, (3000, 2 + pose))
    states = np.zeros((len(configurations), planner.robot.nx))
    states[:, : 2 + pose] = configurations
    posed = np.asarray(planner.robot.vertex_function.map(len(states))(states.T)).T.reshape(-1, *layout.vertices.shape)
    exact = pairwise(layout.with_vertices(posed), obstacles).min(axis=(1, 2))
    decided = np.abs(exact - 0.05) > 1e-9
    answers = valid(configurations)  # one call, as a motion's states
    np.testing.assert_array_equal(answers[decided], exact[decided] >= 0.05)
    assert 0.1 < answers.mean() < 0.9  # both answers are met
    one_by_one = np.array([valid(c[None])[0] for c in configurations[:200]])
    np.testing.assert_array_equal(one_by_one, answers[:200])


def test_coals_checks_agree_with_exact_distances_among_every_kind_of_obstacle():
    """Triangles and hexagons (Coal prisms built without qhull), a rounded rectangle (a second tree, of its
    inflation), circles and capsules: a disc's states and straight motions, decided by Coal, against sephyr's
    exact kernels at 3 000 states and 1 000 motions."""
    from sephyr.plugins.initial_guesses.coal_checks import CoalChecks
    from sephyr.plugins.initial_guesses.ompl import _rigid_footprint, _swept_validity

    rng = np.random.default_rng(4)
    obstacles = []
    for i in range(24):
        centre = rng.uniform(-8.0, 8.0, 2).round(3).tolist()
        kind = i % 4
        if kind == 0:
            sides = [3, 6][i % 8 // 4]
            angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False) + rng.uniform(0, 1)
            radius = rng.uniform(0.4, 1.2)
            corners = np.column_stack([np.cos(angles), np.sin(angles)]) * radius + centre
            obstacles.append({"shape": "polygon", "vertices": corners.tolist()})
        elif kind == 1:
            obstacles.append(
                {"shape": "box", "center": centre, "size": rng.uniform(0.3, 2.0, 2).tolist(), "rotation": 30.0 * i}
            )
        elif kind == 2:
            obstacles.append({"shape": "circle", "center": centre, "radius": float(rng.uniform(0.2, 0.8))})
        else:
            end = (np.array(centre) + rng.uniform(-1.5, 1.5, 2)).tolist()
            obstacles.append({"shape": "capsule", "a": centre, "b": end, "radius": 0.25})
    rounded = [[0.0, -0.8], [1.0, -0.8], [1.0, -0.2], [0.0, -0.2]]  # a rectangle: Coal's box, in a tree of its own
    obstacles.append({"shape": "polygon", "vertices": rounded, "inflation": 0.3})
    planner = _disc_among_parked_cars(radius=0.3, obstacles=obstacles)
    checks = CoalChecks(planner.robot, planner.scene, _rigid_footprint(planner.robot, False), False)
    exact = _swept_validity(planner.robot, planner.scene, 0.05)  # sephyr's capsule check, itself tested exactly
    states = rng.uniform(-9.0, 9.0, (3000, 2))
    motions = rng.uniform(-9.0, 9.0, (1000, 2, 2))
    np.testing.assert_array_equal([checks.state(p, 0.05) for p in states], exact(states, states))
    np.testing.assert_array_equal([checks.motion(a, b, 0.05) for a, b in motions], exact(motions[:, 0], motions[:, 1]))
    assert 0.2 < np.mean([checks.state(p, 0.05) for p in states]) < 0.95


def test_the_narrow_passage_has_one_door_and_is_seeded():
    raw = tomllib.loads((ROOT / "examples" / "narrow_passage.toml").read_text())
    raw["initial_guess"] = {"name": "straight_line"}
    scenes = [sephyr.Planner(sephyr.load_config(raw, [f"scenario.seed={s}"])).scene for s in (1, 1, 2)]
    assert np.array_equal(scenes[0].obstacle_primitives.vertices, scenes[1].obstacle_primitives.vertices)
    assert not np.array_equal(scenes[0].obstacle_primitives.vertices, scenes[2].obstacle_primitives.vertices)
    for scene in scenes:
        door, gap = scene.info["door"], scene.info["gap"]
        walls = scene.obstacle_primitives.vertices[2:4]  # the dividing wall's two pieces
        np.testing.assert_allclose([walls[0][:, 1].max(), walls[1][:, 1].min()], [door - gap / 2, door + gap / 2])
    with pytest.raises(ConfigError) as error:
        sephyr.Planner(sephyr.load_config(raw, ["scenario.gap=9.5"]))
    assert error.value.key == "scenario.gap"


def test_a_global_path_rescues_a_map_the_straight_line_fails():
    """W = 20 m, m = 40 (the paper's density), seed 31, pair 8: from the straight line Ipopt ends infeasible; from
    OMPL's straight segments (each motion's states checked in one batch) the plan is proved at every instant."""
    overrides = [
        "scenario.obstacles=40",
        "scenario.workspace=20.0",
        "scenario.seed=31",
        "scenario.pair=8",
        "transcription.N=60",
        "transcription.horizon=20.0",
    ]
    holonomic = ROOT / "examples" / "holonomic.toml"
    line = sephyr.solve(sephyr.load_config(holonomic, overrides))
    guided = sephyr.solve(sephyr.load_config(holonomic, [*overrides, 'initial_guess.name="ompl"']))
    assert not line.success
    assert guided.success and guided.between_samples == "bound", guided.summary()
    assert guided.solver_stats["initial_guess"]["curves"] == "straight"


@pytest.mark.parametrize("checker", ["coal", "sephyr"])
def test_a_discs_straight_motion_is_checked_exactly(checker):
    """The holonomic robot's motions are decided by the capsule each disc sweeps: against 2 000 exact distances
    along each of 300 random motions among the parked cars, a motion passes exactly when no point on it comes
    nearer than the clearance (to within the sampling's step)."""
    from sephyr.plugins.initial_guesses.coal_checks import CoalChecks
    from sephyr.plugins.initial_guesses.ompl import _rigid_footprint, _swept_validity

    planner = _disc_among_parked_cars()
    if checker == "coal":
        checks = CoalChecks(planner.robot, planner.scene, _rigid_footprint(planner.robot, False), False)
        motion = functools.partial(checks.motion, clearance=0.05)
    else:
        swept = _swept_validity(planner.robot, planner.scene, 0.05)
        motion = lambda start, end: swept(start[None], end[None])[0]  # noqa: E731
    robot = Primitives.from_shapes([Circle([0.0, 0.0], 0.6)])
    rng = np.random.default_rng(1)
    answers = []
    for start, end in rng.uniform([-9.0, -1.0], [9.0, 11.0], (300, 2, 2)):
        along = start + (end - start) * np.linspace(0.0, 1.0, 2000)[:, None]
        exact = pairwise(robot.with_vertices(along[:, None, None, :]), planner.scene.obstacle_primitives).min()
        step = np.linalg.norm(end - start) / 1999
        answer = motion(start, end)
        answers.append(answer)
        assert (exact >= 0.05 - 1e-9) if answer else (exact <= 0.05 + step)
    assert 0.05 < np.mean(answers) < 0.95


def test_the_capsule_check_in_one_call_equals_one_motion_at_a_time():
    from sephyr.plugins.initial_guesses.ompl import _swept_validity

    planner = _disc_among_parked_cars()
    swept = _swept_validity(planner.robot, planner.scene, 0.05)
    motions = np.random.default_rng(2).uniform([-9.0, -1.0], [9.0, 11.0], (300, 2, 2))
    np.testing.assert_array_equal(swept(motions[:, 0], motions[:, 1]), [swept(m[:1], m[1:])[0] for m in motions])


def test_both_collision_checkers_find_the_same_path():
    """Their answers agree, so the seeded search takes the same steps: the same path, bit for bit."""
    overrides = ["scenario.obstacles=40", "scenario.workspace=20.0", "scenario.seed=31", "scenario.pair=8"]
    paths = []
    for checker in ("coal", "sephyr"):
        config = sephyr.load_config(
            ROOT / "examples" / "holonomic.toml",
            [*overrides, 'initial_guess.name="ompl"', f'initial_guess.ompl.collision_checker="{checker}"'],
        )
        planner = sephyr.Planner(config)
        paths.append(planner.pipeline.initial_guess.states(planner.robot, planner.scene, np.linspace(0, 1, 61)))
        assert planner.pipeline.initial_guess.report()["status"] == "found"
    np.testing.assert_array_equal(paths[0], paths[1])


def test_an_arm_gets_a_joint_space_path_clear_by_exact_distances():
    """The UR5 (example): OMPL searches its joints between its start and its own guess's goal configuration; the
    guess is clear at every sample by Coal, on the robot's own kinematics, and the solve from it is proved."""
    pytest.importorskip("pinocchio")
    from sephyr.plugins.broad_phase.coal import CoalBroadPhase

    planner = sephyr.Planner(sephyr.load_config(ROOT / "examples" / "ur5.toml", ['initial_guess.name="ompl"']))
    guesser, robot = planner.pipeline.initial_guess, planner.robot
    states = guesser.states(robot, planner.scene, np.linspace(0.0, 1.0, 22))
    assert guesser.report()["curves"] == "joint_space" and guesser.report()["status"] == "found"
    np.testing.assert_allclose(states[:, 0], robot.initial_state(planner.scene), atol=1e-9)
    own = robot.initial_guess(planner.scene, np.array([1.0]))[:, 0]
    np.testing.assert_allclose(states[: robot.nv, -1], own[: robot.nv], atol=1e-9)  # the goal configuration
    layout = robot.primitive_layout()
    posed = np.asarray(robot.vertex_function.map(22)(states)).T.reshape((22,) + layout.vertices.shape)
    clearance = CoalBroadPhase().distances(layout.with_vertices(posed), planner.scene.obstacle_primitives)
    assert clearance.min() > 0.0
    result = planner.solve()
    assert result.success and result.between_samples == "bound", result.summary()


def test_the_swept_re_solve_reuses_the_global_path():
    """The sample-wise solve of the parallel slot fails and the swept one follows on a second planner: it starts
    from the same OMPL path, searched once."""
    result = sephyr.solve(sephyr.load_config(PARKING, ['scenario.slot="parallel"']))
    assert result.finish.get("then") == "swept"
    assert result.solver_stats["initial_guess"]["reused"] is True
