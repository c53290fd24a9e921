"""A study's results folder: the files sephyr keeps in it, its lock, its fingerprint and its case list.

A folder may come from someone else: every file sephyr reads or writes in it
must be a regular file or absent (never a link or a FIFO), and is written
fresh, then renamed into place.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
from pathlib import Path

from ..config import parse_toml, to_toml
from ..errors import ConfigError
from ..files import open_regular, read_regular_text, regular_file_exists, write_text_in_folder
from .definition import Study, flatten_keys
from .provenance import describe_environment
from .table import CASE_ID, ResultsTable

#: the report's figures (a study with a scenario.obstacles grid)
WALL_TIME_FIGURE, SUCCESS_FIGURE = "wall_time_vs_obstacles.png", "success_and_iterations_vs_obstacles.png"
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
    WALL_TIME_FIGURE,
    SUCCESS_FIGURE,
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


CASES_NAME = "study.cases"


def read_case_list(out: Path) -> set[tuple[str, str]]:
    """The (definition, case id) of every case the folder's studies defined (``study.cases``)."""
    path = out / CASES_NAME
    if not regular_file_exists(path):
        raise ConfigError(
            str(path), "is missing", accepted=f"a folder written by `sephyr study ... --out {out}` (it lists the cases)"
        )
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


LOCK_NAME = ".sephyr-study.lock"


@contextlib.contextmanager
def folder_lock(out: Path):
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


def check_same_definition(study: Study, definition: str, out: Path, extend: bool) -> None:
    """A resume continues the study that wrote ``out``; another definition needs ``extend``."""
    stored = out / FINGERPRINT_NAME
    if extend:
        return
    if not regular_file_exists(stored):
        raise ConfigError(
            str(stored),
            "is missing: which study wrote the folder is unknown",
            accepted="--extend, or a new --out folder",
        )
    if read_regular_text(stored, MAX_STUDY_FILE_BYTES).strip() == definition:
        return
    try:
        before = flatten_keys(read_study_file(out))
    except ConfigError:
        before = {}
    now = flatten_keys(json.loads(json.dumps(study.to_dict(), default=str)))
    changed = sorted(k for k in set(before) | set(now) if k != "executor" and before.get(k) != now.get(k))
    shown = ", ".join(changed[:4]) + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
    raise ConfigError(
        "--resume",
        f"{out} holds the results of another definition of the study (changed: {shown or 'the definition'})",
        accepted="the study file that wrote it, --extend to add this definition's cases to the folder "
        "(reports compare only cases of one base config), or a new --out folder",
    )


def write_study_files(study: Study, definition: str, out: Path, known: set[tuple[str, str]]) -> None:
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


def read_results(folder: str | Path):
    """A study's rows (parquet and journal merged, checked) as a ``pyarrow.Table``: ``.to_pandas()`` for
    pandas, ``polars.from_arrow(...)`` for polars. Rows of cases the folder's definitions lack are left out."""
    folder = Path(folder)
    check_study_folder(folder)
    table = ResultsTable(folder / "results.parquet")
    drop_unknown_rows(table, read_case_list(folder))
    return table.to_arrow()
