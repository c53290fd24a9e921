"""Arms from URDF: symbolic FK against Pinocchio, IK, broad-phase backends, the UR5 problem."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT
from hypothesis import example, given, settings
from hypothesis import strategies as st
from sephyr.errors import ConfigError
from sephyr.manager import PluginManager
from sephyr.shapes import Box, Capsule, Primitives, Sphere

pin = pytest.importorskip("pinocchio")
from sephyr.plugins.robots.kinematics import forward_kinematics  # noqa: E402
from sephyr.plugins.robots.ur5 import UR5  # noqa: E402
from sephyr.plugins.robots.urdf import UrdfRobot  # noqa: E402

coal_reference = pytest.importorskip("coal_reference")
TEST_ARM = ROOT / "tests" / "data" / "test_arm.urdf"


@pytest.fixture(scope="module", params=["ur5", "test_arm"])
def robot(request):
    return UR5() if request.param == "ur5" else UrdfRobot(urdf=str(TEST_ARM), end_effector="tool")


def test_symbolic_fk_matches_pinocchio(robot):
    """Every joint frame, every frame of the model and the collision vertices, on random configurations."""
    q = ca.SX.sym("q", robot.nv)
    poses = forward_kinematics(robot.model, robot.specs, q)
    fk = ca.Function("fk", [q], [ca.horzcat(*[ca.vertcat(ca.vec(R), p) for R, p in poses])])
    vertices = ca.Function("v", [q], [robot.vertices(ca.vertcat(q, ca.SX.zeros(robot.nv)))])
    data = robot.model.createData()
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(robot.qmin), robot.qmin, -np.pi)
    hi = np.where(np.isfinite(robot.qmax), robot.qmax, np.pi)
    for _ in range(25):
        qq = rng.uniform(lo, hi)
        pin.forwardKinematics(robot.model, data, robot.pinocchio_q(qq))
        pin.updateFramePlacements(robot.model, data)
        ours = np.asarray(fk(qq))
        for i in range(robot.model.njoints):
            np.testing.assert_allclose(ours[:9, i].reshape(3, 3, order="F"), data.oMi[i].rotation, atol=1e-9)
            np.testing.assert_allclose(ours[9:, i], data.oMi[i].translation, atol=1e-9)
        np.testing.assert_allclose(robot.end_effector(qq), data.oMf[robot.ee_frame].translation, atol=1e-12)
        np.testing.assert_allclose(
            np.asarray(ca.Function("e", [q], [robot.end_effector_position(q)])(qq)).ravel(),
            data.oMf[robot.ee_frame].translation,
            atol=1e-9,
        )
        v = np.asarray(vertices(qq))
        for n, (joint, _, shape) in enumerate(robot.primitives):
            M = data.oMi[joint]
            expected = shape.vertices @ np.asarray(M.rotation).T + M.translation
            np.testing.assert_allclose(v[2 * n : 2 * n + len(expected)], expected, atol=1e-9)


def test_urdf_collision_geometry_becomes_capsules_and_spheres():
    arm = UrdfRobot(urdf=str(TEST_ARM), end_effector="tool")
    kinds = {(link, shape.kind) for _, link, shape in arm.primitives}
    assert kinds == {("link1", "capsule"), ("link3", "sphere")}
    cap = next(s for _, l, s in arm.primitives if l == "link1")
    np.testing.assert_allclose(cap.vertices, [[0, 0, 0], [0, 0, 0.3]], atol=1e-12)  # cylinder axis, in the joint frame
    assert cap.inflation == 0.04
    np.testing.assert_allclose(arm.qmin[[0, 2, 3]], [-3, 0, -2])
    assert np.isinf(arm.qmin[1])  # the continuous joint


def test_skeleton_capsules_and_link_selection():
    ur5 = UR5()
    assert [l for _, l, _ in ur5.primitives] == [
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    ]
    only = UR5(collision_links=["wrist_3_link"])
    assert [l for _, l, _ in only.primitives] == ["wrist_3_link"]
    custom = UR5(
        capsules=[
            {"link": "forearm_link", "a": [0, 0, 0], "b": [0, 0, 0.39], "radius": 0.06},
            {"link": "tool0", "center": [0, 0, 0.05], "radius": 0.04},
        ]
    )
    assert [s.kind for _, _, s in custom.primitives] == ["capsule", "sphere"]
    with pytest.raises(ConfigError, match="no link 'elbow'"):
        UR5(collision_links=["elbow"])
    with pytest.raises(ConfigError, match="end_effector"):
        UrdfRobot(urdf=str(TEST_ARM), end_effector="hand")
    with pytest.raises(ConfigError, match="no file"):
        UrdfRobot(urdf="missing.urdf", end_effector="tool")


def test_inverse_kinematics(robot):
    rng = np.random.default_rng(3)
    lo = np.where(np.isfinite(robot.qmin), robot.qmin, -np.pi)
    hi = np.where(np.isfinite(robot.qmax), robot.qmax, np.pi)
    for _ in range(5):
        goal = robot.end_effector(rng.uniform(lo, hi))
        q = robot.inverse_kinematics(goal, np.zeros(robot.nv))
        assert np.linalg.norm(robot.end_effector(q) - goal) < 1e-8
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    with pytest.raises(ConfigError, match="out of reach"):
        robot.inverse_kinematics([5.0, 5.0, 5.0], np.zeros(robot.nv), restarts=2)


def test_the_goal_configuration_turns_no_joint_a_whole_turn_more_than_needed():
    """The UR5's joints span two turns: a random restart's solution is moved by whole turns to the angles
    nearest the start (seed 2, pair 7 of its boxes turned the base 6.6 rad where 0.3 rad did, and the motion
    then cut a box between samples)."""
    from sephyr.pipeline import build

    config = sephyr.load_config(ROOT / "examples" / "ur5.toml", ["scenario.seed=2", "scenario.pair=7"])
    pipe = build(config)
    robot, scene = pipe.robot, pipe.scenario.build(pipe.robot)
    start = np.asarray(scene.start, float)
    chosen = robot.initial_guess(scene, np.array([0.0, 1.0]))[: robot.nv, -1]
    np.testing.assert_allclose(robot.end_effector(chosen), scene.goal, atol=1e-8)
    wide = (robot.qmax - robot.qmin) > 2 * np.pi + 1e-6  # the elbow spans exactly one turn
    assert wide.any()
    assert np.all(np.abs(chosen - start)[wide] <= np.pi + 1e-9)
    rng = np.random.default_rng(5)
    for _ in range(20):  # any angle comes back to the one nearest the seed, within the limits
        q = rng.uniform(robot.qmin, robot.qmax)
        turned = robot._nearest_turns(q, start, robot.qmin, robot.qmax)
        np.testing.assert_allclose(robot.end_effector(turned), robot.end_effector(q), atol=1e-12)
        assert np.all(np.abs(turned - start)[wide] <= np.pi + 1e-9)
        assert np.all(turned >= robot.qmin) and np.all(turned <= robot.qmax)


# -- broad-phase backends agree ---------------------------------------------------------
coord = st.floats(-1.0, 1.0)
point = st.tuples(coord, coord, coord)


@st.composite
def robot_primitive(draw):
    if draw(st.booleans()):
        return Sphere(draw(point), draw(st.floats(0.02, 0.3)))
    a, b = np.array(draw(point)), np.array(draw(point))
    if np.linalg.norm(a - b) < 1e-3:
        b = a + [0.1, 0, 0]
    return Capsule(a, b, draw(st.floats(0.02, 0.3)))


@st.composite
def obstacle(draw):
    if draw(st.integers(0, 3)) == 0:
        return draw(robot_primitive())
    rpy = [draw(st.floats(-180, 180)), draw(st.floats(-89, 89)), draw(st.floats(-180, 180))]
    return Box(draw(point), [draw(st.floats(0.05, 1.0)) for _ in range(3)], rpy)


@settings(max_examples=120, deadline=None)
@given(robot_primitive(), obstacle())
# FCL: 0.03276 m where the distance is 0.03125 m (found by hypothesis on 2026-12-14)
@example(Capsule([0.5, 0.0, 0.0], [0.25, 0.0, 0.0], 0.0625), Box([0.09375, 0.0, 0.0], [0.125, 1.0, 1.0], [0, 0, 0.25]))
def test_coal_fcl_and_analytic_agree(a, b):
    registry = PluginManager(blocked=[]).registry("broad_phase")
    robot = Primitives.from_shapes([a]).pad_to(2)
    obstacles = Primitives.from_shapes([b])
    values = {}
    for name in ("analytic", "coal", "fcl"):
        cls = registry.get(name)
        values[name] = (
            float(cls().distances(robot.with_vertices(robot.vertices[None]), obstacles)[0, 0, 0]),
            cls.tolerance,
        )
    exact, _ = values["analytic"]
    crossing = (
        b.core in ("point", "segment") and exact < 0
    )  # Coal/FCL under-report crossing swept cores (docs/method.md)
    for name, (value, tol) in values.items():
        if crossing:
            assert value >= exact - 1e-9, name
        else:
            assert value == pytest.approx(exact, abs=max(tol, 1e-9) * 10), (name, a.to_config(), b.to_config())


# -- the configuration-to-point OCP --------------------------------------------------------------
@pytest.fixture(scope="module")
def ur5_result():
    return sephyr.solve(ROOT / "examples" / "ur5.toml")


def test_ur5_example_reaches_the_goal_collision_free(ur5_result):
    r = ur5_result
    assert r.success, r.summary()
    ur5 = UR5()
    q_final = np.array(r.trajectory[-1][:6])
    assert np.linalg.norm(ur5.end_effector(q_final) - np.array(r.scene["goal"])) <= 1e-4
    np.testing.assert_allclose(r.trajectory[-1][6:], 0.0, atol=1e-6)
    assert r.final_time_s > 0 and r.times[-1] == pytest.approx(r.final_time_s)
    # exact Coal distances over every collision link and every sample
    from sephyr.shapes import shape_from_config

    boxes = [shape_from_config(t, "o") for t in r.scene["obstacles"]]
    data = ur5.model.createData()
    worst = np.inf
    for row in r.trajectory:
        pin.forwardKinematics(ur5.model, data, ur5.pinocchio_q(np.array(row[:6])))
        for joint, _, shape in ur5.primitives:
            posed = shape.transformed(data.oMi[joint].rotation, data.oMi[joint].translation)
            for box in boxes:
                worst = min(worst, coal_reference.shape_distance(posed, box))
    assert worst >= -1e-6
    assert worst == pytest.approx(r.min_clearance, abs=1e-6)
    assert r.config["robot"]["urdf"].endswith("ur5_robot.urdf")


def test_ur5_limits_are_respected(ur5_result):
    traj = np.array(ur5_result.trajectory)
    ur5 = UR5()
    assert np.all(np.abs(traj[:, 6:]) <= ur5.vmax + 1e-7)
    assert np.all(np.abs(np.array(ur5_result.controls)) <= ur5.amax + 1e-7)


def test_ur5_coupled_formulation_works_unchanged():
    # with sample-wise hyperplanes this pair's coupled optimum cuts between two samples, which
    # certify.between_samples = "fail" (the default) refuses and "warn" reports
    warn = ["scenario.pair=1", 'certify.between_samples="warn"', 'formulation.between_samples="samples"']
    r = sephyr.solve(sephyr.load_config(ROOT / "examples" / "ur5.toml", [*warn, 'formulation.name="coupled"']))
    d = sephyr.solve(sephyr.load_config(ROOT / "examples" / "ur5.toml", warn))
    assert r.success and d.success and r.inter_sample_collision
    assert r.config["formulation"]["between_samples"] == "samples" and r.collision_free  # clear at the samples
    assert d.final_time_s == pytest.approx(r.final_time_s, rel=0.05)


def test_ur5_defaults_keep_whole_intervals_clear_and_prove_it():
    # by default this pair's sample-wise plan cuts, so swept hyperplanes (hulls of both ends grown by the arm's
    # chord margin) solve it again from that plan
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "ur5.toml", ["scenario.pair=3"]))
    assert result.success and result.between_samples == "bound", result.summary()
    assert result.finish["then"] == "swept" and result.first_solver_status == "inter_sample_collision"
    assert result.proven_clearance >= -1e-6 and not result.inter_sample_collision
    sample_only = sephyr.solve(
        sephyr.load_config(ROOT / "examples" / "ur5.toml", ["scenario.pair=3", 'formulation.between_samples="samples"'])
    )
    assert sample_only.status == "inter_sample_collision" and sample_only.min_clearance_continuous < -0.005


def test_random_cuboids_are_seeded_and_starts_are_free():
    from sephyr.plugins.scenarios.random_cuboids import RandomCuboids

    ur5 = UR5()
    a = RandomCuboids(seed=4, pair=3).build(ur5)
    b = RandomCuboids(seed=4, pair=3).build(ur5)
    assert a.to_dict() == b.to_dict()
    c = RandomCuboids(seed=4, pair=5).build(ur5)
    assert a.to_dict()["obstacles"] == c.to_dict()["obstacles"] and a.to_dict()["start"] != c.to_dict()["start"]
    with pytest.raises(ConfigError, match="pair"):
        RandomCuboids(pair=20)


def test_limits_from_the_urdf_are_overridable():
    ur5 = UR5(
        position_lower=[-1] * 6, position_upper=[1] * 6, velocity_limit=0.5, acceleration_limit=[2, 2, 2, 3, 3, 3]
    )
    np.testing.assert_array_equal(ur5.qmin, -np.ones(6))
    np.testing.assert_array_equal(ur5.vmax, 0.5 * np.ones(6))
    np.testing.assert_array_equal(ur5.amax, [2, 2, 2, 3, 3, 3])
    _, hi = ur5.state_bounds()
    np.testing.assert_array_equal(hi, np.r_[np.ones(6), 0.5 * np.ones(6)])
    np.testing.assert_allclose(UR5().qmax, [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)  # the URDF's
    with pytest.raises(ConfigError, match="position_lower"):
        UR5(position_lower=[0] * 5)
    with pytest.raises(ConfigError, match="exceeds"):
        UR5(position_lower=[2] * 6, position_upper=[1] * 6)


def test_ur5_among_moving_boxes_is_clear_of_each_where_it_is_then_by_pinocchio_and_coal():
    """3D moving obstacles (sample-wise planes): every sample against the boxes displaced to its time."""
    from sephyr.motion import MOTION_KEYS, motion_from_config
    from sephyr.shapes import shape_from_config

    config = sephyr.load_config(ROOT / "examples" / "ur5.toml", ["transcription.free_time=false"])
    planner = sephyr.Planner(config)
    scene = planner.scene
    obstacles = [o.to_config() for o in scene.obstacles]
    obstacles[0]["velocity"] = [0.0, 0.1, 0.0]
    obstacles[1]["waypoints"] = [[0.0, 0.0, 0.0, 0.0], [1.5, 0.0, 0.0, 0.2]]
    data = config.to_dict()
    data["scenario"] = {
        "name": "explicit",
        "start": scene.start.tolist(),
        "goal": scene.goal.tolist(),
        "obstacles": obstacles,
    }
    r = sephyr.solve(data)
    assert r.success, r.summary()
    ur5 = UR5()
    pin_data = ur5.model.createData()
    worst = np.inf
    for row, t in zip(r.trajectory, r.times, strict=True):
        pin.forwardKinematics(ur5.model, pin_data, ur5.pinocchio_q(np.array(row[:6])))
        for joint, _, shape in ur5.primitives:
            posed = shape.transformed(pin_data.oMi[joint].rotation, pin_data.oMi[joint].translation)
            for table in r.scene["obstacles"]:
                box = shape_from_config({k: v for k, v in table.items() if k not in MOTION_KEYS}, "o")
                motion = motion_from_config(table, "o", 3)
                if motion is not None:
                    box = box.transformed(np.eye(3), motion.displacement(t)[0])
                worst = min(worst, coal_reference.shape_distance(posed, box))
    assert worst >= -1e-6
    assert worst == pytest.approx(r.min_clearance, abs=1e-6)


def test_urdf_boxes_are_robot_primitives_and_the_skeleton_only_comes_when_asked_for(tmp_path):
    # a 0.3 m box on link3 instead of its sphere: an obstacle 0.1 m inside it once passed as collision-free
    boxed = tmp_path / "boxed.urdf"
    boxed.write_text(TEST_ARM.read_text().replace('<sphere radius="0.05"/>', '<box size="0.3 0.3 0.3"/>'))
    robot = UrdfRobot(urdf=str(boxed), end_effector="tool")
    box = next(shape for _, link, shape in robot.primitives if link == "link3")
    assert box.kind == "polytope" and len(box.vertices) == 8 and box.inflation == 0.0
    layout = robot.primitive_layout()
    q = np.array([0.3, -0.4, 0.05, 0.2])
    posed = layout.with_vertices(np.asarray(robot.vertex_function(np.concatenate([q, 0 * q]))).reshape(layout.n, -1, 3))
    j = [p[1] for p in robot.primitives].index("link3")
    centre = posed.vertices[j][layout.mask[j]].mean(axis=0)
    inside = Primitives.from_shapes([Sphere(centre + [0.05, 0.0, 0.0], 0.01)])
    for name in ("analytic", "coal"):
        backend = PluginManager(blocked=[]).get("broad_phase", name)()
        assert backend.distances(posed.with_vertices(posed.vertices[None]), inside)[0, j, 0] < -0.05
    bare = tmp_path / "bare.urdf"
    bare.write_text(re.sub(r"<collision>.*?</collision>", "", TEST_ARM.read_text()))
    with pytest.raises(ConfigError, match=r"has no collision geometry; accepted: robot\.capsules"):
        UrdfRobot(urdf=str(bare), end_effector="tool")
    skeleton = UrdfRobot(urdf=str(boxed), end_effector="tool", geometry="skeleton")  # only when asked for
    assert {s.kind for _, _, s in skeleton.primitives} == {"capsule"}


def test_a_mesh_nobody_can_find_names_the_way_out(tmp_path):
    meshed = tmp_path / "meshed.urdf"
    meshed.write_text(
        TEST_ARM.read_text().replace('<sphere radius="0.05"/>', '<mesh filename="package://nowhere/link.stl"/>')
    )
    with pytest.raises(ConfigError, match=r"cannot load the collision geometry of meshed\.urdf.*robot\.package_dirs"):
        UrdfRobot(urdf=str(meshed), end_effector="tool")
    with pytest.raises(ConfigError, match=r"robot\.package_dirs\[0\]: no folder"):
        UrdfRobot(urdf=str(meshed), end_effector="tool", package_dirs=[str(tmp_path / "missing")])


@pytest.mark.parametrize(
    ("locked", "fragment"),
    [
        ({"j9": 0.0}, r"robot\.locked_joints\.j9: no one-degree-of-freedom joint 'j9'"),
        ({"j3": "open"}, r"robot\.locked_joints\.j3: got 'open'"),
        ({"j1": 99.0}, r"robot\.locked_joints\.j1: 99\.0 is outside the joint's limits"),
    ],
)
def test_locked_joints_are_checked(locked, fragment):
    with pytest.raises(ConfigError, match=fragment):
        UrdfRobot(urdf=str(TEST_ARM), end_effector="tool", locked_joints=locked)


def test_a_locked_joint_leaves_the_plan_and_stays_where_it_was_locked():
    locked = UrdfRobot(urdf=str(TEST_ARM), end_effector="tool", locked_joints={"j3": 0.07})
    full = UrdfRobot(urdf=str(TEST_ARM), end_effector="tool")
    assert (locked.nv, full.nv) == (3, 4)
    q = np.array([0.3, -0.4, 0.2])
    np.testing.assert_allclose(locked.end_effector(q), full.end_effector(np.array([0.3, -0.4, 0.07, 0.2])), atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(locked.vertex_function(np.concatenate([q, 0 * q]))),
        np.asarray(full.vertex_function(np.array([0.3, -0.4, 0.07, 0.2, 0, 0, 0, 0]))),
        atol=1e-12,
    )


@pytest.fixture(scope="module")
def panda():
    from sephyr.plugins.robots.panda import Panda

    return Panda()


def test_the_panda_keeps_its_link_meshes_hand_and_fingers(panda):
    links = [link for _, link, _ in panda.primitives]
    assert links[:9] == [f"panda_link{i}" for i in range(8)] + ["panda_hand"]
    assert links.count("panda_leftfinger") == links.count("panda_rightfinger") == 4  # the URDF's boxes
    assert panda.nv == 7  # the fingers are locked
    meshes = [s for _, _, s in panda.primitives[:9]]
    assert all(len(s.vertices) <= 12 and 0 < s.inflation < 0.03 for s in meshes)
    assert panda.chord_deviation(np.zeros((14, 2)), np.zeros((7, 1)), np.ones(1)) is not None  # all revolute


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
@example(42844)  # Coal's default GJK tolerance put a finger's box 1.8e-6 m nearer than the mesh it covers
def test_panda_primitives_cover_its_meshes_by_coal_on_the_meshes_themselves(panda, seed):
    """Posed by Pinocchio (not sephyr's FK), each mesh is at least as far from a box as its primitive, and at
    most the primitive's inflation (the simplification's error) farther."""
    import coal

    rng = np.random.default_rng(seed)
    model = panda.full_model
    geometry = pin.buildGeomFromUrdf(model, panda.urdf, pin.COLLISION, package_dirs=panda._package_dirs())
    data, gdata = model.createData(), geometry.createData()
    q_full = pin.neutral(model)
    q = rng.uniform(panda.qmin, panda.qmax)
    q_full[:7], q_full[7:] = q, 0.04
    pin.updateGeometryPlacements(model, data, geometry, gdata, q_full)
    box = Box(rng.uniform(-0.5, 0.5, 3), rng.uniform(0.05, 0.3, 3), list(rng.uniform(0, 90, 3)))
    box_geometry = coal.Box(*(2 * np.asarray(box_half(box))))
    box_pose = coal.Transform3s(box_frame_rotation(box), box.vertices.mean(axis=0))
    layout = panda.primitive_layout()
    posed = np.asarray(panda.vertex_function(np.concatenate([q, 0 * q]))).reshape(layout.n, -1, 3)
    ours = (
        PluginManager(blocked=[])
        .get("broad_phase", "coal")()
        .distances(layout.with_vertices(posed[None]), Primitives.from_shapes([box]))[0, :, 0]
    )
    request = coal.DistanceRequest()  # as tight as the backend's: the default's GJK tolerance gave 1.8e-6 m off
    request.gjk_tolerance = request.epa_tolerance = 1e-10
    for j, obj in enumerate(geometry.geometryObjects):
        result = coal.DistanceResult()
        mesh = coal.distance(obj.geometry, gdata.oMg[j], box_geometry, box_pose, request, result)
        if mesh <= 0 or ours[j] <= 0:
            assert ours[j] <= max(mesh, 0.0) + 1e-6  # touching the mesh always shows
            continue
        assert ours[j] <= mesh + 1e-6
        # the simplification's error (how tight the cover is, not whether it covers): with coal 3.0.3 and
        # example-robot-data 6.0.0 a finger's box came out 4e-6 m beyond its inflation
        assert ours[j] >= mesh - layout.inflation[j] - 1e-5


def box_half(box: Box) -> np.ndarray:
    from sephyr.shapes.shapes import box_frame

    return box_frame(box.vertices[None])[2][0]


def box_frame_rotation(box: Box) -> np.ndarray:
    from sephyr.shapes.shapes import box_frame

    return box_frame(box.vertices[None])[1][0].T


def test_an_explicit_arm_scene_of_mixed_shapes_warns_nothing_and_draws_spheres_at_their_size(tmp_path):
    """A sphere padded to eight vertices beside a box made box_frame divide by zero (a RuntimeWarning)."""
    import warnings

    config = {
        "robot": {"name": "ur5"},
        "scenario": {
            "name": "explicit",
            "start": [0.0, -1.0, 1.0, 0.0, 0.0, 0.0],
            "goal": [0.3, 0.3, 0.5],
            "obstacles": [
                {"shape": "box", "center": [0.4, 0.3, 0.3], "size": [0.1, 0.1, 0.1]},
                {"shape": "sphere", "center": [-0.4, 0.3, 0.3], "radius": 0.1},
                {"shape": "capsule", "a": [0.0, -0.5, 0.2], "b": [0.1, -0.5, 0.4], "radius": 0.05},
            ],
        },
        "transcription": {"N": 10, "horizon": 2.0},
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = sephyr.solve(config)
        result.plot(tmp_path / "arm.png")
    assert result.success and (tmp_path / "arm.png").stat().st_size > 0


def test_the_goal_configuration_is_searched_clear_of_the_obstacles():
    """A redundant arm reaches most points in several ways: the IK restarts past one inside a box (seed 1,
    pair 2 of the Panda's boxes put the first one 7 cm deep) rather than reporting the scene as bad input."""
    from sephyr.pipeline import build
    from sephyr.shapes.distance import pairwise

    config = sephyr.load_config(ROOT / "examples" / "panda.toml", ["scenario.seed=1", "scenario.pair=2"])
    pipe = build(config)
    robot, scene = pipe.robot, pipe.scenario.build(pipe.robot)
    layout = robot.primitive_layout()

    def depth(q):
        posed = np.asarray(robot.vertex_function(np.concatenate([q, 0 * q]))).reshape(layout.n, -1, 3)
        return pairwise(layout.with_vertices(posed), scene.obstacle_primitives).min()

    first = robot.inverse_kinematics(scene.goal, np.asarray(scene.start, float))
    assert depth(first) < -0.05
    chosen = robot.initial_guess(scene, np.array([0.0, 1.0]))[: robot.nv, -1]
    assert depth(chosen) > 0.0
    np.testing.assert_allclose(robot.end_effector(chosen), scene.goal, atol=1e-8)
