"""Cost against the number of obstacles: all plane rows against a fixed budget (run: python benchmarks/scaling.py).

Sections (``--section``, default all):

* ``paper`` — the paper's 2D scenes with m = 10 rectangles (``examples/holonomic.toml``, random rectangles),
  held-out seeds 10.. (``--seeds``) x 10 start/goal pairs: coupled, decoupled with every row, and decoupled with
  ``formulation.plane_budget`` = 1, 2 and 3, all with the example's Ipopt, and decoupled with Fatrop (every row,
  budget 2), both with swept hyperplanes (the example's default) and sample-only.
  One built :class:`sephyr.Planner` per variant and structure (the build is out of the timings), solves
  interleaved, ``--repeats`` of each, the median kept.
* ``maps`` — larger maps at the paper's density (W x W m, m = W²/10 rectangles, N = 3W): build and solve time,
  iterations and success of decoupled all-rows against the budget (with Ipopt, and the budget with Fatrop), for
  W = 10, 20, 40 (``--widths``).
* ``counts`` — one 40 x 40 m map size and N = 120, m = 10, 40, 160 (``--counts``), budget 2: how the solve grows
  with m alone (one planner per scene, the build out of the timing, median of ``--repeats`` solves).
* ``huge`` — m = 2 000, 10 000, 20 000 rectangles (``--huge``) at the paper's density, N = 120, budget 2, the
  ``--map-seeds`` seeds: build, solve, iterations, status and the process's peak memory, one process per map.
* ``certify`` — the certificate of a huge map's plan (the ``--huge`` sizes, seed ``--first-map-seed``, from
  OMPL's path unless ``--set`` says otherwise): its culled grid by the sort-and-sweep window against the whole grid
  of bounding spheres (``shapes.distance.WINDOW_SHARE`` set below 0), interleaved and each first in turn,
  ``--repeats`` of each, and whether the two certificates agree field for field.
* ``throughput`` — ``sephyr study studies/throughput.toml`` (80 paper cases) as a user runs it, ``--repeats``
  times: the whole command's wall, process start included, against the sum of the solve times its results record.

``--set`` adds overrides to the maps, counts, huge and certify sections' cases (e.g. ``initial_guess.name="ompl"``).

Prints medians, ratios against the baseline of the same run, and the objective's gap to all rows (only cases
both solve). The machine is described on the first line; compare ratios within one run only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import sephyr
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]
HOLONOMIC = ROOT / "examples" / "holonomic.toml"
SAMPLE_ONLY = ['formulation.between_samples="samples"', 'certify.between_samples="warn"']


def median(values) -> float:
    values = [v for v in values if v == v]
    return statistics.median(values) if values else float("nan")


def variants(mode: list[str]) -> dict[str, list[str]]:
    return {
        "coupled": ['formulation.name="coupled"', *mode],
        "decoupled, all rows": [*mode],
        **{f"decoupled, budget {b}": [*mode, f"formulation.plane_budget={b}"] for b in (1, 2, 3)},
        # the stage-wise solver the decoupled rows suit (docs/solvers.md), beside the example's Ipopt
        "decoupled, fatrop": [*mode, 'solver.name="fatrop"'],
        "decoupled, budget 2, fatrop": [*mode, "formulation.plane_budget=2", 'solver.name="fatrop"'],
    }


def paper(args) -> None:
    print("## The paper's 2D scenes, m = 10, build excluded (one planner per variant)")
    scenes = [
        ["scenario.obstacles=10", f"scenario.seed={seed}", f"scenario.pair={pair}"]
        for seed in range(10, 10 + args.seeds)
        for pair in range(10)
    ]
    for label, mode in (("swept (the example's default)", []), ("sample-only", SAMPLE_ONLY)):
        names = variants(mode)
        caches = {name: sephyr.PlannerCache(size=4) for name in names}
        runs = {name: [[] for _ in scenes] for name in names}
        for name, extra in names.items():  # build and warm up outside the timings
            caches[name].solve(sephyr.load_config(HOLONOMIC, [*scenes[0], *extra]))
        for _ in range(args.repeats):
            for i, scene in enumerate(scenes):
                for name, extra in names.items():
                    runs[name][i].append(caches[name].solve(sephyr.load_config(HOLONOMIC, [*scene, *extra])))
        print(f"\n{label}: {len(scenes)} scenes, median of {args.repeats} solves each")
        print(
            f"  {'variant':<24}{'wall ms':>9}{'/coupled':>10}{'/all rows':>11}{'iter':>6}{'Opt. gap %':>12}"
            f"{'success':>9}{'overflows':>11}"
        )
        walls = {name: median(median(1e3 * r.wall_time_s for r in reps) for reps in per) for name, per in runs.items()}
        every = runs["decoupled, all rows"]
        for name, per in runs.items():
            first = [reps[0] for reps in per]
            both = [(r, a[0]) for r, a in zip(first, every, strict=True) if r.success and a[0].success]
            gaps = [100 * (r.objective - a.objective) / abs(a.objective) for r, a in both]
            print(
                f"  {name:<24}{walls[name]:>9.2f}{walls[name] / walls['coupled']:>10.2f}"
                f"{walls[name] / walls['decoupled, all rows']:>11.2f}{median(r.iterations for r in first):>6.0f}"
                f"{median(gaps) if gaps else float('nan'):>+12.3f}{sum(r.success for r in first):>6}/{len(first):<3}"
                f"{sum(r.hyperplanes.get('budget_overflows', 0) > 0 for r in first):>8}"
            )


def maps(args) -> None:
    print("\n## Larger maps at the paper's density: W x W m, m = W²/10 rectangles, N = 3W (swept, build included)")
    print(f"  {'W':>3}{'m':>5}{'N':>5}  {'variant':<20}{'build s':>9}{'solve s':>9}{'iter':>6}{'success':>9}")
    for width in args.widths:
        m, n = width * width // 10, 3 * width
        for name, extra in (
            ("all rows", []),
            ("budget 2", ["formulation.plane_budget=2"]),
            ("budget 2, fatrop", ["formulation.plane_budget=2", 'solver.name="fatrop"']),
        ):
            builds, solves, iters, ok = [], [], [], 0
            for seed in map_seeds(args):
                result = sephyr.solve(map_config(m, float(width), n, seed, [*extra, *args.extra]))
                builds.append(result.build_time_s)
                solves.append(result.wall_time_s)
                iters.append(result.iterations)
                ok += result.success
            print(
                f"  {width:>3}{m:>5}{n:>5}  {name:<20}{median(builds):>9.2f}{median(solves):>9.3f}"
                f"{median(iters):>6.0f}{ok:>6}/{args.map_seeds}"
            )


def map_seeds(args) -> range:
    return range(args.first_map_seed, args.first_map_seed + args.map_seeds)


def map_config(m: int, width: float, n: int, seed: int, extra: list[str]) -> sephyr.Config:
    return sephyr.load_config(
        HOLONOMIC,
        [
            f"scenario.obstacles={m}",
            f"scenario.workspace={width}",
            f"scenario.seed={seed}",
            "scenario.pair=5",
            f"transcription.N={n}",
            f"transcription.horizon={width}",
            *extra,
        ],
    )


def counts(args) -> None:
    print("\n## One 40 x 40 m map size, N = 120, budget 2: the solve against m alone (build excluded)")
    print(f"  {'m':>5}  {'solve ms':>9}{'/ m = ' + str(args.counts[0]):>12}{'iter':>6}{'success':>9}")
    first = None
    for m in args.counts:
        solves, iters, ok = [], [], 0
        for seed in map_seeds(args):
            planner = sephyr.Planner(map_config(m, 40.0, 120, seed, ["formulation.plane_budget=2", *args.extra]))
            runs = [planner.solve() for _ in range(args.repeats + 1)][1:]  # the first solve carries the build
            solves.append(median(r.wall_time_s for r in runs))
            iters.append(runs[0].iterations)
            ok += runs[0].success
        first = first or median(solves)
        print(
            f"  {m:>5}  {1e3 * median(solves):>9.1f}{median(solves) / first:>12.2f}{median(iters):>6.0f}"
            f"{ok:>6}/{args.map_seeds}"
        )


def huge(args) -> None:
    import subprocess

    seeds = list(map_seeds(args))
    overrides = f", {' '.join(args.extra)}" if args.extra else ""
    print(f"\n## Huge maps at the paper's density, N = 120, budget 2{overrides}, seeds {seeds} (one process each)")
    print(f"  {'m':>6}{'W':>6}{'seed':>6}  {'build s':>9}{'solve s':>9}{'iter':>6}  {'status':<26}{'peak MB':>9}")
    sets = [a for extra in args.extra for a in ("--set", extra)]
    for m in args.huge:
        for seed in seeds:
            out = subprocess.run(
                [sys.executable, __file__, "--one-huge", str(m), "--first-map-seed", str(seed), *sets],
                capture_output=True,
                text=True,
                check=False,
            )
            if out.returncode != 0:
                print(f"  {m:>6}{'':>6}{seed:>6}  failed: {out.stderr.strip().splitlines()[-1:]}")
                continue
            width, build, solve, iterations, status, peak = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"  {m:>6}{width:>6.0f}{seed:>6}  {build:>9.2f}{solve:>9.2f}{iterations:>6}  {status:<26}{peak:>9.0f}"
            )


def certify_section(args) -> None:
    import time

    from sephyr import certify
    from sephyr.shapes import distance

    extra = ['initial_guess.name="ompl"', *args.extra]  # a --set of the guess comes later, so it wins
    seed = args.first_map_seed
    print(f"\n## The certificate of a huge map's plan: window against the whole grid ({' '.join(extra)}, seed {seed})")
    print(f"  {'m':>6}  {'status':<24}{'window s':>10}{'whole s':>9}{'ratio':>7}  same certificate")
    share = distance.WINDOW_SHARE
    for m in args.huge:
        width = round((10 * m) ** 0.5, 1)
        planner = sephyr.Planner(map_config(m, width, 120, seed, ["formulation.plane_budget=2", *extra]))
        result = planner.solve()
        if planner.final_x is None:  # a retry's plan is another planner's NLP vector
            print(f"  {m:>6}  {result.status:<24}  (solved by a retry: not timed)")
            continue
        options = planner.config["certify"]
        keys = ("refine", "margin", "tolerance", "screen")
        times, certificates = {"window": [], "whole": []}, {}
        try:
            variants = [("window", share), ("whole", -1.0)]
            for repeat in range(args.repeats):  # each first in turn: in one process the first of a round was slower
                for name, value in variants[repeat % 2 :] + variants[: repeat % 2]:
                    distance.WINDOW_SHARE = value  # below 0: the window always gives up
                    t0 = time.perf_counter()
                    found, _ = certify.certify(
                        planner.ocp, planner.final_x, planner.pipeline.certifier, **{k: options[k] for k in keys}
                    )
                    times[name].append(time.perf_counter() - t0)
                    certificates[name] = json.dumps(found.to_dict(), sort_keys=True)
        finally:
            distance.WINDOW_SHARE = share
        window, whole = median(times["window"]), median(times["whole"])
        same = certificates["window"] == certificates["whole"]
        print(f"  {m:>6}  {result.status:<24}{window:>10.3f}{whole:>9.3f}{window / whole:>7.2f}  {same}")


def throughput(args) -> None:
    import shutil
    import subprocess
    import tempfile
    import time

    from sephyr.studies.folder import read_results

    command = shutil.which("sephyr", path=str(Path(sys.executable).parent)) or shutil.which("sephyr")
    if command is None:
        sys.exit("the `sephyr` command is not installed beside this Python: pip install -e . (see the README)")
    print("\n## `sephyr study studies/throughput.toml` (80 paper cases): the whole command against its solves")
    print(f"  {'run':>3}  {'whole s':>8}{'solves s':>10}{'ratio':>7}{'success':>9}")
    ratios = []
    for run in range(1, args.repeats + 1):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run(
                [command, "study", str(ROOT / "studies" / "throughput.toml"), "--out", out, "--no-progress"],
                check=True,
                capture_output=True,
            )
            whole = time.perf_counter() - start
            rows = read_results(out).to_pydict()
        solves, ok = sum(rows["wall_time_s"]), rows["success"]
        ratios.append(whole / solves)
        print(f"  {run:>3}  {whole:>8.2f}{solves:>10.2f}{ratios[-1]:>7.2f}{sum(ok):>6}/{len(ok)}")
    print(f"  median ratio {median(ratios):.2f}")


def one_huge(m: int, seed: int, extra: list[str]) -> None:
    """One huge map in this process (``huge`` runs each in its own, so that the peak memory is its own)."""
    import resource

    width = round((10 * m) ** 0.5, 1)
    r = sephyr.solve(map_config(m, width, 120, seed, ["formulation.plane_budget=2", *extra]))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps([width, r.build_time_s, r.wall_time_s, r.iterations, r.status, peak_mb]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--section", choices=("paper", "maps", "counts", "huge", "certify", "throughput", "all"), default="all"
    )
    parser.add_argument("--seeds", type=int, default=2, help="held-out environment seeds of the paper section")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--widths", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--map-seeds", type=int, default=3)
    parser.add_argument("--first-map-seed", type=int, default=10, help="the maps' seeds start here")
    parser.add_argument("--counts", type=int, nargs="+", default=[10, 40, 160])
    parser.add_argument("--huge", type=int, nargs="+", default=[2000, 10000, 20000])
    parser.add_argument(
        "--set",
        dest="extra",
        action="append",
        default=[],
        help="a config override for the maps, counts, huge and certify sections",
    )
    parser.add_argument("--one-huge", type=int, help=argparse.SUPPRESS)  # the ``huge`` section's child process
    args = parser.parse_args()
    if args.one_huge:
        one_huge(args.one_huge, args.first_map_seed, args.extra)
        return
    print(describe_line())
    if args.section in ("paper", "all"):
        paper(args)
    if args.section in ("maps", "all"):
        maps(args)
    if args.section in ("counts", "all"):
        counts(args)
    if args.section in ("huge", "all"):
        huge(args)
    if args.section in ("certify", "all"):
        certify_section(args)
    if args.section in ("throughput", "all"):
        throughput(args)


if __name__ == "__main__":
    main()
