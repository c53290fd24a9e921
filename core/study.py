"""Comparative studies: a base config × a grid of overrides × named variants.

A study is a long-format table keyed by case: one row per solve, written as
cases finish (so an interrupted study loses only the cases in flight) and
resumable by case id, the stable hash of the case's resolved config.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import sys
import time
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from .config import load_config, parse_toml, set_dotted, to_toml
from .environment import describe_environment
from .errors import INPUT_ERRORS, ConfigError, SephyrError, closest
from .files import write_text_atomically
from .manager import PluginManager, default_manager
from .results import ResultsTable

ROW_FIELDS = (
    "success",
    "status",
    "iterations",
    "wall_time_s",
    "wall_per_iter_s",
    "build_time_s",
    "objective",
    "n_ls",
    "n_qp",
    "t_ls_s",
    "t_qp_s",
    "n_qp_fallback",
    "min_clearance",
    "min_clearance_continuous",
    "inter_sample_collision",
    "solver_status",
    "final_time_s",
)


@dataclass
class Case:
    case_id: str
    config: dict  # fully resolved
    grid: dict  # grid key -> value of this case
    variant: str


@dataclass
class Study:
    name: str
    base: dict  # raw base config (before validation)
    grid: dict[str, list]  # dotted key -> values, in file order
    variants: list[tuple[str, dict]]  # (name, {dotted key: value})
    source: str | None = None
    settings: dict = field(default_factory=dict)
    executor: dict | None = None  # the [executor] table: name and options

    def cases(self, plugins: PluginManager | None = None) -> Iterator[Case]:
        """Every combination of grid values × variants, validated, in a stable order."""
        plugins = plugins or default_manager()
        keys = list(self.grid)
        for values in itertools.product(*(self.grid[k] for k in keys)):
            for variant, overrides in self.variants or [("default", {})]:
                raw = copy.deepcopy(self.base)
                point = dict(zip(keys, values, strict=True))
                for key, value in {**point, **overrides}.items():
                    set_dotted(raw, key.split("."), value, origin="the study key " + repr(key))
                try:
                    config = load_config(raw, plugins=plugins).to_dict()
                except ConfigError as exc:
                    where = ", ".join(f"{k}={v!r}" for k, v in point.items())
                    raise ConfigError(
                        exc.key, f"{exc.problem} (study case {where}, variant {variant!r})", accepted=exc.accepted
                    ) from None
                yield Case(case_id(config), config, point, variant)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"study": {"name": self.name, **self.settings}, "base": self.base, "grid": self.grid}
        if self.variants:
            out["variants"] = [{"name": n, **o} for n, o in self.variants]
        if self.executor:
            out["executor"] = self.executor
        return out


def case_id(config: Mapping) -> str:
    """Stable hash of a resolved config (sorted-key JSON)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _grid_values(key: str, spec: Any) -> list:
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(
                f"grid.{key}", "empty list", accepted="a non-empty list of values or {range = [start, stop]}"
            )
        return spec
    if isinstance(spec, dict) and set(spec) == {"range"}:
        r = spec["range"]
        if not (
            isinstance(r, list) and len(r) in (2, 3) and all(isinstance(v, int) and not isinstance(v, bool) for v in r)
        ):
            raise ConfigError(
                f"grid.{key}.range",
                f"got {r!r}",
                accepted="[start, stop] or [start, stop, step] integers (stop excluded)",
            )
        values = list(range(*r))
        if not values:
            raise ConfigError(f"grid.{key}.range", f"{r!r} is empty", accepted="start < stop")
        return values
    return [spec]


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """Nested tables to dotted keys: a variant's tables merge into the base config."""
    out = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(_flatten(value, full))
        else:
            out[full] = value
    return out


def load_study(source: str | Path | Mapping) -> Study:
    """Read a study file: ``base`` (path or inline table), ``[grid]``, ``[[variants]]``, ``[study]``."""
    if isinstance(source, Mapping):
        raw, where, folder = dict(source), None, Path.cwd()
    else:
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(path), f"cannot read: {exc.strerror or exc}", accepted="a study TOML file") from None
        raw, where, folder = parse_toml(text, str(path)), str(path), path.parent
    unknown = sorted(set(raw) - {"base", "grid", "variants", "study", "executor"})
    if unknown:
        keys = ("base", "grid", "variants", "study", "executor")
        raise ConfigError(
            unknown[0], "unknown study key", accepted=", ".join(keys), suggestion=closest(unknown[0], keys)
        )
    executor = raw.get("executor")
    if executor is not None and not isinstance(executor, dict):
        raise ConfigError(
            "executor", f"got {executor!r}", accepted="a table: name = 'local' | 'dask' | ..., and its options"
        )
    base = raw.get("base")
    if isinstance(base, str):
        base_path = (folder / base).resolve()
        try:
            base = parse_toml(base_path.read_text(encoding="utf-8"), str(base_path))
        except OSError:
            raise ConfigError(
                "base", f"cannot read {base_path}", accepted="a config path relative to the study file"
            ) from None
    if not isinstance(base, dict):
        raise ConfigError(
            "base", f"got {base!r}", accepted="a config path (relative to the study file) or an inline table"
        )
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise ConfigError("grid", f"got {grid_raw!r}", accepted="a table of dotted keys")
    grid = {key: _grid_values(key, spec) for key, spec in grid_raw.items()}
    variants = []
    for i, entry in enumerate(raw.get("variants", [])):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ConfigError(f"variants[{i}].name", "missing", accepted="every variant has a name")
        overrides = _flatten({k: v for k, v in entry.items() if k != "name"})
        clash = sorted(set(overrides) & set(grid))
        if clash:
            raise ConfigError(
                f"variants[{i}].{clash[0]}", "is also a grid key", accepted="a variant sets keys the grid does not vary"
            )
        variants.append((entry["name"], overrides))
    names = [n for n, _ in variants]
    if len(set(names)) != len(names):
        raise ConfigError("variants", f"duplicate names in {names}", accepted="unique variant names")
    settings = dict(raw.get("study", {}))
    name = settings.pop("name", Path(where).stem if where else "study")
    return Study(str(name), base, grid, variants, where, settings, dict(executor) if executor else None)


# -- running -----------------------------------------------------------------------
@lru_cache(maxsize=1)
def _worker_planners():
    """One planner cache per worker process: cases of one structure share a build.

    A cache, not state: a reused planner returns the very result a fresh
    build would (tests/test_planner.py checks it bit for bit).
    """
    from .planner import PlannerCache

    return PlannerCache(default_manager())


def run_case(config: dict) -> dict:
    """Solve one case in the current process; every outcome becomes a row."""
    started = time.perf_counter()
    try:
        result = _worker_planners().solve(config)
    except (SephyrError, *INPUT_ERRORS) as exc:
        return {
            "success": False,
            "status": "invalid_input",
            "error": str(exc),
            "wall_time_s": time.perf_counter() - started,
        }
    except Exception as exc:  # a bug in a plugin must not end a study of thousands of cases
        return {
            "success": False,
            "status": "error",
            "error": f"{type(exc).__name__}: {exc}",
            "wall_time_s": time.perf_counter() - started,
        }
    row = {k: getattr(result, k) for k in ROW_FIELDS}
    row["error"] = result.reason or None
    return row


class Progress:
    """A one-line progress report with rate and ETA on stderr."""

    def __init__(self, total: int, done: int = 0, stream=None, enabled: bool = True):
        self.total, self.done, self.start = total, done, time.perf_counter()
        self.first = done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self._last_decile = -1

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        decile = int(10 * self.done / max(self.total, 1))
        if self.tty and now - self._last < 0.25 and self.done < self.total:
            return
        if not self.tty and decile == self._last_decile and self.done < self.total:
            return
        self._last, self._last_decile = now, decile
        rate = (self.done - self.first) / max(now - self.start, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = f"{int(left // 60)}m{int(left % 60):02d}s" if left != float("inf") else "?"
        line = (
            f"[{self.done:>{len(str(self.total))}}/{self.total}] {100 * self.done / max(self.total, 1):5.1f}%  "
            f"{rate:6.2f} cases/s  ETA {eta}"
        )
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def make_executor(
    name: str = "local", options: Mapping | None = None, plugins: PluginManager | None = None, key: str = "executor"
):
    """An executor plugin by name, its options validated like any config section."""
    from .options import resolve_options

    plugins = plugins or default_manager()
    cls = plugins.get("executor", name, key=f"{key}.name")
    return cls(**resolve_options(cls.options, dict(options or {}), key))


def run_study(
    study: Study,
    out: str | Path,
    *,
    executor=None,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
    flush_every: int = 20,
) -> ResultsTable:
    """Run every case not yet in ``out/results.parquet``; return the table.

    ``executor`` (an :class:`~sephyr.interfaces.Executor`) defaults to the
    study file's ``[executor]`` section, else ``local`` with ``workers``.
    """
    out = Path(out)
    table_path = out / "results.parquet"
    if (table_path.exists() or table_path.with_name("results.parquet.journal").exists()) and not resume:
        raise ConfigError(
            "--out", f"{out} already holds results", accepted="--resume to continue it, or a new --out folder"
        )
    if flush_every < 1:
        raise ConfigError("--flush-every", f"got {flush_every}", accepted="an integer >= 1")
    if executor is None:
        settings = dict(study.executor or {"name": "local", "workers": workers})
        executor = make_executor(settings.pop("name", "local"), settings, plugins=default_manager())
    out.mkdir(parents=True, exist_ok=True)
    _write_study_files(study, out)
    cases = {c.case_id: c for c in study.cases(default_manager())}
    table = ResultsTable(table_path, grid_keys=list(study.grid))
    done = table.case_ids()
    todo = [c for c in cases.values() if c.case_id not in done]
    bar = Progress(len(cases), len(cases) - len(todo), enabled=progress)
    rows_since_flush = 0

    def record(key: str, row: dict) -> None:
        nonlocal rows_since_flush
        if key in done:  # an executor that re-ran a case (lost worker) must not add a second row
            return
        done.add(key)
        table.append(_row(cases[key], row))
        rows_since_flush += 1
        if rows_since_flush >= flush_every:
            table.flush()
            rows_since_flush = 0
        bar.update()

    try:
        executor.run(run_case, [(c.case_id, c.config) for c in todo], record)
    finally:
        table.flush()
    return table


def _row(case: Case, row: dict) -> dict:
    out = {"case_id": case.case_id, "formulation": case.config["formulation"]["name"]}
    out.update({key: case.grid[key] for key in case.grid})
    out["variant"] = case.variant
    for key in ROW_FIELDS:
        out[key] = row.get(key)
    out["error"] = row.get("error")
    return out


def _write_study_files(study: Study, out: Path) -> None:
    write_text_atomically(out / "study.toml", to_toml(study.to_dict()))
    write_text_atomically(out / "environment.json", json.dumps(describe_environment(), indent=2))


def read_study_file(out: str | Path) -> dict:
    return tomllib.loads((Path(out) / "study.toml").read_text(encoding="utf-8"))
