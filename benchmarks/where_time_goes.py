"""Where the wall time of a solve goes, coupled vs decoupled (run: python benchmarks/where_time_goes.py).

For the paper's 2D scenes with 1 and 10 obstacles (20 scenes each, the
median of every share), splits a solve into: hyperplane updates (QP-SVM,
LS-SVM, the rest: exact distances, robot vertices, filters), the CasADi ->
Python iteration callback itself, NLP function evaluations, and Ipopt's own
work plus the fixed set-up.  ``--base`` picks the config (default: the
paper's settings, ``studies/bases/paper_holonomic.toml``; the shipped example
uses the closest_points backend instead of ProxQP).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import sephyr
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]


def parts(r: sephyr.Result) -> dict[str, float]:
    s = r.solver_stats
    evals = sum(v for k, v in s.items() if k.startswith("t_wall_nlp"))
    update = r.hyperplanes["t_update_s"]
    callback = s.get("t_wall_callback", 0.0) - update
    return {
        "wall (ms)": 1e3 * r.wall_time_s,
        "iterations": r.iterations,
        "updates: QP-SVM %": 100 * r.t_qp_s / r.wall_time_s,
        "updates: LS-SVM %": 100 * r.t_ls_s / r.wall_time_s,
        "updates: rest %": 100 * (update - r.t_qp_s - r.t_ls_s) / r.wall_time_s,
        "iteration callback overhead %": 100 * max(callback, 0.0) / r.wall_time_s,
        "function evaluations %": 100 * evals / r.wall_time_s,
        "Ipopt + set-up %": 100 * (r.wall_time_s - update - max(callback, 0.0) - evals) / r.wall_time_s,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=str(ROOT / "studies" / "bases" / "paper_holonomic.toml"))
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for every solve, e.g. formulation.between_samples='\"swept\"'",
    )
    args = parser.parse_args(argv)
    print(
        f"machine: {describe_line()}; base "
        f"{Path(args.base).relative_to(ROOT) if Path(args.base).is_relative_to(ROOT) else args.base}"
        + "".join(f"; --set {o}" for o in args.overrides)
        + "\n"
    )
    base = Path(args.base)
    for m in (1, 10):
        print(f"m = {m} obstacles (median over 20 scenes)")
        table = {}
        for formulation in ("coupled", "decoupled"):
            rows = []
            cache = sephyr.PlannerCache()  # one build per formulation; the solve times exclude it anyway
            configs = [
                sephyr.load_config(
                    base,
                    [
                        f"scenario.obstacles={m}",
                        f"scenario.seed={seed}",
                        f"scenario.pair={pair}",
                        f'formulation.name="{formulation}"',
                        *args.overrides,
                    ],
                )
                for seed in range(2)
                for pair in range(10)
            ]
            cache.solve(configs[0])  # warm-up
            for config in configs:
                rows.append(parts(cache.solve(config)))
            table[formulation] = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        print(f"  {'':34}{'coupled':>10}{'decoupled':>11}")
        for key in table["coupled"]:
            print(f"  {key:34}{table['coupled'][key]:>10.2f}{table['decoupled'][key]:>11.2f}")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
