"""A study's variants paired scene by scene against one of them (run: python benchmarks/paired_variants.py DIR...).

For each results folder of ``sephyr study`` (``results.parquet``) and each variant: how many cases it solves, and
over the scenes that it and the baseline variant (``--baseline``, default ``"all rows"``) both solve, the median of
the paired wall-time ratios and the mean (max) objective gap in %. A scene is a case's grid values (every column
``scenario.*`` and ``initial_guess.name`` the study has). docs/scaling.md's table of the plane budget's studies is
this script's output.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import pyarrow.parquet as pq


def scene_of(row: dict, keys: list[str]) -> tuple:
    return tuple(row[k] for k in keys)


def paired(folder: Path, baseline: str) -> list[str]:
    rows = pq.read_table(folder / "results.parquet").to_pylist()
    keys = sorted(k for k in rows[0] if k.startswith("scenario.") or k == "initial_guess.name")
    by_variant: dict[str, dict[tuple, dict]] = {}
    for row in rows:
        by_variant.setdefault(row["variant"], {})[scene_of(row, keys)] = row
    if baseline not in by_variant:
        raise SystemExit(f"{folder}: no variant {baseline!r}; the study has {sorted(by_variant)}")
    base = by_variant[baseline]
    lines = [f"{folder.name}: {len(base)} scenes, paired against {baseline!r}"]
    for variant, cases in by_variant.items():
        both = [(r, base[s]) for s, r in cases.items() if r["success"] and base[s]["success"]]
        solved = sum(r["success"] for r in cases.values())
        if variant == baseline or not both:
            lines.append(f"  {variant:<12} {solved:>4} solved")
            continue
        wall = statistics.median(r["wall_time_s"] / b["wall_time_s"] for r, b in both)
        gaps = [100.0 * (r["objective"] - b["objective"]) / abs(b["objective"]) for r, b in both]
        lines.append(
            f"  {variant:<12} {solved:>4} solved, {len(both)} paired: wall {wall:.2f}x, "
            f"Opt. {statistics.mean(gaps):+.2f} % ({max(gaps):+.2f} %)"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, help="results folders of sephyr study")
    parser.add_argument("--baseline", default="all rows", help="the variant the others are paired with")
    args = parser.parse_args()
    for folder in args.folders:
        print("\n".join(paired(folder, args.baseline)))


if __name__ == "__main__":
    main()
