"""Every NLP solver plugin, both formulations, side by side in one process (run: python benchmarks/solvers.py).

Sections (``--section``, default both):

* ``paper`` — the paper's 2D scenes (random rectangles, m = 1, 4, 10; seeds
  0..4 x pairs 0..1 by default) on ``examples/holonomic.toml``'s settings
  with the paper's sample-wise hyperplanes (the paper's method; Fatrop also
  takes the swept coupled NLP, docs/solvers.md).
* ``arm`` — the UR5 study (``studies/paper_manipulator.toml``: the paper's
  pinned base, the last link avoiding five random boxes), its first
  ``--arm-pairs`` start/goal pairs (all 20 by default).

Every (solver, formulation, m) builds one :class:`sephyr.Planner` and
solves one warm-up scene first, so construction is out of the timings.
Prints per row: successes (certified by exact geometry), median wall time
of a solve, its ratio to Ipopt on the same formulation, median iterations,
and the mean objective against Ipopt's over the scenes both solved.
"""

from __future__ import annotations

import argparse
import statistics
import time

import sephyr
from sephyr.errors import ConfigError
from sephyr.studies.provenance import describe_line
from speed import HOLONOMIC, ROOT, SAMPLE_ONLY

UR5_BASE = ROOT / "studies" / "bases" / "paper_ur5.toml"
UR5_STUDY = ['robot.collision_links=["wrist_3_link"]']  # the study's variant: the paper's last link
SOLVERS = {
    "ipopt": [],
    "fatrop": ['solver.name="fatrop"', "solver.options={}"],
    "sqpmethod (qpoases)": ['solver.name="sqpmethod"', "solver.options={}", 'solver.qpsol="qpoases"'],
    "sqpmethod (hpipm)": ['solver.name="sqpmethod"', "solver.options={}", 'solver.qpsol="hpipm"'],
}
FORMULATIONS = {"decoupled": ['formulation.name="decoupled"'], "coupled": ['formulation.name="coupled"']}


def run_rows(
    config, scene_sets: list[list[str]], common: list[str], limits: dict[str, list[str]], skip: dict | None = None
) -> list[dict]:
    rows = []
    for formulation, f_sets in FORMULATIONS.items():
        reference: dict[int, float] = {}
        reference_wall = None
        for solver, s_sets in SOLVERS.items():
            if (formulation, solver) in (skip or {}):
                print(f"  {formulation:9s} {solver:20s} skipped: {skip[formulation, solver]}", flush=True)
                continue
            sets = [*common, *f_sets, *s_sets, *limits.get(solver, [])]
            try:
                planner = sephyr.Planner(sephyr.load_config(config, [*sets, *scene_sets[0]]))
            except ConfigError as exc:
                print(f"  {formulation:9s} {solver:20s} refused: {exc.problem[:90]}", flush=True)
                continue
            planner.solve()  # warm-up: the build and first-call costs stay out
            results = []
            for scene in scene_sets:
                cfg = sephyr.load_config(config, [*sets, *scene])
                results.append(planner.solve(planner.scene_from(cfg), config=cfg))
            walls = [r.wall_time_s for r in results]
            wins = [i for i, r in enumerate(results) if r.success]
            if solver == "ipopt":
                reference = {i: results[i].objective for i in wins}
                reference_wall = statistics.median(walls)
            both = [i for i in wins if i in reference]
            gap = (
                statistics.fmean(100 * (results[i].objective - reference[i]) / abs(reference[i]) for i in both)
                if both
                else float("nan")
            )
            row = {
                "formulation": formulation,
                "solver": solver,
                "success": len(wins),
                "cases": len(results),
                "wall_ms": 1e3 * statistics.median(walls),
                "ratio": statistics.median(walls) / reference_wall if reference_wall else float("nan"),
                "iterations": statistics.median(r.iterations for r in results),
                "rounds": statistics.median(r.solver_stats.get("rounds", 1) for r in results),
                "opt_pct": gap,
            }
            rows.append(row)
            print(
                f"  {formulation:9s} {solver:20s} {row['success']:3d}/{row['cases']:<3d} {row['wall_ms']:9.2f} ms "
                f"{row['ratio']:6.2f}x  it {row['iterations']:6.1f}  rounds {row['rounds']:4.1f}  "
                f"Opt {row['opt_pct']:+.2f} %",
                flush=True,
            )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=("paper", "arm", "all"), default="all")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--pairs", type=int, default=2)
    parser.add_argument("--arm-pairs", type=int, default=20)
    args = parser.parse_args(argv)
    print(describe_line())
    print("columns: successes, median wall of a solve, ratio to ipopt (same formulation), median iterations,")
    print("median rounds (solves per problem), mean objective against ipopt on the scenes both solved")
    t0 = time.perf_counter()
    if args.section in ("paper", "all"):
        for m in (1, 4, 10):
            print(f"paper scenes, m = {m} ({args.seeds} seeds x {args.pairs} pairs), sample-wise hyperplanes:")
            scenes = [
                [f"scenario.obstacles={m}", f"scenario.seed={seed}", f"scenario.pair={pair}"]
                for seed in range(args.seeds)
                for pair in range(args.pairs)
            ]
            # sqpmethod on the coupled NLP does not converge within its 50 iterations here: 30 keep the run short
            limits = {"sqpmethod (qpoases)": ["solver.options.max_iter=30"]}
            # measured: 1/10 and 3/10 successes at m = 1 and 4, 0.25 s a case at m = 4 and seconds beyond
            skip = {("coupled", "sqpmethod (qpoases)"): "rarely converges, seconds a case"} if m == 10 else {}
            run_rows(HOLONOMIC, scenes, SAMPLE_ONLY, limits, skip)
    if args.section in ("arm", "all"):
        print(f"UR5 study (studies/paper_manipulator.toml), pairs 0..{args.arm_pairs - 1}:")
        scenes = [[f"scenario.pair={pair}"] for pair in range(args.arm_pairs)]
        # sqpmethod: measured 102 s and no convergence on examples/ur5.toml with its defaults; capped to stay short
        # fatrop: 1 000 iterations (45 s a case) on the coupled arm without converging; 300 keep it shorter
        limits = {
            "fatrop": ["solver.options.max_iter=300"],
            "sqpmethod (qpoases)": ["solver.options.max_iter=30", "solver.rounds=2"],
            "sqpmethod (hpipm)": ["solver.options.max_iter=30", "solver.rounds=2"],
        }
        skip = {("coupled", s): "not run: minutes a case" for s in SOLVERS if s.startswith("sqpmethod")}
        run_rows(UR5_BASE, scenes, UR5_STUDY, limits, skip)
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
