"""sephyr's decoupled hyperplanes in rockit OCPs: the paper's 2D problem, and a vehicle model written by the user.

Run: python examples/bridge_rockit.py [--coupled]

Both OCPs are ordinary rockit code (states, controls, set_der, constraints,
objective, MultipleShooting); ``RockitBridge`` adds the collision rows on the
control grid, keeps their planes updated between Ipopt's iterations, certifies
the result (samples exactly, and rockit's own integrator at ``refine``
sub-steps per interval) and hands back rockit's ``OcpSolution``.
``--coupled`` also solves the paper's problem with the coupled formulation
written into the same Ocp (``coupled_rockit``), the baseline.
Needs the extra ``rockit`` (docs/bridges.md).
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np
from rockit import FreeTime, MultipleShooting, Ocp
from sephyr.bridges import RockitBridge, coupled_rockit
from sephyr.shapes import Box, Circle, Polygon

IPOPT = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 500}
#: the same Ipopt options for the bridge, in sephyr's own terms ([solver] of a config)
BRIDGE = {"solver": {"name": "ipopt", "options": {"max_iter": 500}}}


def holonomic(start, goal, N: int = 30, T: float = 10.0):
    """The paper's 2D robot: ṗ = v, v held over each interval, Σ‖v_k‖², fixed start, goal and horizon."""
    start, goal = ca.DM(start), ca.DM(goal)
    ocp = Ocp(T=T)
    p = ocp.state(2)
    v = ocp.control(2)
    ocp.set_der(p, v)
    ocp.subject_to(ocp.at_t0(p) == start)
    ocp.subject_to(ocp.at_tf(p) == goal)
    ocp.add_objective(ocp.sum(ca.sumsqr(v)))
    ocp.set_initial(p, start + (goal - start) * ocp.t / T)
    ocp.set_initial(v, (goal - start) / T)
    ocp.solver("ipopt", IPOPT)
    ocp.method(MultipleShooting(N=N, intg="rk"))
    return ocp, p


PAPER_OBSTACLES = [  # the scene of examples/holonomic.toml (random_rectangles, seed 1, pair 2), rounded
    Box([1.6394, 9.1387], [0.5559, 0.7752]),
    Box([8.1276, 4.1385], [0.4559, 0.5117]),
    Box([7.3894, 5.3695], [0.5748, 0.3138]),
    Box([3.1234, 4.5673], [0.4649, 0.6942]),
]
PAPER_START, PAPER_GOAL = [0.0, 4.4444], [10.0, 5.5556]

#: a 0.6 m x 0.4 m footprint around the vehicle's reference point, counter-clockwise, in its body frame
FOOTPRINT = np.array([[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]])


def vehicle(N: int = 40, T: float = 12.0, free_time: bool = False):
    """A differential-drive vehicle the user wrote: pose (x, y, θ), speed v and turn rate ω, bounded; with
    ``free_time`` the final time is a decision variable too (T its initial guess, plus T in the objective)."""
    ocp = Ocp(T=FreeTime(T) if free_time else T)
    x, y, theta = ocp.state(), ocp.state(), ocp.state()
    v, omega = ocp.control(), ocp.control()
    ocp.set_der(x, v * ca.cos(theta))
    ocp.set_der(y, v * ca.sin(theta))
    ocp.set_der(theta, omega)
    ocp.subject_to(-1.0 <= (v <= 1.0))
    ocp.subject_to(-1.0 <= (omega <= 1.0))
    ocp.subject_to(ocp.at_t0(ocp.x) == ca.vertcat(0.0, 0.0, 0.0))
    ocp.subject_to(ocp.at_tf(ocp.x) == ca.vertcat(8.0, 0.0, 0.0))
    ocp.add_objective(ocp.sum(v**2 + omega**2))
    if free_time:
        ocp.subject_to(ocp.T >= 1.0)
        ocp.add_objective(ocp.T)
    ocp.set_initial(x, 8.0 * ocp.t / T)
    ocp.set_initial(v, 8.0 / T)
    ocp.solver("ipopt", IPOPT)
    ocp.method(MultipleShooting(N=N, intg="rk"))
    return ocp, ca.vertcat(x, y, theta)


def footprint(state):
    """The footprint's corners at a pose, one per row: R(θ)·corner + (x, y)."""
    c, s = ca.cos(state[2]), ca.sin(state[2])
    rotation = ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))
    return (rotation @ ca.DM(FOOTPRINT).T + ca.repmat(state[:2], 1, 4)).T


VEHICLE_OBSTACLES = [Box([4.0, 0.3], [1.0, 1.2]), Box([4.0, -2.2], [1.0, 1.0])]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coupled", action="store_true", help="also solve the coupled formulation in rockit")
    args = parser.parse_args()
    ocp, p = holonomic(PAPER_START, PAPER_GOAL)
    bridge = RockitBridge(
        ocp, lambda state: state.T, [Circle([0.0, 0.0], 0.2)], PAPER_OBSTACLES, between_samples="swept", config=BRIDGE
    )
    sol = bridge.solve()
    verdict = bridge.last
    print(
        f"paper problem, bridged: {verdict.status}, {verdict.iterations} iterations, objective {verdict.objective:.6g}"
    )
    print(f"  certified: {verdict.success}; final position {np.round(sol.sample(p, grid='control')[1][-1], 4)}")
    ok = verdict.success
    if args.coupled:
        ocp, p = holonomic(PAPER_START, PAPER_GOAL)
        coupled_rockit(ocp, lambda state: state.T, [Circle([0.0, 0.0], 0.2)], PAPER_OBSTACLES)
        t0 = time.perf_counter()
        coupled = ocp.solve()
        stats = coupled.stats
        print(
            f"paper problem, coupled in rockit: {stats['return_status']}, {stats['iter_count']} iterations, "
            f"{time.perf_counter() - t0:.2f} s with rockit's set-up"
        )
    ocp, pose = vehicle()
    # the footprint turns between samples and may cut a corner there: the rows keep 2 cm more (sub-steps check it)
    bridge = RockitBridge(ocp, footprint, [Polygon(FOOTPRINT)], VEHICLE_OBSTACLES, clearance=0.02, config=BRIDGE)
    sol = bridge.solve()
    verdict = bridge.last
    certificate = verdict.certificate
    print(f"vehicle, bridged: {verdict.status}, {verdict.iterations} iterations, objective {verdict.objective:.6g}")
    print(
        f"  certified: {verdict.success}; clearance {certificate.min_clearance:.4f} m at the samples, "
        f"{certificate.min_clearance_continuous:.4f} m over {certificate.between_samples['substeps']} sub-steps"
    )
    print(f"  poses: {np.round(sol.sample(pose, grid='control')[1][::10], 3).tolist()}")
    return 0 if ok and verdict.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
