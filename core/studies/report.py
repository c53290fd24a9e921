"""Study reports: the paper's Table I layout, success rates, and the wall-time figure."""

from __future__ import annotations

import json
import math
import re
import statistics
from collections import Counter, defaultdict
from pathlib import Path

from ..errors import ConfigError, closest
from ..files import read_regular_text, regular_file_exists, write_in_folder, write_text_in_folder
from ..result import json_safe
from .definition import load_study
from .folder import (
    MAX_STUDY_FILE_BYTES,
    SUCCESS_FIGURE,
    WALL_TIME_FIGURE,
    check_study_folder,
    drop_unknown_rows,
    read_case_list,
    read_study_file,
)
from .table import ResultsTable, table_exists

OBSTACLES_KEY = "scenario.obstacles"


def _median(values) -> float:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return statistics.median(values) if values else math.nan


def _mean(values) -> float:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return statistics.fmean(values) if values else math.nan


def summarise(rows: list[dict], grid_keys: list[str], baseline: str | None = "coupled") -> dict:
    """Every number of the report, computed from the table rows alone."""
    pair_keys = [k for k in grid_keys if k != "formulation.name"]
    baseline_variants = {r.get("variant") for r in rows if baseline and r["formulation"] == baseline}

    def scene(r: dict) -> tuple:  # the same study definition (an --extend-ed folder holds several), grid values
        return (r.get("definition"), *(json.dumps(r.get(k), sort_keys=True, default=str) for k in pair_keys))

    def pair(r: dict) -> tuple:
        """The baseline case a row is compared with: same scene, and same variant where that variant has
        baseline cases, else any variant's ("*": e.g. Table I's decoupled variants against its coupled one)."""
        variant = r.get("variant")
        return (variant if variant in baseline_variants else "*", *scene(r))

    base_objective: dict[tuple, float] = {}
    base_time: dict[tuple, float] = {}
    for r in rows:
        if not (baseline and r["formulation"] == baseline and r.get("success")):
            continue
        for key in (pair(r), ("*", *scene(r))):
            if key not in base_objective:
                base_objective[key] = r["objective"]
                if r.get("final_time_s") is not None:
                    base_time[key] = r["final_time_s"]
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["formulation"], r.get("variant") or "default")].append(r)
    summary = []
    for (formulation, variant), rs in groups.items():
        ok = [r for r in rs if r.get("success")]
        opt = [
            100.0 * (r["objective"] / base_objective[pair(r)] - 1.0)
            for r in ok
            if pair(r) in base_objective and base_objective[pair(r)]
        ]
        opt_t = [
            100.0 * (r["final_time_s"] / base_time[pair(r)] - 1.0)
            for r in ok
            if pair(r) in base_time and r.get("final_time_s")
        ]
        wall = [r.get("wall_time_s") or 0.0 for r in rs]
        ls_share = [100.0 * (r.get("t_ls_s") or 0.0) / w for r, w in zip(rs, wall, strict=True) if w > 0]
        qp_share = [100.0 * (r.get("t_qp_s") or 0.0) / w for r, w in zip(rs, wall, strict=True) if w > 0]
        ls_per = [r["t_ls_s"] / r["n_ls"] for r in rs if r.get("n_ls") and r.get("t_ls_s")]
        qp_per = [r["t_qp_s"] / r["n_qp"] for r in rs if r.get("n_qp") and r.get("t_qp_s")]
        summary.append(
            {
                "formulation": formulation,
                "variant": variant,
                "cases": len(rs),
                "success_rate": len(ok) / len(rs),
                "mean_n_ls": _mean(r.get("n_ls") for r in rs),
                "mean_n_qp": _mean(r.get("n_qp") for r in rs),
                "median_iterations": _median(r.get("iterations") for r in rs),
                "median_wall_per_iter_ms": 1e3 * _median(r.get("wall_per_iter_s") for r in rs),
                "median_wall_ms": 1e3 * _median(r.get("wall_time_s") for r in rs),
                "mean_opt_pct": _mean(opt) if formulation != baseline else (0.0 if opt else math.nan),
                "paired": len(opt),
                # converged cases clear at the samples that cut between them, whether certify failed them or warned
                "inter_sample_collisions": sum(
                    bool(r.get("inter_sample_collision")) and (r["success"] or r["status"] == "inter_sample_collision")
                    for r in rs
                )
                if any("inter_sample_collision" in r for r in rs)
                else None,
                "mean_opt_final_time_pct": _mean(opt_t) if opt_t and formulation != baseline else math.nan,
                "mean_t_ls_ms": 1e3 * _mean(r.get("t_ls_s") for r in rs),
                "mean_t_qp_ms": 1e3 * _mean(r.get("t_qp_s") for r in rs),
                "ls_share_pct": [min(ls_share), max(ls_share)] if ls_share else [math.nan, math.nan],
                "qp_share_pct": [min(qp_share), max(qp_share)] if qp_share else [math.nan, math.nan],
                "ls_per_solve_us": {
                    "mean": 1e6 * _mean(ls_per),
                    "max": 1e6 * max(ls_per) if ls_per else math.nan,
                    "min": 1e6 * min(ls_per) if ls_per else math.nan,
                },
                "qp_per_solve_us": {
                    "mean": 1e6 * _mean(qp_per),
                    "max": 1e6 * max(qp_per) if qp_per else math.nan,
                    "min": 1e6 * min(qp_per) if qp_per else math.nan,
                },
                "statuses": dict(Counter(r.get("status") for r in rs)),
            }
        )
    out: dict = {"baseline": baseline, "groups": summary}
    if OBSTACLES_KEY in grid_keys:
        by_m: dict = defaultdict(lambda: defaultdict(list))
        for r in rows:
            by_m[r[OBSTACLES_KEY]][r["formulation"]].append(r)
        table = []
        for m in sorted(by_m):
            entry = {"obstacles": m}
            for formulation, rs in by_m[m].items():
                entry[formulation] = {
                    "median_wall_ms": 1e3 * _median(r.get("wall_time_s") for r in rs),
                    "median_wall_per_iter_ms": 1e3 * _median(r.get("wall_per_iter_s") for r in rs),
                    "success_rate": sum(bool(r.get("success")) for r in rs) / len(rs),
                    "cases": len(rs),
                }
            if baseline in entry:
                for formulation in by_m[m]:
                    if formulation != baseline:
                        entry[formulation]["wall_ratio_to_baseline"] = (
                            entry[formulation]["median_wall_ms"] / entry[baseline]["median_wall_ms"]
                        )
            table.append(entry)
        out["by_obstacles"] = table
    return out


def make_report(out: str | Path, baseline: str | None = None) -> Path:
    """Write ``report.md``, ``report.json`` and the figures; ``baseline``: the formulation the others are compared with.

    ``None`` compares with ``coupled`` when the study has it, else with nothing;
    a baseline the study does not have is bad input.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(str(out), "is not a folder", accepted="a folder written by `sephyr study STUDY.toml --out`")
    check_study_folder(out)
    if not table_exists(out):
        raise ConfigError(
            str(out), "holds no results.parquet", accepted=f"a folder written by `sephyr study STUDY.toml --out {out}`"
        )
    table = ResultsTable(out / "results.parquet")
    study = read_study_file(out)
    drop_unknown_rows(table, read_case_list(out))
    if table.recovered:
        table.flush()  # the unreadable table, rebuilt from the journal
    rows = table.rows
    env = _read_environment(out / "environment.json")
    grid_keys = list(study.get("grid", {}))
    formulations = sorted({r["formulation"] for r in rows})
    if baseline is None:
        baseline = "coupled" if "coupled" in formulations else None
    elif baseline not in formulations:
        raise ConfigError(
            "--baseline",
            f"no case of this study has formulation {baseline!r}",
            accepted=", ".join(formulations),
            suggestion=closest(baseline, formulations),
        )
    numbers = summarise(rows, grid_keys, baseline)
    figures = _figures(rows, out, numbers, baseline)
    write_text_in_folder(out / "report.json", json.dumps(json_safe(numbers), indent=2, allow_nan=False))  # NaN: "nan"
    report = out / "report.md"
    notes = []
    expected = expected_cases(study)
    if expected is not None and len(rows) < expected:
        notes.append(
            f"**Partial study: {len(rows)} of its {expected} cases.** `sephyr study ... --resume` runs the rest; "
            "the figures below cover the finished cases only."
        )
    crashed = sum(r.get("status") == "crashed" for r in rows)
    if crashed:
        notes.append(f"{crashed} cases crashed their worker; `--resume` runs them again.")
    if table.recovered:
        notes.append("`results.parquet` was unreadable and has been rebuilt from its journal.")
    write_text_in_folder(report, _markdown(study, env, numbers, figures, len(rows), notes))
    return report


def _read_environment(path: Path) -> dict:
    """The machine a study ran on (``environment.json``); an empty record when there is none."""
    if not regular_file_exists(path):
        return {}
    try:
        env = json.loads(read_regular_text(path, MAX_STUDY_FILE_BYTES))
    except (ValueError, RecursionError) as exc:
        raise ConfigError(
            str(path), f"is not JSON: {str(exc)[:80]}", accepted="the machine record sephyr writes"
        ) from None
    if not isinstance(env, dict) or not isinstance(env.get("versions", {}), dict):
        raise ConfigError(str(path), "is not a machine record", accepted="a JSON table as sephyr writes it")
    return env


_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]<>|#!~])")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _md(value) -> str:
    """``value`` as inert Markdown text on one line (names and machine fields come from the folder: never trust
    them to be plain): control characters shown as escapes, Markdown's own characters escaped."""
    text = _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", str(value))
    return _MARKDOWN_SPECIAL.sub(r"\\\1", text)


def expected_cases(study: dict) -> int | None:
    """How many cases the study file defines (grid sizes × variants), or None if it cannot be read."""
    try:
        return load_study(study).n_cases
    except ConfigError:
        return None


def _count_and_share(count: int | None, cases: int) -> str:
    return "–" if count is None else f"{count} ({100 * count / max(cases, 1):.1f} %)"


def _fmt(value, digits=2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def _markdown(study: dict, env: dict, numbers: dict, figures: list[str], n_rows: int, notes: list[str]) -> str:
    settings = study.get("study", {})
    name = _md(settings.get("name", "study") if isinstance(settings, dict) else "study")
    versions = _md(", ".join(f"{k} {v}" for k, v in env.get("versions", {}).items()))
    lines = [f"# Study report: {name}", ""]
    cpu, cores, memory, python = (_md(env.get(k, "?")) for k in ("cpu", "cores", "memory_gib", "python"))
    lines.append(f"{n_rows} cases. Machine: {cpu}, {cores} cores, {memory} GiB, Python {python}.")
    lines.append(f"Versions: {versions}.")
    lines.append("")
    for note in notes:
        lines += [note, ""]
    base = numbers["baseline"]
    lines.append("## Summary (the paper's Table I layout)")
    lines.append("")
    opt = (
        "Opt.: no coupled case in this study to pair with (`sephyr report --baseline` names another formulation). "
        if base is None
        else f"Opt. = objective / objective of the paired {_md(base)} case − 1 (the same study definition and grid "
        "values, and the same variant where it has such a case; both successful). "
    )
    lines.append(
        opt + "#LS and #QP are pair solves per trajectory during the iterations (for a formulation without "
        "updates, its initialisation). "
        "Success = converged and certified by exact distances: clear at the samples, and between them unless "
        "`certify.between_samples = 'warn'`; inter-sample collisions counts the converged cases (and their "
        "share of all cases) that are clear at the samples but penetrate an obstacle between them (refined check, "
        "`certify.refine` sub-steps per interval)."
    )
    lines.append("")
    lines.append(
        "| formulation | variant | cases | success | mean #LS | mean #QP | median #I | median Wall/I (ms) | median "
        "wall (ms) | mean Opt. (%) | inter-sample collisions |"
    )
    lines.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for g in numbers["groups"]:
        lines.append(
            f"| {_md(g['formulation'])} | {_md(g['variant'])} | {g['cases']} | {100 * g['success_rate']:.1f} % | "
            f"{_fmt(g['mean_n_ls'], 1)} | {_fmt(g['mean_n_qp'], 1)} "
            f"| {_fmt(g['median_iterations'], 1)} | {_fmt(g['median_wall_per_iter_ms'])} | "
            f"{_fmt(g['median_wall_ms'], 1)} | {_fmt(g['mean_opt_pct'])} | "
            f"{_count_and_share(g['inter_sample_collisions'], g['cases'])} |"
        )
    lines.append("")
    lines.append("## Hyperplane solves (the paper's Tables II-III layout)")
    lines.append("")
    lines.append(
        "Per case: total LS-SVM / QP-SVM time and its share of the wall time (min–max over cases); per solve: the "
        "case's total over its pair solves (mean, max, min over cases)."
    )
    lines.append("")
    lines.append(
        "| formulation | variant | mean LS total (ms) | LS share (%) | LS per solve mean / max / min (µs) | mean QP "
        "total (ms) | QP share (%) | QP per solve mean / max / min (µs) | mean Opt. in T (%) |"
    )
    lines.append("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for g in numbers["groups"]:
        ls, qp = g["ls_per_solve_us"], g["qp_per_solve_us"]
        lines.append(
            f"| {_md(g['formulation'])} | {_md(g['variant'])} | {_fmt(g['mean_t_ls_ms'], 3)} | "
            f"{_fmt(g['ls_share_pct'][0])}–{_fmt(g['ls_share_pct'][1])} "
            f"| {_spread(ls)} | {_fmt(g['mean_t_qp_ms'], 3)} | "
            f"{_fmt(g['qp_share_pct'][0])}–{_fmt(g['qp_share_pct'][1])} "
            f"| {_spread(qp)} | {_fmt(g['mean_opt_final_time_pct'])} |"
        )
    lines.append("")
    if "by_obstacles" in numbers:
        forms = sorted({f for e in numbers["by_obstacles"] for f in e if f != "obstacles"})
        lines.append("## Wall time against the number of obstacles")
        lines.append("")
        header = "| obstacles | " + " | ".join(
            f"{_md(f)}: median wall (ms) | {_md(f)}: median Wall/I (ms) | {_md(f)}: success" for f in forms
        )
        if base:
            header += " | " + " | ".join(f"{_md(f)}/{_md(base)} median wall" for f in forms if f != base)
        lines.append(header + " |")
        lines.append("|---:|" + "---:|" * (3 * len(forms) + (len(forms) - 1 if base else 0)))
        for e in numbers["by_obstacles"]:
            cells = [_md(e["obstacles"])]
            for f in forms:
                v = e.get(f, {})
                cells += [
                    _fmt(v.get("median_wall_ms"), 1),
                    _fmt(v.get("median_wall_per_iter_ms")),
                    f"{100 * v['success_rate']:.1f} %" if v else "–",
                ]
            if base:
                cells += [_fmt(e.get(f, {}).get("wall_ratio_to_baseline"), 3) for f in forms if f != base]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    for fig in figures:
        lines.append(f"![{fig}]({fig})")
        lines.append("")
    lines.append("## Statuses")
    lines.append("")
    for g in numbers["groups"]:
        lines.append(
            f"- {_md(g['formulation'])} / {_md(g['variant'])}: "
            + ", ".join(f"{_md(k)} {v}" for k, v in sorted(g["statuses"].items(), key=lambda kv: -kv[1]))
        )
    lines.append("")
    return "\n".join(lines)


def _spread(stats: dict) -> str:
    """ "mean / max / min" of a per-solve figure, or the one value when all three agree (a single case)."""
    cells = [_fmt(stats[k], 1) for k in ("mean", "max", "min")]
    return cells[0] if len(set(cells)) == 1 else " / ".join(cells)


def _figures(rows: list[dict], out: Path, numbers: dict, baseline: str | None) -> list[str]:
    if "by_obstacles" not in numbers:
        return []
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda value, _: f"{value:g}")  # "30", not matplotlib's log-axis "3×10¹"
    two_five = FuncFormatter(
        lambda value, _: f"{value:g}" if f"{value:e}"[0] in "25" else ""
    )  # minor ticks: 2s and 5s only
    ms = [e["obstacles"] for e in numbers["by_obstacles"]]
    # one box per formulation and variant: variants are never pooled (a QP backend's cases beside another's)
    groups = sorted({(r["formulation"], r.get("variant") or "default") for r in rows})
    several = len({v for _, v in groups}) > 1
    label_of = {g: f"{g[0]} / {g[1]}" if several else g[0] for g in groups}
    colours = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:olive"]
    width = 0.8 / max(len(groups), 1)

    def member(r: dict, group: tuple) -> bool:
        return (r["formulation"], r.get("variant") or "default") == group

    def boxes(ax, key: str, label: str, scale: float, log: bool) -> None:
        for i, f in enumerate(groups):
            data = [
                [scale * r[key] for r in rows if r[OBSTACLES_KEY] == m and member(r, f) and r.get(key) is not None]
                for m in ms
            ]
            positions = [j + (i - (len(groups) - 1) / 2) * width for j in range(len(ms))]
            bp = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True, showfliers=False)
            for patch in bp["boxes"]:
                patch.set_facecolor(colours[i % len(colours)])
                patch.set_alpha(0.6)
            for x, values in zip(positions, data, strict=True):  # a box of 3 cases is no distribution: say n
                ax.annotate(
                    f"n={len(values)}",
                    (x, 0),
                    xycoords=("data", "axes fraction"),
                    xytext=(0, 2),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=6,
                    color="0.3",
                )
            ax.plot([], [], color=colours[i % len(colours)], linewidth=8, alpha=0.6, label=label_of[f])
        if log:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(plain)
            ax.yaxis.set_minor_formatter(two_five)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)

    def finish(fig, axes, name: str) -> str:
        axes[0].legend()
        axes[-1].set_xticks(range(len(ms)), [str(m) for m in ms])
        axes[-1].set_xlabel("number of obstacles")
        fig.tight_layout()
        write_in_folder(out / name, lambda tmp: fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight"))
        plt.close(fig)
        return name

    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    boxes(axes[0], "wall_time_s", "total wall time (ms)", 1e3, log=True)
    boxes(axes[1], "wall_per_iter_s", "wall time per iteration (ms)", 1e3, log=True)
    names = [finish(fig, axes, WALL_TIME_FIGURE)]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, f in enumerate(groups):
        cases = [[r for r in rows if r[OBSTACLES_KEY] == m and member(r, f)] for m in ms]
        rate = [100 * sum(bool(r.get("success")) for r in c) / len(c) if c else float("nan") for c in cases]
        axes[0].plot(
            range(len(ms)),
            rate,
            "-" + "osd^"[i % 4],
            color=colours[i % len(colours)],
            label=label_of[f],
            markersize=8 - 2 * i,
            alpha=0.8,
        )
    axes[0].set_ylabel("success (%)")
    axes[0].set_ylim(min(90.0, axes[0].get_ylim()[0]), 100.5)
    axes[0].grid(True, axis="y", alpha=0.3)
    boxes(axes[1], "iterations", "solver iterations", 1.0, log=False)
    names.append(finish(fig, axes, SUCCESS_FIGURE))
    return names
