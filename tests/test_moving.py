"""Moving obstacles: motions from TOML, the swept hull of a moving polygon, solves certified by Coal at every time."""

from __future__ import annotations

import types

import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from sephyr.certify import certify
from sephyr.motion import Motion, motion_from_config
from sephyr.shapes import Box, shape_from_config
from sephyr.shapes.distance import core_distance_2d
from sephyr.slots import _swept_polygon

coal_reference = pytest.importorskip("coal_reference")
MOVING = ROOT / "examples" / "moving.toml"

CROSSING = [
    {"shape": "box", "center": [2.0, -2.0], "size": [0.6, 0.6], "velocity": [0.0, 0.4]},
    {"shape": "circle", "center": [1.0, 1.5], "radius": 0.3, "velocity": [0.0, -0.3]},
    {"shape": "box", "center": [3.0, 0.8], "size": [0.4, 0.4], "waypoints": [[0.0, 0.0, 0.0], [5.0, 0.0, -1.0]]},
]


def crossing(**sections):
    return scene_config(CROSSING, start=(0.0, 0.0), goal=(4.0, 0.0), **sections)


def test_a_constant_velocity_and_waypoints_displace_as_documented():
    assert np.allclose(Motion(velocity=np.array([1.0, -2.0])).displacement([0.0, 0.5]), [[0, 0], [0.5, -1.0]])
    m = motion_from_config({"waypoints": [[1.0, 0.0, 0.0], [3.0, 2.0, 0.0]]}, "o", 2)
    assert np.allclose(m.displacement([0.0, 2.0, 9.0]), [[0, 0], [1.0, 0], [2.0, 0]])  # held before and after


@pytest.mark.parametrize(
    "table, key",
    [
        ({"velocity": [1.0]}, "o.velocity"),
        ({"velocity": [1.0, 0.0], "waypoints": [[0, 0, 0]]}, "o.waypoints"),
        ({"waypoints": [[1.0, 0, 0], [1.0, 1, 0]]}, "o.waypoints"),
        ({"waypoints": [[0.0, 0.0]]}, "o.waypoints"),
        ({"velocity": ["fast", 0]}, "o.velocity"),
    ],
)
def test_bad_motions_name_their_key(table, key):
    with pytest.raises(sephyr.ConfigError) as info:
        motion_from_config(table, "o", 2)
    assert info.value.key == key


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=3, max_size=8),
    st.tuples(st.floats(-3, 3), st.floats(-3, 3)),
)
def test_the_swept_polygon_is_the_hull_of_both_poses(points, delta):
    points = np.array(points)
    try:
        hull = ConvexHull(points)
    except Exception:  # degenerate input: no polygon
        return
    if hull.volume < 1e-3:
        return
    polygon = points[hull.vertices]  # counter-clockwise
    v = len(polygon)
    padded = np.concatenate([polygon, np.repeat(polygon[-1:], 8 - v, axis=0)])[None]
    mask = np.arange(8) < v
    d = np.array(delta)[None]
    swept, keep = _swept_polygon(padded, mask, d)
    expected = ConvexHull(np.vstack([polygon, polygon + d[0]]))
    kept = swept[0][keep[0]]
    assert ConvexHull(kept).volume == pytest.approx(expected.volume, rel=1e-6, abs=1e-9)
    # every intermediate pose lies inside the swept polygon as the kernels read it (padded, masked copies kept)
    for s in (0.0, 0.3, 1.0):
        inner = (polygon + s * d[0]).mean(axis=0)
        assert core_distance_2d(inner[None, None], swept[0][None]) <= 1e-9


def exact_clearance_over_time(result: sephyr.Result, refine: int = 20) -> float:
    """Coal's signed distance of the robot to every moving obstacle where it is, on a fine time grid."""
    radius = result.config["robot"]["radius"]
    states, times = np.asarray(result.trajectory), np.asarray(result.times)
    fine_t = np.linspace(times[0], times[-1], (len(times) - 1) * refine + 1)
    fine = np.column_stack([np.interp(fine_t, times, states[:, i]) for i in range(2)])  # ṗ = v: straight lines
    best = np.inf
    for table in result.scene["obstacles"]:
        shape = shape_from_config({k: v for k, v in table.items() if k not in ("velocity", "waypoints")}, "o")
        motion = motion_from_config(table, "o", 2)
        shift = motion.displacement(fine_t + result.scene.get("time", 0.0)) if motion else np.zeros_like(fine)
        for p, s in zip(fine, shift, strict=True):
            d = coal_reference.signed_distance(
                p[None], radius, "point", shape.vertices + s, shape.inflation, shape.core
            )
            best = min(best, d)
    return best


@pytest.mark.parametrize("formulation", ["decoupled", "coupled"])
def test_a_moving_scene_solves_collision_free_at_every_time_by_coal(formulation):
    result = sephyr.solve(crossing(formulation={"name": formulation}))
    assert result.success, result.summary()
    assert not result.inter_sample_collision
    assert exact_clearance_over_time(result) >= -1e-6


def test_the_static_reading_of_the_same_scene_would_collide():
    """The obstacles really move across the path: the plan that avoids them where they are is no static plan."""
    result = sephyr.solve(crossing())
    static = []
    for table in result.scene["obstacles"]:
        static.append({k: v for k, v in table.items() if k not in ("velocity", "waypoints")})
    config = crossing()
    config["scenario"]["obstacles"] = static
    assert sephyr.solve(config).objective != pytest.approx(result.objective, rel=1e-3)


def test_the_certificate_reads_the_obstacles_where_they_are():
    """The straight line through where a box *was* is clear; where the box is at each time, it is not."""
    config = scene_config(
        [{"shape": "box", "center": [2.0, 3.0], "size": [1.0, 1.0], "velocity": [0.0, -0.6]}],
        start=(0.0, 0.0),
        goal=(4.0, 0.0),
        transcription={"name": "multiple_shooting", "N": 20, "horizon": 10.0},
    )
    planner = sephyr.Planner(config)
    planner.solve()
    ocp = planner.ocp
    straight = ocp.nlp.bounds()["x0"]  # the initial guess: the straight line, 0.2 m/s
    cert, _ = certify(ocp, straight, planner.pipeline.certifier, refine=1, margin=0.0, tolerance=1e-6)
    # at t = 5 s the box is centred on the line at x = 2, where the straight line is then
    assert cert.min_clearance < -0.3
    assert cert.worst_pair["time"] == pytest.approx(5.0)
    static = {
        **config,
        "scenario": {**config["scenario"], "obstacles": [{"shape": "box", "center": [2.0, 3.0], "size": [1.0, 1.0]}]},
    }
    planner = sephyr.Planner(static)
    planner.solve()
    assert planner.ocp.nlp.n_variables == straight.size
    cert, _ = certify(planner.ocp, straight, planner.pipeline.certifier, refine=1, margin=0.0, tolerance=1e-6)
    assert cert.min_clearance > 2.0


def test_a_moving_scene_is_recorded_with_its_motions_and_resolves_alike():
    result = sephyr.solve(crossing())
    again = sephyr.solve(result.config)
    assert again.objective == pytest.approx(result.objective, rel=1e-9)
    assert any("velocity" in o for o in result.scene["obstacles"])
    assert any("waypoints" in o for o in result.scene["obstacles"])


def test_moving_obstacles_need_a_fixed_horizon():
    config = crossing(transcription={"name": "multiple_shooting", "N": 20, "free_time": True})
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.Planner(config)
    assert info.value.key == "transcription.free_time"


def test_a_velocity_change_inside_a_swept_interval_is_taken_by_the_decoupled_formulation_refused_by_the_coupled():
    config = crossing(transcription={"name": "multiple_shooting", "N": 20, "horizon": 10.0})
    config["scenario"]["obstacles"][2]["waypoints"] = [[0.0, 0.0, 0.0], [5.25, 0.0, -1.0]]  # dt = 0.5: inside
    result = sephyr.Planner(config).solve()
    assert result.success, result.summary()
    assert exact_clearance_over_time(result) >= -1e-6
    config["formulation"] = {"name": "coupled"}  # its NLP holds the obstacle at the interval's two ends
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.Planner(config)
    assert info.value.key == "scenario.obstacles[2].waypoints" and "decoupled" in str(info.value)
    config["formulation"] = {"name": "coupled", "between_samples": "samples"}
    result = sephyr.Planner(config).solve()  # the sample-wise planes take any motion: it builds and solves
    assert result.solver_status == "Solve_Succeeded" and result.collision_free


def test_the_coupled_formulation_refuses_a_scene_whose_bends_need_more_points_than_it_was_built_with():
    """Hull slots (a turning rectangle) hold each obstacle at both ends of an interval and at every waypoint
    inside; the coupled NLP was built for the config's constant velocities (none inside), so a scene whose path
    bends inside an interval is refused, naming the way out, not a numpy error."""
    import dataclasses

    planner = sephyr.Planner(
        sephyr.load_config(ROOT / "examples" / "unicycle_moving.toml", ['formulation.name="coupled"'])
    )
    scene = planner.scene
    bent = [
        None
        if m is None
        else Motion(
            waypoint_times=np.array([0.0, 5.25, 10.0]),
            waypoint_offsets=m.displacement([0.0, 5.25, 10.0]) * [[1.0], [0.5], [1.0]],
        )
        for m in scene.motions
    ]
    with pytest.raises(sephyr.ConfigError) as info:
        planner.solve(dataclasses.replace(scene, motions=bent, info=dict(scene.info)))
    assert info.value.key == "scenario.obstacles" and "decoupled" in str(info.value)


def test_an_obstacle_that_darts_across_the_path_and_back_within_one_interval_is_avoided_then():
    """Between the samples at 5.0 s and 5.5 s the box darts down onto the robot's straight path and back: at both
    samples it is 1.2 m off the path. The swept hull of its two end poses would not see it (the straight line is
    clear at every sample); the hull of its poses at the ends and at the waypoint does, and the plan keeps clear of
    it at every instant (Coal at 5.25 s itself, and on a fine grid)."""
    dart = {"shape": "box", "center": [2.1, 1.2], "size": [0.4, 0.4]}
    dart["waypoints"] = [[5.0, 0.0, 0.0], [5.25, 0.0, -1.2], [5.5, 0.0, 0.0]]
    config = scene_config([dart], start=(0.0, 0.0), goal=(4.0, 0.0))
    config["transcription"] = {"name": "multiple_shooting", "N": 20, "horizon": 10.0}
    planner = sephyr.Planner(config)
    straight = planner.solve(warm_start=None)
    assert straight.success, straight.summary()
    assert straight.proven_clearance >= -1e-6 and straight.between_samples
    at = (
        np.interp(5.25, straight.times, np.asarray(straight.trajectory)[:, 0]),
        np.interp(5.25, straight.times, np.asarray(straight.trajectory)[:, 1]),
    )
    box = Box([2.1, 0.0], [0.4, 0.4])
    radius = straight.config["robot"]["radius"]
    assert coal_reference.signed_distance(np.array([at]), radius, "point", box.vertices, 0.0, box.core) >= -1e-6
    assert exact_clearance_over_time(straight, refine=40) >= -1e-6
    # the straight line, which the ends' hull would have let through, is hit at 5.25 s
    line = 4.0 * 5.25 / 10.0
    assert coal_reference.signed_distance(np.array([[line, 0.0]]), radius, "point", box.vertices, 0.0, box.core) < -0.1


def test_crossing_rectangles_cross_the_path_within_their_window():
    planner = sephyr.Planner(sephyr.load_config(MOVING))
    scene = planner.scene
    assert scene.moving and len(scene.obstacles) == 4
    lane = scene.start[1]
    for box, motion in zip(scene.obstacles, scene.motions, strict=True):
        assert isinstance(box, Box)
        t = (lane - box.vertices.mean(axis=0)[1]) / motion.velocity[1]
        assert 1.0 <= t <= 8.0
    again = sephyr.Planner(sephyr.load_config(MOVING)).scene
    assert np.array_equal(again.obstacle_primitives.vertices, scene.obstacle_primitives.vertices)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop", "sqpmethod"])
def test_the_moving_example_solves_with_every_solver_and_is_certified(solver):
    result = sephyr.Planner(sephyr.load_config(MOVING, [f'solver.name="{solver}"'])).solve()
    assert result.success, result.summary()
    assert exact_clearance_over_time(result) >= -1e-6


def test_a_waypoint_on_the_grid_up_to_rounding_is_on_the_grid():
    """A re-plan at t = 0.4 s with dt = 0.4 s puts a sample at 0.4 + 24 · 0.4 = 10.000000000000002: a waypoint at
    10 s is on the grid (it was refused as "inside a sample interval"); one a millisecond off is still refused."""
    from sephyr.slots import check_linear_within

    samples = 0.4 * np.arange(25)
    assert 0.4 + samples[-1] != 10.0  # the rounding this is about
    for waypoint, refused in ((10.0, False), (9.999, True)):
        motion = motion_from_config({"waypoints": [[0.0, 0.0, 0.0], [waypoint, 1.0, 0.0]]}, "o", 2)
        scene = types.SimpleNamespace(time=0.4, motions=[motion])
        if refused:
            with pytest.raises(sephyr.ConfigError, match="inside a sample interval"):
                check_linear_within(scene, samples)
        else:
            check_linear_within(scene, samples)
