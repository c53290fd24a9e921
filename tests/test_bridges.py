"""sephyr inside the user's own OCP: the Opti and rockit bridges (sephyr.bridges), checked against sephyr's own NLP
and against exact geometry (Coal), never against their own hyperplanes."""

from __future__ import annotations

import runpy
import subprocess
import sys
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from coal_reference import signed_distance
from sephyr.bridges import OptiBridge, RockitBridge, coupled_rockit
from sephyr.errors import ConfigError
from sephyr.motion import Motion
from sephyr.planner import Planner
from sephyr.shapes import Box, Circle, Polygon

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
opti_example = runpy.run_path(str(EXAMPLES / "bridge_opti.py"))
rockit = pytest.importorskip("rockit")
rockit_example = runpy.run_path(str(EXAMPLES / "bridge_rockit.py"))


def coal_clearance(points: np.ndarray, radius: float, obstacles, displacements=None) -> float:
    """Smallest signed distance (Coal) of a disc at each point (K, 2) from the obstacles (moved by (K, No, 2))."""
    worst = np.inf
    for k, point in enumerate(points):
        for l, box in enumerate(obstacles):
            shift = 0.0 if displacements is None else displacements[k, l]
            d = signed_distance(point[None], radius, "point", box.vertices + shift, box.inflation, box.core)
            worst = min(worst, d)
    return worst


#: examples/holonomic.toml's Ipopt options
OWN_IPOPT = {"max_iter": 500, "constr_mult_init_max": 0.0}


def disc_bridge(ocp, obstacles, config) -> RockitBridge:
    """The paper's disc (radius 0.2, its centre the Ocp's state) on ``ocp``, swept."""
    return RockitBridge(
        ocp, lambda state: state.T, [Circle([0, 0], 0.2)], obstacles, between_samples="swept", config=config
    )


@pytest.fixture(scope="module")
def own():
    planner = Planner(str(EXAMPLES / "holonomic.toml"))
    return planner.scene, planner.solve()


@pytest.mark.parametrize("between_samples", ["swept", "samples"])
def test_opti_bridge_solves_sephyrs_own_problem(own, between_samples):
    """The paper's problem written in Opti and bridged is sephyr's own NLP: same iterations, optimum, trajectory."""
    scene, swept_result = own
    result = swept_result if between_samples == "swept" else _own_samples()
    opti, X = opti_example["build"](scene.start, scene.goal)
    substeps, substep_times = opti_example["between"](X)
    bridge = OptiBridge(
        opti,
        [X[:, k].T for k in range(X.shape[1])],
        [Circle([0.0, 0.0], 0.2)],
        scene.obstacles,
        between_samples=between_samples,
        times=np.linspace(0.0, 10.0, X.shape[1]),
        substeps=substeps,
        substep_times=substep_times,
        config={"solver": {"name": "ipopt", "options": OWN_IPOPT}},
    )
    sol = bridge.solve()
    # the same verdict: the sample-wise plan cuts a corner between samples, and both find it
    assert (sol.success, sol.status) == (result.success, result.status)
    # the bridge samples 9 sub-steps an interval; sephyr's own proof searches deeper, so it finds at least as much
    assert result.min_clearance_continuous - 1e-9 <= sol.certificate.min_clearance_continuous
    if not result.success:
        assert sol.certificate.min_clearance_continuous < -0.01
    assert sol.iterations == result.iterations
    assert sol.objective == pytest.approx(result.objective, rel=1e-9)
    path = sol.value(X)
    assert np.abs(path - np.asarray(result.trajectory).T).max() < 1e-8
    assert sol.certificate.min_clearance == pytest.approx(result.min_clearance, abs=1e-9)
    # independently: Coal at every sample
    assert coal_clearance(path.T, 0.2, scene.obstacles) >= -1e-6
    # the user's Opti is untouched: it still solves the problem without obstacles (the straight line)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    free = opti.solve()
    assert free.value(ca.sumsqr(X[:, 1:] - X[:, :-1])) < sol.value(ca.sumsqr(X[:, 1:] - X[:, :-1]))


def _own_samples():
    planner = Planner(
        {
            **tomllib.loads((EXAMPLES / "holonomic.toml").read_text()),
            "formulation": {"name": "decoupled", "between_samples": "samples"},
        }
    )
    return planner.solve()


def test_opti_bridge_reads_parameters_and_warm_starts(own):
    """Start and goal as Opti parameters: a re-solve with new values, warm-started from the last solution."""
    scene, _ = own
    opti = ca.Opti()
    N, T = 30, 10.0
    X, U = opti.variable(2, N + 1), opti.variable(2, N)
    start, goal = opti.parameter(2), opti.parameter(2)
    opti.subject_to(X[:, 1:] == X[:, :-1] + T / N * U)
    opti.subject_to(X[:, 0] == start)
    opti.subject_to(X[:, N] == goal)
    opti.minimize(ca.sumsqr(U))
    opti.set_value(start, scene.start)
    opti.set_value(goal, scene.goal)
    line = scene.start[:, None] + (scene.goal - scene.start)[:, None] * np.linspace(0, 1, N + 1)
    opti.set_initial(X, line)
    opti.set_initial(U, np.diff(line, axis=1) / (T / N))
    bridge = OptiBridge(
        opti, [X[:, k].T for k in range(N + 1)], [Circle([0, 0], 0.2)], scene.obstacles, between_samples="swept"
    )
    first = bridge.solve()
    assert first.status == "unchecked_between_samples" and not first.success  # no sub-steps: not a success
    bridge.config["certify"]["between_samples"] = "warn"  # the sample-wise view, accepted
    first = bridge.solve()
    assert first.success and first.value(X[:, N]) == pytest.approx(scene.goal)
    opti.set_value(goal, [10.0, 6.0])
    second = bridge.solve(warm_start=first)
    assert second.success and second.value(X[:, N]) == pytest.approx([10.0, 6.0])
    assert coal_clearance(second.value(X).T, 0.2, scene.obstacles) >= -1e-6


def test_rockit_bridge_solves_sephyrs_own_problem(own):
    scene, result = own
    ocp, p = rockit_example["holonomic"](scene.start, scene.goal)
    ocp.solver("ipopt", {**rockit_example["IPOPT"], "ipopt.constr_mult_init_max": 0.0})
    bridge = disc_bridge(ocp, scene.obstacles, {"solver": {"name": "ipopt", "options": OWN_IPOPT}})
    sol = bridge.solve()
    verdict = bridge.last
    assert verdict.success and verdict.iterations == result.iterations
    assert verdict.objective == pytest.approx(result.objective, rel=1e-9)
    _, path = sol.sample(p, grid="control")  # rockit's own OcpSolution
    assert np.abs(path - np.asarray(result.trajectory)).max() < 1e-8
    assert verdict.certificate.between_samples["method"] == "sampled"
    _, fine = sol.sample(p, grid="integrator", refine=10)
    assert coal_clearance(fine, 0.2, scene.obstacles) >= -1e-6


@pytest.mark.parametrize("between_samples", ["samples", "swept"])
def test_coupled_rockit_is_the_same_problem_and_certified(own, between_samples):
    """The coupled formulation written into the same Ocp converges to a collision-free path (Coal; swept: at
    rockit's sub-steps too) whose cost is that of the decoupled one within a few per cent (the paper's Opt.)."""
    scene, result = own
    ocp, p = rockit_example["holonomic"](scene.start, scene.goal)
    disc = [Circle([0.0, 0.0], 0.2)]
    planes = coupled_rockit(ocp, lambda state: state.T, disc, scene.obstacles, between_samples=between_samples)
    assert len(planes) == len(scene.obstacles)
    sol = ocp.solve()
    _, path = sol.sample(p, grid="control")
    assert coal_clearance(path, 0.2, scene.obstacles) >= -1e-6
    if between_samples == "swept":
        _, fine = sol.sample(p, grid="integrator", refine=10)
        assert coal_clearance(fine, 0.2, scene.obstacles) >= -1e-6
    cost = float(np.sum(np.diff(path, axis=0) ** 2) / (10.0 / 30) ** 2)
    assert cost == pytest.approx(result.objective, rel=0.05)


def test_moving_obstacle_is_avoided_where_it_is(own):
    """A box crossing the straight line: the bridged plan is clear of it at every sample and sub-step where the box
    is then (Coal), though the straight line is not."""
    N, T = 30, 10.0
    start, goal = np.array([0.0, 5.0]), np.array([10.0, 5.0])
    opti, X = opti_example["build"](start, goal, N, T)
    box = Box([5.0, 9.0], [1.0, 1.0])
    motion = Motion(velocity=np.array([0.0, -0.8]))  # at y = 5 at t = 5 s, when the straight line gets there
    times = np.linspace(0.0, T, N + 1)
    line = start + (goal - start) * times[:, None] / T
    moved = motion.displacement(times)[:, None, :]
    assert coal_clearance(line, 0.2, [box], moved) < 0
    bridge = OptiBridge(
        opti,
        [X[:, k].T for k in range(N + 1)],
        [Circle([0, 0], 0.2)],
        [box],
        motions=[motion],
        times=times,
        between_samples="swept",
    )
    sol = bridge.solve()
    assert sol.status == "unchecked_between_samples"
    path = sol.value(X).T
    assert coal_clearance(path, 0.2, [box], moved) >= -1e-6
    fine_t = np.linspace(0.0, T, 10 * N + 1)  # ṗ = v held: linear between samples
    fine = np.stack([np.interp(fine_t, times, path[:, i]) for i in range(2)], axis=1)
    assert coal_clearance(fine, 0.2, [box], motion.displacement(fine_t)[:, None, :]) >= -1e-6


def test_vehicle_example_runs_and_is_certified():
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "bridge_rockit.py")], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "vehicle, bridged: Solve_Succeeded" in proc.stdout


def footprint_clearance(poses: np.ndarray, obstacles) -> float:
    """Smallest signed distance (Coal) of the example vehicle's footprint at poses (K, 3) from the obstacles."""
    corners = rockit_example["FOOTPRINT"]
    worst = np.inf
    for x, y, theta in poses:
        c, s = np.cos(theta), np.sin(theta)
        body = corners @ np.array([[c, s], [-s, c]]) + [x, y]
        for box in obstacles:
            worst = min(worst, signed_distance(body, 0.0, "polygon", box.vertices, 0.0, box.core))
    return worst


@pytest.mark.parametrize("free_time", [False, True])
def test_vehicle_corners_checked_by_coal(free_time):
    """The user's turning footprint: certified clear at its samples and rockit's sub-steps, and Coal agrees (with a
    free final time too: the sub-steps' times are then expressions, read at the solution)."""
    ocp, pose = rockit_example["vehicle"]()
    if free_time:
        ocp, pose = rockit_example["vehicle"](free_time=True)
    footprint, shape = rockit_example["footprint"], Polygon(rockit_example["FOOTPRINT"])
    obstacles = rockit_example["VEHICLE_OBSTACLES"]
    bridge = RockitBridge(ocp, footprint, [shape], obstacles, clearance=0.02, config=rockit_example["BRIDGE"])
    sol = bridge.solve()
    assert bridge.last.success and bridge.last.certificate.between_samples["method"] == "sampled"
    _, poses = sol.sample(pose, grid="integrator", refine=10)
    worst = footprint_clearance(poses, obstacles)
    assert worst >= -1e-6
    assert bridge.last.certificate.min_clearance_continuous == pytest.approx(worst, abs=1e-6)
    if free_time:
        assert sol.value(ocp.T) != pytest.approx(12.0, abs=0.1)  # free: it moved from its guess
        times, _ = sol.sample(pose, grid="integrator", refine=10)
        assert bridge.last.certificate.worst_pair_continuous["time"] <= times[-1] + 1e-9


def test_a_corner_cut_between_samples_is_found_and_the_way_out_named():
    """Without a clearance the turning footprint cuts a corner between its samples: the bridge's sub-steps find it
    (Coal agrees at that instant), the status says so, and the reason names the bridge's own remedy."""
    ocp, pose = rockit_example["vehicle"]()
    obstacles = rockit_example["VEHICLE_OBSTACLES"]
    bridge = RockitBridge(
        ocp,
        rockit_example["footprint"],
        [Polygon(rockit_example["FOOTPRINT"])],
        obstacles,
        config=rockit_example["BRIDGE"],
    )
    sol = bridge.solve()
    verdict = bridge.last
    assert verdict.status == "inter_sample_collision" and not verdict.success
    assert "clearance" in verdict.reason and "formulation." not in verdict.reason
    _, poses = sol.sample(pose, grid="integrator", refine=10)
    assert footprint_clearance(poses, obstacles) == pytest.approx(
        verdict.certificate.min_clearance_continuous, abs=1e-7
    )
    assert verdict.certificate.min_clearance_continuous < 0 <= verdict.certificate.min_clearance


@pytest.mark.parametrize("method", ["SingleShooting", "DirectCollocation"])
def test_other_rockit_transcriptions(own, method):
    """Any rockit method whose samples are known: certified (Coal at rockit's sub-steps) and near sephyr's optimum
    (another transcription: another NLP)."""
    scene, result = own
    ocp, p = rockit_example["holonomic"](scene.start, scene.goal)
    ocp.method(getattr(rockit, method)(N=30))
    bridge = disc_bridge(ocp, scene.obstacles, rockit_example["BRIDGE"])
    sol = bridge.solve()
    assert bridge.last.success
    assert bridge.last.objective == pytest.approx(result.objective, rel=0.01)
    _, fine = sol.sample(p, grid="integrator", refine=10)
    assert coal_clearance(fine, 0.2, scene.obstacles) >= -1e-6


def test_sqpmethod_solves_in_rounds_through_the_bridge(own):
    scene, result = own
    opti, X = opti_example["build"](scene.start, scene.goal)
    sol = opti_example["bridged"](opti, X, scene.obstacles, config={"solver": {"name": "sqpmethod"}}).solve()
    assert sol.success and sol.solver_stats.get("rounds", 0) >= 1
    assert sol.objective == pytest.approx(result.objective, rel=0.01)


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"vertices": "bad shape"}, "vertices[0]"),
        ({"robot": [Polygon([[0, 0], [1, 0], [0, 1]])], "between_samples": "swept"}, "between_samples"),
        ({"between_samples": "sweep"}, "between_samples"),
        ({"motions": [Motion(velocity=np.array([1.0, 0.0]))] * 4}, "times"),
        ({"config": {"transcription": {"N": 3}}}, "transcription"),
        ({"config": {"solver": {"name": "fatrop"}}}, "solver.name"),
        ({"config": {"filters": {"trust_region_deg": -1}}}, "filters.trust_region_deg"),
        ({"clearance": -0.1}, "clearance"),
        ({"obstacles": ["box"]}, "obstacles[0]"),
    ],
)
def test_bad_input_names_its_key(own, change, key):
    scene, _ = own
    opti, X = opti_example["build"](scene.start, scene.goal)
    arguments = {
        "vertices": [X[:, k].T for k in range(X.shape[1])],
        "robot": [Circle([0, 0], 0.2)],
        "obstacles": scene.obstacles,
        **change,
    }
    if arguments["vertices"] == "bad shape":
        arguments["vertices"] = [X[:, k] for k in range(X.shape[1])]  # (2, 1): a column, not a row per vertex
    with pytest.raises(ConfigError) as error:
        OptiBridge(opti, **arguments)
    assert error.value.key.startswith(key)


def test_no_obstacles_is_a_success_with_nothing_to_check(own):
    scene, _ = own
    opti, X = opti_example["build"](scene.start, scene.goal)
    sol = OptiBridge(opti, [X[:, k].T for k in range(X.shape[1])], [Circle([0, 0], 0.2)], []).solve()
    assert sol.success and sol.status == "Solve_Succeeded" and sol.certificate.min_clearance == np.inf
    assert sol.objective == pytest.approx(float(np.sum((scene.goal - scene.start) ** 2)) / (10.0 / 30) ** 2 / 30)


def test_value_of_a_foreign_expression_is_a_clear_error(own):
    scene, _ = own
    opti, X = opti_example["build"](scene.start, scene.goal)
    sol = opti_example["bridged"](opti, X, scene.obstacles).solve()
    with pytest.raises(ValueError, match="cannot evaluate"):
        sol.value(ca.Opti().variable())
