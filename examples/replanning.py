"""Re-planning with one built planner: the robot moves along its plan, the obstacles drift, sephyr re-solves.

Run: python examples/replanning.py [--steps 8] [--advance 3]

The NLP and Ipopt are built once (``sephyr.Planner``); every re-solve only
changes data: the start (where the robot got to) and the obstacles (moved),
and with ``--warm`` the initial guess (the previous plan, shifted).  Each
plan is certified collision-free by exact geometry before the robot follows
it.  (With Ipopt a primal warm start did not save iterations here: its
barrier restarts at mu_init; see docs/api.md.)  For obstacles that move by a
known motion and a loop that also warm-starts the hyperplanes, see
``sephyr mpc examples/moving.toml`` (docs/moving.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import sephyr

CONFIG = Path(__file__).with_name("holonomic.toml")


def shifted(result: sephyr.Result, advance: int) -> sephyr.InitialGuess:
    """The previous plan from sample ``advance`` on, padded with its last state (the goal)."""
    states = np.asarray(result.trajectory).T
    states = np.concatenate([states[:, advance:], np.repeat(states[:, -1:], advance, axis=1)], axis=1)
    return sephyr.InitialGuess(states)  # controls follow from the states


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8, help="re-plans after the first plan")
    parser.add_argument("--advance", type=int, default=3, help="samples the robot follows between two plans")
    parser.add_argument(
        "--warm",
        action="store_true",
        help="start each re-solve from the shifted previous plan instead of the straight line",
    )
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    planner = sephyr.Planner(sephyr.load_config(CONFIG))
    print(f"built once in {1e3 * (time.perf_counter() - t0):.0f} ms")
    obstacles = list(planner.scene.obstacles)
    drift = np.array([0.03, -0.02])  # metres per re-plan
    result = planner.solve()
    print(
        f"plan 0: {result.status}, {result.iterations} iterations, {1e3 * result.wall_time_s:.2f} ms, clearance "
        f"{result.min_clearance:.3g} m"
    )
    if not result.success:
        return 1
    for step in range(1, args.steps + 1):
        start = np.asarray(result.trajectory[args.advance])  # where the robot is after following the plan
        obstacles = [o.transformed(np.eye(2), drift) for o in obstacles]
        result = planner.solve(
            start=start, obstacles=obstacles, warm_start=shifted(result, args.advance) if args.warm else None
        )
        print(
            f"plan {step}: {result.status}, {result.iterations} iterations, {1e3 * result.wall_time_s:.2f} ms, "
            f"clearance {result.min_clearance:.3g} m, from {np.round(start, 2).tolist()}"
        )
        if not result.success:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
