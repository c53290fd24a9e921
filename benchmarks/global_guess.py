"""Success in growing maps with and without a global initial guess (run: python benchmarks/global_guess.py).

The holonomic robot of ``examples/holonomic.toml`` in W x W m maps at the paper's density (m = W²/10 random
rectangles, N = 3W, horizon W s), start/goal ``--pairs`` of ``--seeds`` environment seeds that nothing was tuned
on, each solved from the straight line and from OMPL's path (``initial_guess.name = "ompl"``, RRT-Connect, seed
1), decoupled and coupled (``--formulations``).  A success is a plan certified collision-free by exact distances,
between samples included.  Rows go to ``--out`` (CSV, one per case, written as each case ends; a rerun skips the
cases already there), then the table: success, median iterations, solve and guess seconds, and the guess's share
of the solve (the median over the successes of each scene's guess / solve).  The machine is described on the
first line; compare within one run only.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
from pathlib import Path

import sephyr

HOLONOMIC = Path(__file__).resolve().parents[1] / "examples" / "holonomic.toml"
FIELDS = ("width", "m", "formulation", "guess", "seed", "pair", "success", "status", "iterations", "solve_s", "guess_s")


def case_config(width: int, formulation: str, guess: str, seed: int, pair: int, extra: list[str]) -> sephyr.Config:
    m = width * width // 10
    return sephyr.load_config(
        HOLONOMIC,
        [
            f"scenario.obstacles={m}",
            f"scenario.workspace={float(width)}",
            f"scenario.seed={seed}",
            f"scenario.pair={pair}",
            f"transcription.N={3 * width}",
            f"transcription.horizon={float(width)}",
            f'formulation.name="{formulation}"',
            f'initial_guess.name="{guess}"',
            *extra,
        ],
    )


def run_case(width, formulation, guess, seed, pair, extra) -> dict:
    result = sephyr.solve(case_config(width, formulation, guess, seed, pair, extra))
    record = result.solver_stats.get("initial_guess", {})
    return {
        "width": width,
        "m": width * width // 10,
        "formulation": formulation,
        "guess": guess,
        "seed": seed,
        "pair": pair,
        "success": int(result.success),
        "status": result.status,
        "iterations": result.iterations,
        "solve_s": f"{result.wall_time_s:.4f}",
        "guess_s": f"{record.get('time_s', 0.0):.4f}",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--widths", type=int, nargs="+", default=[20, 40])
    parser.add_argument("--seeds", type=int, nargs="+", default=[30, 31])
    parser.add_argument("--pairs", type=int, nargs="+", default=list(range(10)))
    parser.add_argument("--formulations", nargs="+", default=["decoupled", "coupled"])
    parser.add_argument("--guesses", nargs="+", default=["straight_line", "ompl"])
    parser.add_argument("--set", dest="extra", action="append", default=[], help="a config override for every case")
    parser.add_argument("--out", type=Path, default=Path("global_guess.csv"))
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    done = set()
    if args.out.exists():
        with args.out.open() as f:
            done = {tuple(row[k] for k in FIELDS[:6]) for row in csv.DictReader(f)}
    new = not args.out.exists()
    with args.out.open("a", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        if new:
            writer.writeheader()
        for width in args.widths:
            for formulation in args.formulations:
                for seed in args.seeds:
                    for pair in args.pairs:
                        for guess in args.guesses:
                            key = (str(width), str(width * width // 10), formulation, guess, str(seed), str(pair))
                            if key in done:
                                continue
                            row = run_case(width, formulation, guess, seed, pair, args.extra)
                            writer.writerow(row)
                            f.flush()
                            print(" ".join(f"{k}={row[k]}" for k in FIELDS), flush=True)
    summarise(args.out)


def summarise(path: Path) -> None:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((int(row["width"]), int(row["m"]), row["formulation"], row["guess"]), []).append(row)
    print(
        f"\n  {'W':>3}{'m':>5}  {'formulation':<13}{'guess':<15}{'success':>9}{'iter':>6}{'solve s':>9}{'guess s':>9}"
        f"{'guess/solve':>13}"
    )
    for (width, m, formulation, guess), group in sorted(groups.items()):
        ok = [r for r in group if r["success"] == "1"]
        share = ""
        if ok:
            iterations = statistics.median(int(r["iterations"]) for r in ok)
            solve = statistics.median(float(r["solve_s"]) for r in ok)
            spent = statistics.median(float(r["guess_s"]) for r in ok)
            ratio = statistics.median(float(r["guess_s"]) / float(r["solve_s"]) for r in ok)  # each scene's own
            share = f"{iterations:>6.0f}{solve:>9.3f}{spent:>9.3f}{ratio:>13.3f}"
        print(f"  {width:>3}{m:>5}  {formulation:<13}{guess:<15}{len(ok):>5}/{len(group):<3}{share}")


if __name__ == "__main__":
    main()
