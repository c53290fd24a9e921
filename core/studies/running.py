"""Running a study: every case not yet in the folder's table, on an executor, each row journaled at once."""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

from ..errors import INPUT_ERRORS, ConfigError, SephyrError
from ..manager import PluginManager, default_manager
from ..progress import Progress
from .definition import Case, Study
from .folder import (
    check_same_definition,
    check_study_folder,
    drop_unknown_rows,
    folder_lock,
    read_case_list,
    write_study_files,
)
from .table import ROW_FIELDS, ResultsTable, table_exists


@lru_cache(maxsize=1)
def _worker_planners():
    """One planner cache per worker process: cases of one structure share a build.

    A cache, not state: a reused planner returns the very result a fresh
    build would (tests/test_planner.py checks it bit for bit).
    """
    from ..planner import PlannerCache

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


def make_executor(
    name: str = "local", options: Mapping | None = None, plugins: PluginManager | None = None, key: str = "executor"
):
    """An executor plugin by name, its options validated like any config section."""
    from ..options import resolve_options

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
    with folder_lock(out):
        has_results = table_exists(table_path)
        if has_results and not (resume or extend):
            raise ConfigError(
                "--out", f"{out} already holds results", accepted="--resume to continue it, or a new --out folder"
            )
        if has_results:
            check_same_definition(study, definition, out, extend)
        if executor is None:
            settings = dict(study.executor or {"name": "local", "workers": workers})
            executor = make_executor(settings.pop("name", "local"), settings, plugins=default_manager())
        cases = {c.case_id: c for c in study.cases(default_manager())}
        known = (read_case_list(out) if has_results else set()) | {(definition, c) for c in cases}
        write_study_files(study, definition, out, known)
        table = ResultsTable(table_path)
        if table.recovered:
            print(
                f"sephyr: note: {table_path} was unreadable; its {len(table)} rows were rebuilt from the journal",
                file=sys.stderr,
            )
        drop_unknown_rows(table, known)
        _run_cases(cases, table, executor, progress, flush_every, definition)
    return table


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


def _row(case: Case, row: dict, definition: str) -> dict:
    out = {"case_id": case.case_id, "definition": definition, "formulation": case.config["formulation"]["name"]}
    out.update({key: case.grid[key] for key in case.grid})
    out["variant"] = case.variant
    for key in ROW_FIELDS:
        out[key] = row.get(key)
    out["error"] = row.get("error")
    return out
