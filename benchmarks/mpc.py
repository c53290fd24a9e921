"""The closed loop per solver plugin, warm- and cold-started, side by side (run: python benchmarks/mpc.py).

``examples/moving.toml`` (four rectangles crossing the path; the robot must
dodge) run to the goal with every solver plugin, each loop ``--repeats``
times, interleaved; warm-started re-plans also with each solver's other choice
of starting planes (``mpc.warm_planes``: the default is the solver's own).
Per row: the re-solves' solver time (median and 99th percentile over all
re-solves of all repeats; the first, cold solve of a loop is left out; for
real-time iterations also the preparation of the next re-plan, their
hyperplane update after the QP, and the two together), their median
iterations, the median whole step (loading, solve, certification of the plan
and of the executed motion), plans that failed, the executed motion's exact
clearance, whether the goal was reached, the plans per loop and the median
arrival time (the first plan's: 10 s).

``--warm-planes SCENES`` loops over the same crossing scenes with Fatrop,
sqpmethod (hpipm, daqp) and Ipopt, once with each choice of ``mpc.warm_planes``:
goals, failed re-plans, iterations and re-solve times side by side.

``--disturbed K`` runs K crossing scenes (half m = 4, half m = 8) as planned, with
execution noise, with obstacles on a random walk the planner knows exactly (paths
that bend inside the plans' intervals), and with noise and a walk the planner only
extrapolates (``DISTURBANCES``): the loops' statuses, the least executed
clearance from the *true* obstacles, arrival and re-solve times.

``--scenes`` adds the loop over ``crossing_rectangles`` scenes (m = 4 and 8,
seeds 0..SCENES-1) with Fatrop, with sqpmethod (hpipm) and with its real-time
iterations (one QP a re-plan, ``mpc.real_time``; hpipm, daqp, and daqp after a
first plan through hpipm): how many reach the
goal, how close any executed motion came to an obstacle, and the re-solves'
timing over all loops.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
import sephyr
from sephyr.mpc import run_mpc
from sephyr.studies.provenance import describe_line
from speed import ROOT

MOVING = ROOT / "examples" / "moving.toml"
VARIANTS = {
    "fatrop": ['solver.name="fatrop"'],
    "sqpmethod (hpipm)": ['solver.name="sqpmethod"', 'solver.qpsol="hpipm"'],
    "sqpmethod (qpoases)": ['solver.name="sqpmethod"', 'solver.qpsol="qpoases"'],
    "sqpmethod (daqp)": ['solver.name="sqpmethod"', 'solver.qpsol="daqp"'],
    "ipopt": ['solver.name="ipopt"'],
    # each solver's other choice of the planes a warm re-plan starts from (mpc.warm_planes; warm only)
    "fatrop, shifted planes": ['solver.name="fatrop"', 'mpc.warm_planes="shifted"'],
    "sqpmethod (hpipm), shifted planes": [
        'solver.name="sqpmethod"',
        'solver.qpsol="hpipm"',
        'mpc.warm_planes="shifted"',
    ],
    "sqpmethod (daqp), shifted planes": ['solver.name="sqpmethod"', 'solver.qpsol="daqp"', 'mpc.warm_planes="shifted"'],
    "ipopt, classified planes": ['solver.name="ipopt"', 'mpc.warm_planes="classified"'],
    # real-time iterations: one QP a re-plan from the shifted plan (warm only: a cold one is refused)
    "sqpmethod (hpipm) RTI": ['solver.name="sqpmethod"', 'solver.qpsol="hpipm"', "mpc.real_time=true"],
    "sqpmethod (qpoases) RTI": ['solver.name="sqpmethod"', 'solver.qpsol="qpoases"', "mpc.real_time=true"],
    "sqpmethod (daqp) RTI": ['solver.name="sqpmethod"', 'solver.qpsol="daqp"', "mpc.real_time=true"],
    # the first plan through hpipm, each real-time re-plan's QP through daqp
    "sqpmethod (hpipm, daqp) RTI": [
        'solver.name="sqpmethod"',
        'solver.qpsol="hpipm"',
        'solver.real_time_qpsol="daqp"',
        "mpc.real_time=true",
    ],
}


#: the closed loop as planned, with execution noise, and with noise and obstacles the planner only extrapolates
DISTURBANCES = {
    "exact": [],
    "noise 2 cm": ["mpc.state_noise=0.02"],
    "walk 0.1 m/s, known exactly": ["mpc.obstacle_walk=0.1"],
    "noise 2 cm, walk 0.1 m/s, extrapolated": [
        "mpc.state_noise=0.02",
        'mpc.prediction="constant_velocity"',
        "mpc.obstacle_walk=0.1",
    ],
    # bounded disturbances (uniform within ± each): their bound is 0.02·√2 = 0.028 m for the noise, and
    # 0.1·√2·0.5 = 0.071 m for a walk extrapolated over a 0.5 s period; without and with a margin that covers it
    "bounded noise 2 cm, walk 0.1 m/s, extrapolated, no margin": [
        "mpc.state_noise=0.02",
        'mpc.disturbance="bounded"',
        'mpc.prediction="constant_velocity"',
        "mpc.obstacle_walk=0.1",
    ],
    "bounded noise 2 cm, margin 0.03 m": ["mpc.state_noise=0.02", 'mpc.disturbance="bounded"', "certify.margin=0.03"],
    "bounded noise 2 cm, walk 0.1 m/s, extrapolated, margin 0.1 m": [
        "mpc.state_noise=0.02",
        'mpc.disturbance="bounded"',
        'mpc.prediction="constant_velocity"',
        "mpc.obstacle_walk=0.1",
        "certify.margin=0.1",
    ],
}


def preparation_text(wall: np.ndarray, preparation: np.ndarray) -> str:
    """Real-time iterations' preparation of the next re-plan (ms), and the re-solves with it; "" for none."""
    if not preparation.any():
        return ""
    total = wall + preparation
    return (
        f"then preparing the next {np.median(preparation):.2f} ms "
        f"(with it {np.median(total):.2f} / {np.percentile(total, 99):.2f} ms), "
    )


def arrival(runs) -> float:
    """Median time the loops that reached the goal reached it (NaN: none did)."""
    times = [r.times[-1] for r in runs if r.success]
    return statistics.median(times) if times else math.nan


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenes", type=int, default=0, help="also loop over this many seeds of m = 4 and 8")
    parser.add_argument(
        "--disturbed",
        type=int,
        default=0,
        help="also loop over this many crossing scenes (half m = 4, half m = 8) "
        "with execution noise and mispredicted obstacles (DISTURBANCES)",
    )
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="WORD", help="--disturbed: only the rows whose name has a WORD"
    )
    parser.add_argument(
        "--warm-planes",
        type=int,
        default=0,
        metavar="SCENES",
        help="also loop over this many seeds of m = 4 and 8 with each solver and either mpc.warm_planes",
    )
    parser.add_argument(
        "--horizon",
        choices=("shrinking", "receding"),
        default="shrinking",
        help="mpc.horizon of every loop (default: shrinking, the shipped default)",
    )
    args = parser.parse_args(argv)
    horizon = [f'mpc.horizon="{args.horizon}"']
    print(describe_line())
    print(
        f"{MOVING.relative_to(ROOT)}, mpc.horizon = {args.horizon}: re-solve solver time median / p99 (ms), "
        "median iterations, median step (ms)"
    )
    rows = {
        (name, warm): []
        for name in VARIANTS
        for warm in (True, False)
        if warm or not any(s.startswith(("mpc.real_time", "mpc.warm_planes")) for s in VARIANTS[name])
    }
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        for (name, warm), runs in rows.items():
            sets = [*VARIANTS[name], *horizon, f"mpc.warm_start={'true' if warm else 'false'}"]
            runs.append(run_mpc(sephyr.load_config(MOVING, sets)))
    for (name, warm), runs in rows.items() if args.repeats else ():
        resolves = [s for r in runs for s in r.steps[1:]]
        wall = np.array([s["solve_time_s"] for s in resolves]) * 1e3
        preparation = np.array([s["preparation_time_s"] for s in resolves]) * 1e3
        print(
            f"  {name:34s} {'warm' if warm else 'cold'}  {np.median(wall):6.2f} / {np.percentile(wall, 99):6.2f} ms  "
            + preparation_text(wall, preparation)
            + f"it {statistics.median(s['iterations'] for s in resolves):4.1f}  "
            f"step {1e3 * statistics.median(s['step_time_s'] for s in resolves):6.2f} ms  "
            f"plans failed {sum(not s['success'] for r in runs for s in r.steps)}  "
            f"clearance {min(r.min_clearance for r in runs):.3f} m  "
            f"goal {sum(r.success for r in runs)}/{len(runs)}  "
            f"steps {statistics.median(len(r.steps) for r in runs):g}  arrival {arrival(runs):.2f} s",
            flush=True,
        )
    scene_variants = (
        "fatrop",
        "sqpmethod (hpipm)",
        "sqpmethod (hpipm) RTI",
        "sqpmethod (daqp) RTI",
        "sqpmethod (hpipm, daqp) RTI",
    )
    for name in scene_variants if args.scenes else ():
        for m in (4, 8):
            runs = [
                run_mpc(
                    sephyr.load_config(
                        MOVING, [*VARIANTS[name], *horizon, f"scenario.obstacles={m}", f"scenario.seed={s}"]
                    )
                )
                for s in range(args.scenes)
            ]
            wall = np.array([st["solve_time_s"] for r in runs for st in r.steps[1:]]) * 1e3
            preparation = np.array([st["preparation_time_s"] for r in runs for st in r.steps[1:]]) * 1e3
            first_failed = sum(r.status == "no_safe_plan" and len(r.steps) == 1 for r in runs)
            latest = max((r.times[-1] for r in runs if r.success), default=math.nan)
            print(
                f"  {name:20s} m = {m:2d}: goal {sum(r.success for r in runs)}/{len(runs)} "
                f"(no first plan: {first_failed}), min clearance {min(r.min_clearance for r in runs):.3f} m, "
                f"re-solves {np.median(wall):.2f} / {np.percentile(wall, 99):.2f} ms, "
                + preparation_text(wall, preparation)
                + f"arrival late by at most {latest - 10:.2f} s",
                flush=True,
            )
    for name in ("fatrop", "sqpmethod (hpipm)", "sqpmethod (daqp)", "ipopt") if args.warm_planes else ():
        for planes in ("classified", "shifted"):
            runs = [
                run_mpc(
                    sephyr.load_config(
                        MOVING,
                        [*VARIANTS[name], *horizon, f'mpc.warm_planes="{planes}"']
                        + [f"scenario.obstacles={m}", f"scenario.seed={s}"],
                    )
                )
                for m in (4, 8)
                for s in range(args.warm_planes)
            ]
            resolves = [st for r in runs for st in r.steps[1:]]
            wall = np.array([st["solve_time_s"] for st in resolves]) * 1e3
            iterations = [st["iterations"] for st in resolves]
            print(
                f"  {name:20s} {planes:10s} planes: goal {sum(r.success for r in runs)}/{len(runs)} "
                f"(no first plan: {sum(r.status == 'no_safe_plan' and len(r.steps) == 1 for r in runs)}), "
                f"re-plans failed {sum(not st['success'] for st in resolves)}/{len(resolves)}, "
                f"iterations median {statistics.median(iterations):g} mean {statistics.mean(iterations):.1f}, "
                f"re-solves {np.median(wall):.2f} / {np.percentile(wall, 99):.1f} ms, "
                f"min clearance {min(r.min_clearance for r in runs):.3f} m",
                flush=True,
            )
    for name, sets in DISTURBANCES.items() if args.disturbed else ():
        if args.only and not any(word in name for word in args.only):
            continue
        runs = []
        for m in (4, 8):
            for seed in range(args.disturbed // 2):
                scene = [f"scenario.obstacles={m}", f"scenario.seed={seed}", f"mpc.seed={seed}"]
                runs.append(run_mpc(sephyr.load_config(MOVING, [*sets, *horizon, *scene])))
        wall = np.array([st["solve_time_s"] for r in runs for st in r.steps[1:]]) * 1e3
        statuses = {status: sum(r.status == status for r in runs) for status in sorted({r.status for r in runs})}
        guaranteed = sum(r.safety.get("guaranteed", False) for r in runs)
        print(
            f"  {name:34s} {len(runs)} loops ({guaranteed} guaranteed): {statuses}; "
            f"min clearance {min(r.min_clearance for r in runs):.3f} m; "
            f"arrival {arrival(runs):.2f} s; re-solves {np.median(wall):.2f} / {np.percentile(wall, 99):.2f} ms",
            flush=True,
        )
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
