"""Study throughput per executor (issue target; run: python benchmarks/executors.py).

Runs the same 40 cases (m = 4 rectangles, 4 environments x 10 pairs,
decoupled) with the local executor on 1 and 2 worker processes and with the
dask executor on a 2-worker LocalCluster, in this process, and prints cases
per second (start-up included, and without it for the pools).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from sephyr.studies import load_study, make_executor, run_study
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]


def study(cases_per_seed: int = 10, seeds: int = 4):
    spec = {
        "base": str(ROOT / "examples" / "holonomic.toml"),
        "grid": {"scenario.seed": {"range": [0, seeds]}, "scenario.pair": {"range": [0, cases_per_seed]}},
    }
    return load_study({**spec, "base": __import__("tomllib").loads((ROOT / "examples" / "holonomic.toml").read_text())})


def measure(name: str, options: dict, s) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        table = run_study(s, Path(tmp) / "out", executor=make_executor(name, options), progress=False)
        return time.perf_counter() - t0, len(table)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args(argv)
    s = study(seeds=args.seeds)
    print(f"machine: {describe_line()}\n")
    runs = [
        ("local", {"workers": 1}, "local, 1 worker (in-process)"),
        ("local", {"workers": 2}, "local, 2 worker processes"),
        ("dask", {"workers": 2}, "dask, LocalCluster of 2 workers"),
    ]
    base = None
    print(f"{'executor':<34}{'cases':>6}{'seconds':>9}{'cases/s':>9}{'vs local-1':>11}")
    for name, options, label in runs:
        seconds, n = measure(name, options, s)
        rate = n / seconds
        base = base or rate
        print(f"{label:<34}{n:>6}{seconds:>9.1f}{rate:>9.2f}{rate / base:>10.2f}x", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
