"""Comparative studies: a base config × a grid of overrides × named variants.

A study is a long-format table keyed by case: one row per solve, written as
cases finish (so an interrupted study loses only the cases in flight) and
resumable by case id, the stable hash of the case's resolved config.
"""

from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from .config import load_config, parse_toml, set_dotted, to_toml
from .environment import describe_environment
from .errors import INPUT_ERRORS, ConfigError, SephyrError, reject_unknown
from .files import open_regular, read_regular_text, regular_file_exists, write_text_in_folder
from .manager import PluginManager, default_manager
from .results import CASE_ID, ResultsTable, table_exists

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
    "proven_clearance",
    "between_samples",
    "solver_status",
    "final_time_s",
    "first_solver_status",  # before a frozen finish, else None
)

_NULL = type(None)
ROW_SCHEMA: dict[str, tuple[type, ...]] = {
    **{k: (int, float, _NULL) for k in ROW_FIELDS},
    **{k: (str, _NULL) for k in ("definition", "variant", "error", "status", "between_samples")},
    **{k: (str, _NULL) for k in ("solver_status", "first_solver_status")},
    **{k: (bool, _NULL) for k in ("success", "inter_sample_collision")},
    "case_id": (str,),
    "formulation": (str,),
}
"""The types of every field of a study's row (``NoneType``: may be null): rows read back are checked against them."""

STUDY_FILES = (
    "results.parquet",
    "results.parquet.journal",
    "study.toml",
    "study.fingerprint",
    "study.cases",
    "environment.json",
    ".sephyr-study.lock",
    "report.md",
    "report.json",
    "wall_time_vs_obstacles.png",
    "success_and_iterations_vs_obstacles.png",
)
"""Every file sephyr reads or writes in a study folder; each must be a regular file or absent."""

#: the largest study.toml, study.fingerprint or environment.json read back from a study folder
MAX_STUDY_FILE_BYTES = 4_000_000
#: the largest study.cases (34 bytes a case: 100 000 cases of up to 19 definitions)
MAX_CASES_FILE_BYTES = 64_000_000


def check_study_folder(out: Path) -> None:
    """Refuse a study folder where one of sephyr's files is a link, a FIFO, a folder or a device."""
    for name in STUDY_FILES:
        regular_file_exists(out / name)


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

    @property
    def n_cases(self) -> int:
        """How many cases the study defines: grid sizes × variants."""
        return math.prod(len(v) for v in self.grid.values()) * max(1, len(self.variants))

    def fingerprint(self) -> str:
        """Hash of what decides the cases (name, base, grid, variants; not where or how they run)."""
        definition = {k: v for k, v in self.to_dict().items() if k != "executor"}
        return hashlib.sha256(json.dumps(definition, sort_keys=True, default=str).encode()).hexdigest()[:16]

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


MAX_CASES = 100_000
"""Most cases one study may define: each is validated before the first runs (about 1.3 ms a case), and a
larger grid is more often a typo (a range of 10⁸ seeds) than a plan; split a larger one into several studies."""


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
        if len(r) == 3 and r[2] == 0:
            raise ConfigError(f"grid.{key}.range", f"{r!r} has step 0", accepted="a step other than 0")
        span = range(*r)
        if not span:
            raise ConfigError(f"grid.{key}.range", f"{r!r} is empty", accepted="start < stop")
        if len(span) > MAX_CASES:  # counted before any list is made of it
            raise ConfigError(
                f"grid.{key}.range", f"{r!r} has {len(span):,} values", accepted=f"at most {MAX_CASES:,} cases a study"
            )
        return list(span)
    return [spec]


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """Nested tables to dotted keys: a variant's tables merge into the base config.

    An empty table is kept as a value: it *replaces* the base's table there
    (``"solver.options" = {}`` when a variant switches solvers).
    """
    out = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and value:
            out.update(_flatten(value, full))
        else:
            out[full] = value
    return out


STUDY_KEYS = ("name", "description")
"""The keys of a study file's [study] table."""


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
    reject_unknown(raw, ("base", "grid", "variants", "study", "executor"), problem="unknown study key")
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
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(
                "base", f"cannot read {base_path}: {exc}", accepted="a UTF-8 config file, relative to the study file"
            ) from None
    if not isinstance(base, dict):
        raise ConfigError(
            "base", f"got {base!r}", accepted="a config path (relative to the study file) or an inline table"
        )
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise ConfigError("grid", f"got {grid_raw!r}", accepted="a table of dotted keys")
    grid = {key: _grid_values(key, spec) for key, spec in grid_raw.items()}
    variants_raw = raw.get("variants", [])
    if not isinstance(variants_raw, list):
        raise ConfigError("variants", f"got {variants_raw!r}", accepted="[[variants]] tables, each with a name")
    variants = []
    for i, entry in enumerate(variants_raw):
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
    settings = raw.get("study", {})
    if not isinstance(settings, dict):
        raise ConfigError("study", f"got {settings!r}", accepted="a table: name = '...', description = '...'")
    reject_unknown(settings, STUDY_KEYS, "study.")
    settings = dict(settings)
    name = settings.pop("name", Path(where).stem if where else "study")
    study = Study(str(name), base, grid, variants, where, settings, dict(executor) if executor else None)
    if study.n_cases > MAX_CASES:
        raise ConfigError("grid", f"defines {study.n_cases:,} cases", accepted=f"at most {MAX_CASES:,} cases a study")
    return study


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
    """A one-line progress report with rate and ETA on stderr (a line every ``every`` seconds, when not a terminal)."""

    def __init__(self, total: int, done: int = 0, stream=None, enabled: bool = True, every: float = 10.0):
        self.total, self.done, self.start = total, done, time.perf_counter()
        self.first = done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.every = every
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
        if not self.tty and decile == self._last_decile and now - self._last < self.every and self.done < self.total:
            return  # a log file: a line a tenth of the way, and at least one every `every` seconds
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
    extend: bool = False,
    progress: bool = True,
    flush_every: int = 20,
) -> ResultsTable:
    """Run every case not yet in ``out/results.parquet``; return the table.

    ``executor`` (an :class:`~sephyr.interfaces.Executor`) defaults to the
    study file's ``[executor]`` section, else ``local`` with ``workers``.
    One study writes a folder at a time (a lock names the holder); a resume
    must be of the same study definition unless ``extend`` adds the cases of
    a changed one; cases that crashed are run again.
    """
    out = Path(out)
    table_path = out / "results.parquet"
    if flush_every < 1:
        raise ConfigError("--flush-every", f"got {flush_every}", accepted="an integer >= 1")
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out} is a file", accepted="a folder (new, or one a study wrote)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            "--out", f"cannot create {out}: {exc.strerror or exc}", accepted="a writable folder"
        ) from None
    check_study_folder(out)
    definition = study.fingerprint()
    with _folder_lock(out):
        has_results = table_exists(table_path)
        if has_results and not (resume or extend):
            raise ConfigError(
                "--out", f"{out} already holds results", accepted="--resume to continue it, or a new --out folder"
            )
        if has_results:
            _check_same_definition(study, definition, out, extend)
        if executor is None:
            settings = dict(study.executor or {"name": "local", "workers": workers})
            executor = make_executor(settings.pop("name", "local"), settings, plugins=default_manager())
        cases = {c.case_id: c for c in study.cases(default_manager())}
        known = (read_case_list(out) if has_results else set()) | {(definition, c) for c in cases}
        _write_study_files(study, definition, out, known)
        table = ResultsTable(table_path, schema=ROW_SCHEMA)
        if table.recovered:
            print(
                f"sephyr: note: {table_path} was unreadable; its {len(table)} rows were rebuilt from the journal",
                file=sys.stderr,
            )
        drop_unknown_rows(table, known)
        _run_cases(cases, table, executor, progress, flush_every, definition)
    return table


CASES_NAME = "study.cases"


def read_case_list(out: Path) -> set[tuple[str, str]]:
    """The (definition, case id) of every case the folder's studies defined (``study.cases``)."""
    path = out / CASES_NAME
    if not regular_file_exists(path):
        return set()
    known = set()
    for number, line in enumerate(read_regular_text(path, MAX_CASES_FILE_BYTES).splitlines(), 1):
        parts = line.split()
        if len(parts) != 2 or not all(CASE_ID.fullmatch(p) for p in parts):
            raise ConfigError(
                f"{path} (line {number})",
                f"got {line[:60]!r}",
                accepted="'<definition> <case id>' (16 hexadecimal digits each) on every line, as sephyr writes it",
            )
        known.add((parts[0], parts[1]))
    return known


def drop_unknown_rows(table: ResultsTable, known: set[tuple[str, str]]) -> int:
    """Leave out (and say so on stderr) the rows of cases no definition of the folder has: foreign or forged rows."""
    unknown = [r for r in table.rows if (r.get("definition"), r["case_id"]) not in known]
    if unknown:
        print(
            f"sephyr: note: {len(unknown)} rows of {table.path} (with its journal) are of cases that this folder's "
            f"study definitions do not have (the first: case_id {unknown[0]['case_id']}); they are ignored",
            file=sys.stderr,
        )
        table.drop(r["case_id"] for r in unknown)
    return len(unknown)


def _run_cases(cases: dict, table: ResultsTable, executor, progress: bool, flush_every: int, definition: str) -> None:
    done = {r["case_id"] for r in table.rows if r.get("status") != "crashed"}  # a crashed case runs again
    todo = [c for c in cases.values() if c.case_id not in done]
    bar = Progress(len(cases), len(cases) - len(todo), enabled=progress)

    def record(key: str, row: dict) -> None:
        if key in done:  # an executor that re-ran a case (lost worker) must not add a second row
            return
        done.add(key)
        table.append(_row(cases[key], row, definition))
        if table.due(flush_every):
            table.flush()
        bar.update()

    try:
        executor.run(run_case, [(c.case_id, c.config) for c in todo], record)
    finally:
        table.flush()


LOCK_NAME = ".sephyr-study.lock"


@contextlib.contextmanager
def _folder_lock(out: Path):
    """Hold the study folder's lock for the whole run: a second study into it is refused, naming the first."""
    path = out / LOCK_NAME
    try:
        fh = os.fdopen(open_regular(path, os.O_RDWR | os.O_CREAT), "r+", encoding="utf-8")
    except OSError as exc:
        raise ConfigError(
            "--out", f"cannot write in {out}: {exc.strerror or exc}", accepted="a writable folder"
        ) from None
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            raise ConfigError(
                "--out",
                f"{out} is being written by another sephyr study (pid {holder})",
                accepted="wait for it to finish, or another --out folder",
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        try:
            yield
        finally:
            fh.seek(0)
            fh.truncate()  # released: no stale pid for the next reader


FINGERPRINT_NAME = "study.fingerprint"


def _check_same_definition(study: Study, definition: str, out: Path, extend: bool) -> None:
    """A resume continues the study that wrote ``out``; another definition needs ``extend``."""
    stored = out / FINGERPRINT_NAME
    if not regular_file_exists(stored) or extend:  # a folder of an older sephyr has no fingerprint
        return
    if read_regular_text(stored, MAX_STUDY_FILE_BYTES).strip() == definition:
        return
    try:
        before = _flatten(read_study_file(out))
    except ConfigError:
        before = {}
    now = _flatten(json.loads(json.dumps(study.to_dict(), default=str)))
    changed = sorted(k for k in set(before) | set(now) if k != "executor" and before.get(k) != now.get(k))
    shown = ", ".join(changed[:4]) + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
    raise ConfigError(
        "--resume",
        f"{out} holds the results of another definition of the study (changed: {shown or 'the definition'})",
        accepted="the study file that wrote it, --extend to add this definition's cases to the folder "
        "(reports compare only cases of one base config), or a new --out folder",
    )


def _row(case: Case, row: dict, definition: str) -> dict:
    out = {"case_id": case.case_id, "definition": definition, "formulation": case.config["formulation"]["name"]}
    out.update({key: case.grid[key] for key in case.grid})
    out["variant"] = case.variant
    for key in ROW_FIELDS:
        out[key] = row.get(key)
    out["error"] = row.get("error")
    return out


def _write_study_files(study: Study, definition: str, out: Path, known: set[tuple[str, str]]) -> None:
    write_text_in_folder(out / "study.toml", to_toml(study.to_dict()))
    write_text_in_folder(out / FINGERPRINT_NAME, definition + "\n")
    write_text_in_folder(out / CASES_NAME, "".join(f"{d} {c}\n" for d, c in sorted(known)))
    write_text_in_folder(out / "environment.json", json.dumps(describe_environment(), indent=2))


def read_study_file(out: str | Path) -> dict:
    """The folder's ``study.toml`` (the definition its last run wrote); damaged, it is an error naming its line."""
    path = Path(out) / "study.toml"
    if not regular_file_exists(path):
        raise ConfigError(str(path), "is missing", accepted=f"a folder written by `sephyr study ... --out {out}`")
    return parse_toml(read_regular_text(path, MAX_STUDY_FILE_BYTES), str(path))
