"""The speed targets, coupled and decoupled side by side in one process (run: python benchmarks/speed.py).

Sections (``--section``, default all):

* ``paper`` — the paper's 2D scenes (``studies/paper_obstacles.toml``: random
  rectangles, seeds x start/goal pairs) for m = 1, 4, 10: coupled, decoupled
  with QP-SVM through ProxQP (the paper's backend) and decoupled with the
  ``closest_points`` backend (the shipped default), all on the example's
  other settings with the paper's sample-only hyperplanes (the example's own
  default for this robot is swept hyperplanes: the two ``swept`` rows, see
  docs/between_samples.md).  Every variant solves
  through one built :class:`sephyr.Planner` per structure, so the build is
  out of the timing on both sides; each case is solved ``--repeats`` times,
  interleaved, and its median kept.  Prints median wall times, the ratio of
  the medians, iterations, time per iteration, the time per iteration spent
  outside Ipopt (the iteration callback with the update, and the
  live-parameter evaluations) and the objective against coupled.
* ``fixed`` — what a zero-iteration solve costs (``max_iter = 0``).
* ``arm`` — ``examples/ur5.toml`` and the paper's manipulator pairs
  (``studies/paper_manipulator.toml``'s grid), coupled vs decoupled.
* ``study`` — 80 cases (the paper's base config, m = 4, 4 seeds x 10 pairs
  x both formulations) through ``run_study`` with one worker: its wall time against the sum of
  its solve times, and cases per second.  ``--baseline-python PATH`` runs
  the same section with another installation (e.g. an older sephyr) in a
  subprocess, so old and new are measured on one machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import sephyr
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]
HOLONOMIC = ROOT / "examples" / "holonomic.toml"
#: the paper's method: hyperplanes at the samples only, a cut between samples counted but not failed
SAMPLE_ONLY = ['formulation.between_samples="samples"', 'certify.between_samples="warn"']
VARIANTS = {
    "coupled": ['formulation.name="coupled"'],
    "decoupled (qp: proxqp)": [
        'formulation.name="decoupled"',
        'hyperplanes.collision_free={backend="qp", solver="proxqp"}',
    ],
    "decoupled (closest_points)": [
        'formulation.name="decoupled"',
        'hyperplanes.collision_free={backend="closest_points"}',
    ],
    "coupled, swept": ['formulation.name="coupled"', 'formulation.between_samples="swept"'],
    "decoupled, swept": [
        'formulation.name="decoupled"',
        'hyperplanes.collision_free={backend="closest_points"}',
        'formulation.between_samples="swept"',
    ],
}


def median(values) -> float:
    values = [v for v in values if v == v]
    return statistics.median(values) if values else float("nan")


def per_iteration(r: sephyr.Result) -> dict:
    s, it = r.solver_stats, max(r.iterations, 1)
    outside = s.get("t_wall_callback", 0.0)  # the only crossing into Python: the iteration callback
    return {
        "wall_ms": 1e3 * r.wall_time_s,
        "iterations": r.iterations,
        "ms_per_iter": 1e3 * r.wall_time_s / it,
        "outside_us_per_iter": 1e6 * outside / it,
        "update_us_per_iter": 1e6 * r.hyperplanes.get("t_update_s", 0.0) / it,
        "pairs_per_iter": (r.n_ls + r.n_qp) / it,
        "objective": r.objective,
        "success": r.success,
    }


def solve_cases(configs: dict[str, list], repeats: int) -> dict[str, list[dict]]:
    """{variant: [per-case medians]}: one planner per variant and structure, repeats interleaved."""
    caches = {name: sephyr.PlannerCache(size=4) for name in configs}
    runs: dict[str, list[list[dict]]] = {name: [[] for _ in cases] for name, cases in configs.items()}
    for name, cases in configs.items():  # build and warm up outside the timings
        caches[name].solve(cases[0])
    for _ in range(repeats):
        for i in range(len(next(iter(configs.values())))):
            for name, cases in configs.items():
                runs[name][i].append(per_iteration(caches[name].solve(cases[i])))
    out = {}
    for name, per_case in runs.items():
        out[name] = [
            {
                k: (median(r[k] for r in reps) if k not in ("success", "objective", "iterations") else reps[0][k])
                for k in reps[0]
            }
            for reps in per_case
        ]
    return out


def paper(args) -> None:
    print("## The paper's 2D scenes (studies/paper_obstacles.toml), build excluded on both sides")
    for m in (1, 4, 10):
        configs = {
            name: [
                sephyr.load_config(
                    HOLONOMIC,
                    [f"scenario.obstacles={m}", f"scenario.seed={seed}", f"scenario.pair={pair}", *SAMPLE_ONLY, *extra],
                )
                for seed in range(args.seeds)
                for pair in range(10)
            ]
            for name, extra in VARIANTS.items()
        }
        rows = solve_cases(configs, args.repeats)
        coupled = rows["coupled"]
        print(
            f"\nm = {m}: {len(coupled)} scenes, median of {args.repeats} solves each (pairs/iter: hyperplanes "
            "computed per iteration; coupled: none)"
        )
        print(
            f"  {'variant':<28}{'wall ms':>9}{'ratio':>7}{'iter':>6}{'ms/iter':>9}"
            f"{'outside us/iter':>17}{'update us/iter':>16}{'pairs/iter':>12}{'Opt. %':>8}{'success':>9}"
        )
        base = median(r["wall_ms"] for r in coupled)
        for name, cases in rows.items():
            wall = median(r["wall_ms"] for r in cases)
            both = [(a, c) for a, c in zip(cases, coupled, strict=True) if a["success"] and c["success"]]
            gap = 100 * statistics.mean((a["objective"] - c["objective"]) / abs(c["objective"]) for a, c in both)
            print(
                f"  {name:<28}{wall:>9.2f}{wall / base:>7.2f}{median(r['iterations'] for r in cases):>6.1f}"
                f"{median(r['ms_per_iter'] for r in cases):>9.3f}"
                f"{median(r['outside_us_per_iter'] for r in cases):>17.0f}"
                f"{median(r['update_us_per_iter'] for r in cases):>16.0f}"
                + (
                    f"{'–':>12}"
                    if name.startswith("coupled")
                    else f"{median(r['pairs_per_iter'] for r in cases):>12.1f}"
                )
                + f"{gap:>8.2f}{sum(r['success'] for r in cases):>6}/{len(cases)}",
                flush=True,
            )


def fixed(args) -> None:
    print("\n## Fixed cost of a solve: max_iter = 0, built planner (median of 50)")
    for form in ("coupled", "decoupled"):
        for label, extra in (
            ("Ipopt's multiplier estimate", ["solver.options.constr_mult_init_max=1000.0"]),
            ("constr_mult_init_max = 0", ["solver.options.constr_mult_init_max=0.0"]),
        ):
            planner = sephyr.Planner(
                sephyr.load_config(
                    HOLONOMIC, [f'formulation.name="{form}"', "solver.options.max_iter=0", *SAMPLE_ONLY, *extra]
                )
            )
            times = []
            for _ in range(50):
                times.append(planner.solve().wall_time_s)
            print(f"  {form:<10} {label:<28} {1e3 * median(times):.3f} ms")


def arm(args) -> None:
    print("\n## The arm")
    ur5 = ROOT / "examples" / "ur5.toml"
    for name, extra in VARIANTS.items():
        planner = sephyr.Planner(sephyr.load_config(ur5, extra))
        r = min((planner.solve() for _ in range(3)), key=lambda r: r.wall_time_s)
        print(
            f"  examples/ur5.toml {name:<28} {r.status:<16} {r.iterations:>4} it  {1e3 * r.wall_time_s:8.1f} ms  "
            f"{1e3 * r.wall_per_iter_s:6.2f} ms/it  T {r.final_time_s:.4f} s",
            flush=True,
        )
    # the paper's manipulator study: its start/goal pairs and its one variant (last link only, [0.1, 0.1, 5])
    spec = tomllib.loads((ROOT / "studies" / "paper_manipulator.toml").read_text())
    pairs = range(*spec["grid"]["scenario.pair"]["range"])
    variant = [f"{k}={json.dumps(v)}" for k, v in spec["variants"][0].items() if k != "name"]
    rows = {}
    for name, extra in VARIANTS.items():
        cache = sephyr.PlannerCache()
        rows[name] = [
            cache.solve(sephyr.load_config(ur5, [*variant, f"scenario.pair={pair}", *extra])) for pair in pairs
        ]
    coupled = rows["coupled"]
    base_wall = median(r.wall_time_s for r in coupled)
    print(f"  studies/paper_manipulator.toml: {len(coupled)} start/goal pairs, {spec['variants'][0]['name']}")
    for name, results in rows.items():
        wall = median(r.wall_time_s for r in results)
        gap = 100 * statistics.mean(
            (r.final_time_s - c.final_time_s) / c.final_time_s for r, c in zip(results, coupled, strict=True)
        )
        print(
            f"    {name:<28} median {1e3 * wall:7.1f} ms  ratio {wall / base_wall:.2f}  "
            f"{median(r.iterations for r in results):5.1f} it"
            f"  {1e3 * median(r.wall_per_iter_s for r in results):5.2f} ms/it  success "
            f"{sum(r.success for r in results)}/{len(results)}  T vs coupled {gap:+.2f} %",
            flush=True,
        )


def study_throughput(seeds: int) -> dict:
    from sephyr.studies import load_study, run_study
    from sephyr.studies.table import ResultsTable

    base = tomllib.loads(
        (ROOT / "studies" / "bases" / "paper_holonomic.toml").read_text()
    )  # one config that old installations read too
    base["scenario"]["obstacles"] = 4
    spec = {
        "base": base,
        "study": {"name": "throughput"},
        "grid": {
            "scenario.seed": {"range": [0, seeds]},
            "scenario.pair": {"range": [0, 10]},
            "formulation.name": ["coupled", "decoupled"],
        },
    }
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_study(load_study(spec), Path(tmp) / "out", workers=1, progress=False)
        wall = time.perf_counter() - t0
        rows = ResultsTable.read(Path(tmp) / "out" / "results.parquet")
    return {
        "cases": len(rows),
        "wall_s": wall,
        "solve_s": sum(r["wall_time_s"] for r in rows),
        "build_s": sum(r["build_time_s"] or 0.0 for r in rows),
        "success": sum(bool(r["success"]) for r in rows),
        "version": sephyr.__version__,
    }


def study(args) -> None:
    print(f"\n## Study throughput: {args.seeds * 20} cases (m = 4), one worker")
    measured = {"this sephyr": study_throughput(args.seeds)}
    if args.baseline_python:
        out = subprocess.run(
            [args.baseline_python, __file__, "--section", "study-json", "--seeds", str(args.seeds)],
            capture_output=True,
            text=True,
            check=True,
        )
        measured[f"baseline ({args.baseline_python})"] = json.loads(out.stdout.strip().splitlines()[-1])
    for name, m in measured.items():
        print(
            f"  {name:<40} {m['cases']} cases in {m['wall_s']:.2f} s = {m['cases'] / m['wall_s']:.2f} cases/s; "
            f"solves {m['solve_s']:.2f} s (wall / solves {m['wall_s'] / m['solve_s']:.2f}), build {m['build_s']:.2f} "
            f"s, success {m['success']}"
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=["all", "paper", "fixed", "arm", "study", "study-json"], default="all")
    parser.add_argument(
        "--seeds", type=int, default=2, help="environments per obstacle count (10 start/goal pairs each)"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--baseline-python",
        default="",
        help="another interpreter with sephyr installed: its study section is measured too",
    )
    args = parser.parse_args(argv)
    if args.section == "study-json":  # what --baseline-python runs
        print(json.dumps(study_throughput(args.seeds)))
        return 0
    print(f"machine: {describe_line()}; {time.strftime('%Y-%m-%d')}\n")
    for name, section in (("paper", paper), ("fixed", fixed), ("arm", arm), ("study", study)):
        if args.section in ("all", name):
            section(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
