"""Bodies that turn: sample-only against swept hyperplanes, side by side (run: python benchmarks/between_samples.py).

For the UR5 (``examples/ur5.toml``, all six link capsules) and the turning
rectangle (``examples/unicycle.toml``, ``examples/unicycle_moving.toml``) on
a few scenes, each mode built once per scene and solved ``--repeats`` times,
interleaved, in this process.  Per row: the median solve wall time (the
solve call, updates included), the median hyperplane update time, the
iterations, the certificate's own time (the proof between samples included,
which the wall time leaves out), and how the result ended, with the proven
clearance.  The ratios compare swept with sample-only on the same scene.
"""

from __future__ import annotations

import argparse
import statistics
import time

import sephyr
from sephyr.studies.provenance import describe_line
from speed import ROOT

SCENES = {
    "ur5 seed 1 pair 5": (ROOT / "examples" / "ur5.toml", ["scenario.seed=1", "scenario.pair=5"]),
    "ur5 seed 2 pair 2": (ROOT / "examples" / "ur5.toml", ["scenario.seed=2", "scenario.pair=2"]),
    "unicycle seed 10 pair 3": (ROOT / "examples" / "unicycle.toml", ["scenario.seed=10", "scenario.pair=3"]),
    "unicycle, moving seed 5": (ROOT / "examples" / "unicycle_moving.toml", []),
}
MODES = ("samples", "swept")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(describe_line())
    print("scene, mode: median wall (ms), median update (ms), iterations, certificate (ms), status, proven clearance")
    for scene, (path, sets) in SCENES.items():
        planners = {
            mode: sephyr.Planner(sephyr.load_config(path, [*sets, f'formulation.between_samples="{mode}"']))
            for mode in MODES
        }
        runs = {mode: [] for mode in MODES}
        for _ in range(args.repeats):
            for mode, planner in planners.items():
                t0 = time.perf_counter()
                result = planner.solve()
                runs[mode].append((result, time.perf_counter() - t0 - result.wall_time_s))
        wall = {}
        for mode, rs in runs.items():
            result = rs[-1][0]
            wall[mode] = statistics.median(r.wall_time_s for r, _ in rs)
            print(
                f"  {scene:24s} {mode:8s} {1e3 * wall[mode]:8.1f} "
                f"{1e3 * statistics.median(r.hyperplanes['t_update_s'] for r, _ in rs):8.1f} {result.iterations:5d} "
                f"{1e3 * statistics.median(extra for _, extra in rs):8.1f}  {result.status:26s} "
                f"{result.proven_clearance:+.4f} m"
            )
        print(f"  {scene:24s} swept / samples wall {wall['swept'] / wall['samples']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
