"""Degenerate geometry and solver trouble have defined behaviour."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from sephyr import hookimpl
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.manager import PluginManager
from sephyr.plugins.hyperplanes.lssvm import lssvm_hyperplanes
from sephyr.plugins.robots.holonomic2d import Holonomic2D


def test_robot_penetrating_an_obstacle_at_the_initial_guess():
    obstacle = [{"shape": "box", "center": [5.0, 5.0], "size": [2.0, 2.0]}]  # the straight line runs through its centre
    result = sephyr.solve(scene_config(obstacle))
    assert result.success and result.min_clearance >= -1e-6
    assert result.hyperplanes["n_ls_init"] > 0


def test_zero_size_obstacle_is_a_point():
    result = sephyr.solve(scene_config([{"shape": "circle", "center": [5.0, 5.05], "radius": 0.0}]))
    assert result.success and result.min_clearance >= -1e-6


def test_start_equals_goal_stays_put():
    result = sephyr.solve(
        scene_config([{"shape": "box", "center": [3, 3], "size": [1, 1]}], start=(1.0, 1.0), goal=(1.0, 1.0))
    )
    assert result.success
    np.testing.assert_allclose(result.trajectory, [[1.0, 1.0]] * 31, atol=1e-8)
    assert result.objective == pytest.approx(0.0, abs=1e-10)


def test_overlapping_obstacles():
    obstacles = [
        {"shape": "box", "center": [5.0, 5.0], "size": [1.0, 1.0]},
        {"shape": "box", "center": [5.6, 5.3], "size": [1.0, 0.6], "rotation": 30.0},
        {"shape": "circle", "center": [4.6, 5.4], "radius": 0.5},
    ]
    result = sephyr.solve(scene_config(obstacles))
    assert result.success and result.min_clearance >= -1e-6


def test_robot_starting_exactly_on_a_hyperplane():
    """Start touching an obstacle (distance exactly 0): allowed, and the plane at the start is tight."""
    obstacle = [{"shape": "box", "center": [1.0, 0.5], "size": [0.6, 1.0]}]  # left face at x = 0.7 = start + radius
    result = sephyr.solve(scene_config(obstacle, start=(0.5, 0.5), goal=(0.5, 9.5)))
    assert result.success and result.min_clearance == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("tau", [1e-9, 1e-3, 1e3, 1e9, 1e14])
def test_lssvm_extreme_tau_stays_finite_and_separating(tau):
    robot = np.array([[[2.0, 0.3]], [[0.3, 0.2]]])  # outside, and inside the box
    box = np.broadcast_to(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]), (2, 4, 2))
    w, b = lssvm_hyperplanes(robot, np.ones((2, 1), bool), box, np.ones((2, 4), bool), tau)
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(b)) and np.all(np.linalg.norm(w, axis=1) > 0)
    assert w[0] @ robot[0, 0] + b[0] > (box[0] @ w[0] + b[0]).max()  # the outside point is on the robot side


def test_extreme_tau_end_to_end():
    for tau in (1e-6, 1e9):
        config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", [f"hyperplanes.in_collision.tau={tau}"])
        result = sephyr.solve(config)
        assert result.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level", "collision") or not result.success
        assert result.min_clearance == result.min_clearance  # defined (not NaN)


class Garbage(HyperplaneBackend):
    """A QP-like backend whose answers always fail verification."""

    name = "garbage-qp"
    allows_penetration = False

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        n, _, d = robot_vertices.shape
        return HyperplaneBatch(np.ones((n, d)), np.zeros(n), np.zeros(n, bool), ["garbage"] * n)


class GarbagePlugin:
    @hookimpl
    def sephyr_register_hyperplane_backends(self, register):
        register.add(Garbage)


def test_failing_qp_backend_from_the_registry_falls_back_to_lssvm():
    manager = PluginManager(blocked=[])
    manager.register(GarbagePlugin(), name="garbage")
    raw = sephyr.load_config(ROOT / "examples" / "holonomic.toml", plugins=manager).to_dict()
    raw["hyperplanes"]["collision_free"] = {"backend": "garbage-qp"}
    result = sephyr.solve(raw, plugins=manager)
    qp_solves = result.n_qp + result.hyperplanes["n_qp_init"]  # swept: the initial planes are collision-free ones
    assert result.success and result.n_qp > 0 and result.n_qp_fallback == qp_solves
    assert result.hyperplanes["qp_failures"][0] == "garbage"


def test_infeasible_problem_is_a_result():
    config = sephyr.load_config(
        ROOT / "examples" / "holonomic.toml", ["robot.max_speed=0.1"]
    )  # cannot reach the goal in time
    result = sephyr.solve(config)
    assert not result.success and result.status in (
        "Infeasible_Problem_Detected",
        "Restoration_Failed",
        "Maximum_Iterations_Exceeded",
    )
    assert result.reason


class NaNRobot(Holonomic2D):
    name = "nan-robot"

    def stage_cost(self, x, u):
        return ca.sumsqr(u) + ca.log(x[0] - 20.0)  # log of a negative number: NaN everywhere


class NaNPlugin:
    @hookimpl
    def sephyr_register_robots(self, register):
        register.add(NaNRobot)


def test_nan_in_evaluation_is_a_result():
    manager = PluginManager(blocked=[])
    manager.register(NaNPlugin(), name="nan")
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ['robot.name="nan-robot"'], plugins=manager)
    result = sephyr.solve(config, plugins=manager)
    assert not result.success and result.status in ("Invalid_Number_Detected", "exception")
    assert result.reason


def test_a_box_thinner_than_qhull_resolves_is_certified():
    """A 1e-14 m wide box: qhull has no 3D hull of its prism (the Coal backend now builds the prism's mesh from the
    box's corners, without qhull; a flat set still gets qhull's joggled hull).

    Found by the config fuzzer.
    """
    config = scene_config(
        [{"shape": "box", "center": [5.0, 2.0], "size": [1e-14, 1.0]}], start=(0.5, 0.5), goal=(9.5, 9.5)
    )
    result = sephyr.solve(config)
    assert result.status and result.certificate["backend"] == "coal"
    assert np.isfinite(result.min_clearance)
    assert sephyr.load_config(
        {**config, "scenario": {"name": "explicit", **{k: result.scene[k] for k in ("start", "goal", "obstacles")}}}
    )  # the result reproduces


def test_a_box_side_that_vanishes_at_its_position_is_bad_input():
    """3e-71 m at x = 5 m: the corners coincide in floating point, so it is no box.

    (Its config could not be written back either.)
    """
    with pytest.raises(sephyr.ConfigError, match="vanishes"):
        sephyr.solve(scene_config([{"shape": "box", "center": [5.0, 2.0], "size": [3e-71, 1.0]}]))


@pytest.mark.parametrize("radius", [0.0, 0.1])
@pytest.mark.parametrize("formulation", ["decoupled", "coupled"])
def test_an_obstacle_on_the_straight_line_is_not_tunnelled_through(formulation, radius):
    """A small circle (or a point) on the straight start-goal line: samples jump over it, swept planes do not."""
    obstacle = [{"shape": "circle", "center": [5.0, 0.0], "radius": radius}]
    config = scene_config(obstacle, start=(0.0, 0.0), goal=(10.0, 0.0), formulation={"name": formulation})
    config["certify"] = {"refine": 50}
    swept = sephyr.solve(config)
    assert swept.success and swept.min_clearance_continuous >= -1e-6
    config["formulation"]["between_samples"] = "samples"
    tunnelled = sephyr.solve(config)
    assert not tunnelled.success and tunnelled.status == "inter_sample_collision"
    assert tunnelled.min_clearance_continuous < -0.15 - radius  # straight through: robot radius 0.2 + obstacle


class Raising(HyperplaneBackend):
    name = "raising"
    allows_penetration = True

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        raise RuntimeError("kaboom")


class ReturnsNone(Raising):
    name = "returns-none"

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        return None


class NotANumber(HyperplaneBackend):
    name = "not-a-number"
    allows_penetration = False

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        n, _, d = robot_vertices.shape
        return HyperplaneBatch(np.full((n, d), np.nan), np.zeros(n), np.ones(n, bool), [])


class BrokenPlugins:
    @hookimpl
    def sephyr_register_hyperplane_backends(self, register):
        for cls in (Raising, ReturnsNone, NotANumber):
            register.add(cls)


def broken_manager() -> PluginManager:
    manager = PluginManager(blocked=[])
    manager.register(BrokenPlugins(), name="broken")
    return manager


@pytest.mark.parametrize("slot", ["in_collision", "collision_free"])
@pytest.mark.parametrize(
    "backend, fragment", [("raising", "raised RuntimeError: kaboom"), ("returns-none", "returned NoneType")]
)
@pytest.mark.parametrize("between_samples", ["samples", "swept"])
def test_a_broken_backend_in_either_slot_is_a_failed_result_naming_it(slot, backend, fragment, between_samples):
    manager = broken_manager()
    raw = sephyr.load_config(ROOT / "examples" / "holonomic.toml", plugins=manager).to_dict()
    raw["hyperplanes"][slot] = {"backend": backend}
    raw["formulation"]["between_samples"] = between_samples  # plugins fail at initialisation or mid-solve
    result = sephyr.solve(raw, plugins=manager)
    assert not result.success and result.status == "plugin_error"
    assert f"hyperplane backend '{backend}' (hyperplanes.{slot})" in result.reason and fragment in result.reason


def test_non_finite_planes_are_counted_and_replaced():
    manager = broken_manager()
    raw = sephyr.load_config(ROOT / "examples" / "holonomic.toml", plugins=manager).to_dict()
    raw["hyperplanes"]["collision_free"] = {"backend": "not-a-number"}
    result = sephyr.solve(raw, plugins=manager)
    assert result.success and result.n_qp_fallback == result.n_qp + result.hyperplanes["n_qp_init"] > 0
    assert result.hyperplanes["qp_failures"][0] == "not-a-number: non-finite normal or offset"
