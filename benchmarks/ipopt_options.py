"""Ipopt options side by side on the paper's scenes (run: python benchmarks/ipopt_options.py).

Solves the paper's 2D scenes (``examples/holonomic.toml``, m = 10 random rectangles, ten start/goal pairs per
``--seeds`` value) with two sets of Ipopt options, ``--first`` and ``--second``, each merged onto the example's:
by default MUMPS with its matching permutation (``mumps_permuting_scaling = 7``, Ipopt's default) against without
it (``0``, the example's). Each formulation and mode (coupled, decoupled with every row and with a budget of 2;
swept and sample-only) runs through one built planner per set of options, the scenes interleaved and each solved
``--repeats`` times. It prints the median wall, decoupled/coupled within one set, the iterations, the successes,
and how many scenes give the first set's iterations and objective (relative 1e-6). docs/benchmarks.md's table of
``mumps_permuting_scaling`` is this script's output.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import sephyr
from sephyr.errors import ConfigError
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]
HOLONOMIC = ROOT / "examples" / "holonomic.toml"
SAMPLE_ONLY = ['formulation.between_samples="samples"', 'certify.between_samples="warn"']
FORMULATIONS = {
    "coupled": ['formulation.name="coupled"'],
    "decoupled, every row": [],
    "decoupled, budget 2": ["formulation.plane_budget=2"],
}


def overrides(table: list[str]) -> list[str]:
    """Config overrides merging Ipopt options (``KEY=VALUE``, the value in TOML) onto the example's."""
    return [f"solver.ipopt.options.{option}" for option in table]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10, 11], help="environment seeds (ten pairs each)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--first",
        nargs="+",
        default=["mumps_permuting_scaling=7"],
        metavar="KEY=VALUE",
        help="the reference's Ipopt options, merged onto the example's",
    )
    parser.add_argument("--second", nargs="+", default=["mumps_permuting_scaling=0"], metavar="KEY=VALUE")
    args = parser.parse_args()
    print(describe_line())
    print(f"{HOLONOMIC.relative_to(ROOT)}, m = 10, seeds {args.seeds}, median of {args.repeats} solves a scene")
    scenes = [
        ["scenario.obstacles=10", f"scenario.seed={seed}", f"scenario.pair={pair}"]
        for seed in args.seeds
        for pair in range(10)
    ]
    tables = {" ".join(args.first): args.first, " ".join(args.second): args.second}
    if len(tables) < 2:
        parser.error("--first and --second are the same options")
    variants = {
        (mode, formulation, name): [*mode_set, *extra, *overrides(table)]
        for mode, mode_set in (("swept", []), ("sample-only", SAMPLE_ONLY))
        for formulation, extra in FORMULATIONS.items()
        for name, table in tables.items()
    }
    planners = {key: sephyr.PlannerCache(size=4) for key in variants}
    try:
        for key, extra in variants.items():  # build and warm up outside the timings
            planners[key].solve(sephyr.load_config(HOLONOMIC, [*scenes[0], *extra]))
    except ConfigError as exc:  # an option Ipopt or the config refuses: its key, what is accepted
        parser.error(str(exc))
    runs = {key: [[] for _ in scenes] for key in variants}
    for _ in range(args.repeats):
        for i, scene in enumerate(scenes):
            for key, extra in variants.items():
                runs[key][i].append(planners[key].solve(sephyr.load_config(HOLONOMIC, [*scene, *extra])))
    walls = {
        key: statistics.median(statistics.median(1e3 * r.wall_time_s for r in reps) for reps in per)
        for key, per in runs.items()
    }
    print(
        f"\n  {'mode':<13}{'formulation':<22}{'options':<30}{'wall ms':>9}{'/coupled':>10}{'iter':>6}{'success':>9}"
        f"{'as the first':>14}"
    )
    for (mode, formulation, name), per in runs.items():
        first = [reps[0] for reps in per]
        reference = [reps[0] for reps in runs[mode, formulation, next(iter(tables))]]
        same = sum(
            r.iterations == f.iterations and abs(r.objective - f.objective) <= 1e-6 * abs(f.objective)
            for r, f in zip(first, reference, strict=True)
        )
        wall = walls[mode, formulation, name]
        print(
            f"  {mode:<13}{formulation:<22}{name:<30}{wall:>9.2f}{wall / walls[mode, 'coupled', name]:>10.3f}"
            f"{statistics.median(r.iterations for r in first):>6.1f}{sum(r.success for r in first):>6}/{len(first):<3}"
            f"{same:>11}/{len(first)}"
        )


if __name__ == "__main__":
    main()
