"""The long-format results table of a study (parquet), crash-safe and resumable.

Two files: ``results.parquet.journal``, to which every finished row is
appended as one JSON line the moment it arrives and which is never
truncated (its first line marks it complete), and ``results.parquet``, the
same rows as a table, rewritten every few rows into a temporary file that
is renamed over the old one (a crash mid-write leaves the previous table
intact). Reading merges both by case id, the last row of a case winning (a
case re-run by ``--resume`` after a crash replaces its ``crashed`` row), so
a killed study loses only the cases that were in flight. A torn last
journal line (killed mid-write) is ignored, and the next row starts on a
line of its own. An unreadable ``results.parquet`` is rebuilt from a
complete journal.

Every row read back is checked against the table's schema (a study folder
may come from elsewhere, or be damaged): a row that is not what sephyr
writes is an error naming the file and line. The parquet file is rewritten
once the rows have grown by a tenth since the last write (and at the end), so
a study of n cases spends time linear in n on it, not quadratic; the journal
holds every row at once either way.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path

from ..errors import ConfigError, SephyrError
from ..files import open_regular, read_regular_text, regular_file_exists, write_in_folder

#: the first line of a journal that holds every row of its table (journals of sephyr before it were emptied)
JOURNAL_HEADER = {"sephyr_journal": 2}


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise SephyrError("studies need pyarrow: pip install pyarrow") from None
    return pyarrow


#: the largest journal or table read back (100 000 cases of about 1 kB each fit many times over)
MAX_TABLE_BYTES = 2**32

CASE_ID = re.compile(r"[0-9a-f]{16}")
_INT64 = 2**63
_MAX_DEPTH = 8  # a grid value may be a list (a start, a size); nothing sephyr writes nests deeper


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
    "first_solver_status",  # before a frozen finish, a swept re-solve or a retry, else None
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


def _journal(path: Path) -> Path:
    return path.with_name(path.name + ".journal")


def _check_value(value, depth: int = 0) -> str | None:
    """Why ``value`` is not something sephyr writes into a row (None when it is)."""
    if value is None or isinstance(value, bool | str):
        return None
    if isinstance(value, int):
        return None if -_INT64 <= value < _INT64 else f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, float):
        return None
    if depth >= _MAX_DEPTH:
        return f"values nested more than {_MAX_DEPTH} deep"
    if isinstance(value, list):
        return next((p for p in (_check_value(v, depth + 1) for v in value) if p), None)
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            return "a table with keys that are not strings"
        return next((p for p in (_check_value(v, depth + 1) for v in value.values()) if p), None)
    return f"a value of type {type(value).__name__}"


def check_row(row, schema: Mapping[str, tuple[type, ...]]) -> str | None:
    """Why ``row`` is not a row sephyr writes (None when it is): a table with a 16-hex ``case_id``, each field of
    ``schema`` of one of its types (a field whose types include ``NoneType`` may be null or absent), and plain
    values elsewhere."""
    if not isinstance(row, dict):
        return f"got {type(row).__name__}, not a table"
    case = row.get("case_id")
    if not (isinstance(case, str) and CASE_ID.fullmatch(case)):
        return f"case_id {case!r:.40} is not a case id (16 hexadecimal digits)"
    for key, types in schema.items():
        if row.get(key) is None and type(None) not in types:
            return f"{key} is missing"
    for key, value in row.items():
        types = schema.get(key)
        if types is not None and (not isinstance(value, types) or (isinstance(value, bool) and bool not in types)):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            return f"{key} = {value!r:.40} is not {names}"
        problem = _check_value(value)
        if problem:
            return f"{key} holds {problem}"
    return None


class ResultsTable:
    def __init__(self, path: str | Path, schema: Mapping[str, tuple[type, ...]] = ROW_SCHEMA):
        self.path = Path(path)
        self.schema = dict(schema)
        # recovered: the parquet file was unreadable and the journal rebuilt it
        rows, self.recovered = _read(self.path, self.schema) if table_exists(self.path) else ([], False)
        self._rows: dict[str, dict] = {r["case_id"]: r for r in rows}
        self._dirty = self.recovered
        self._flushed = 0 if self.recovered else len(self._rows)  # rows in the parquet file at its last write

    @property
    def rows(self) -> list[dict]:
        return list(self._rows.values())

    @staticmethod
    def read(path: str | Path, schema: Mapping[str, tuple[type, ...]] = ROW_SCHEMA) -> list[dict]:
        """Every row, parquet and journal merged, one per case id (the last one written)."""
        path = Path(path)
        return _read(path / "results.parquet" if path.is_dir() else path, dict(schema))[0]

    def case_ids(self) -> set[str]:
        return set(self._rows)

    def drop(self, case_ids) -> None:
        """Forget these rows (they stay in the journal; the next write leaves them out of the parquet file)."""
        for case in case_ids:
            if self._rows.pop(case, None) is not None:
                self._dirty = True

    def append(self, row: dict) -> None:
        """Record ``row`` in memory (replacing an earlier row of its case, in its place) and at once in the journal."""
        self._rows[row["case_id"]] = row
        self._dirty = True
        journal = _journal(self.path)
        fd = open_regular(journal, os.O_RDWR | os.O_APPEND | os.O_CREAT)
        try:
            with os.fdopen(fd, "a+b") as fh:  # appends always go to the end; reading is allowed
                if fh.seek(0, os.SEEK_END) == 0:
                    fh.write((json.dumps(JOURNAL_HEADER) + "\n").encode())
                else:
                    fh.seek(-1, os.SEEK_END)
                    if fh.read(1) != b"\n":  # a torn line: start this row on a line of its own
                        fh.write(b"\n")
                fh.write((json.dumps(row, default=str) + "\n").encode())
        except OSError as exc:  # a full disk: name the journal (the rows before this one are intact)
            if exc.errno is not None and exc.filename is None:
                exc.filename = str(journal)
            raise

    def due(self, every: int) -> bool:
        """Whether the parquet file is due for a rewrite: ``every`` rows, or a tenth of the table, since the last."""
        return len(self._rows) - self._flushed >= max(every, self._flushed // 10)

    def flush(self) -> None:
        """Rewrite the parquet file with every row (the journal keeps them too)."""
        if not self._dirty:
            return
        pa = _pyarrow()
        table = self.to_arrow()
        write_in_folder(self.path, lambda tmp: pa.parquet.write_table(table, tmp))
        self._dirty = False
        self._flushed = len(self._rows)

    def to_arrow(self):
        """The rows as a ``pyarrow.Table`` (a column per key, in order of appearance)."""
        pa = _pyarrow()
        rows = self.rows
        columns = list(dict.fromkeys(key for row in rows for key in row))
        return pa.table({c: _column(pa, [r.get(c) for r in rows]) for c in columns})

    def __len__(self) -> int:
        return len(self._rows)


def table_exists(path: str | Path) -> bool:
    """Whether a results table (its parquet file or its journal) is at ``path`` (a folder: its results.parquet).

    Either file being anything but a regular file (a link, a FIFO, a folder) is refused."""
    path = Path(path)
    path = path / "results.parquet" if path.is_dir() and not path.is_symlink() else path
    return regular_file_exists(path) | regular_file_exists(_journal(path))


def _read(path: Path, schema: dict) -> tuple[list[dict], bool]:
    """(rows, whether an unreadable parquet file was rebuilt from the journal)."""
    pa = _pyarrow()
    journal_rows, complete = _journal_rows(_journal(path), schema)
    rows: list[dict] = []
    recovered = False
    if regular_file_exists(path):
        try:
            with os.fdopen(open_regular(path), "rb") as fh:
                data = fh.read()
            # from memory, by ParquetFile on this thread: read_table (the dataset reader, its thread pools) over a
            # Python file or a buffer aborted the interpreter at exit ("terminate called without an active
            # exception") in 3 to 12 runs of 20, and in 2 of 60 even with use_threads=False; this, 0 of 60
            rows = pa.parquet.ParquetFile(pa.BufferReader(data)).read(use_threads=False).to_pylist()
        except (OSError, pa.ArrowInvalid) as exc:
            if not complete:
                raise SephyrError(
                    f"cannot read the results table {path}: {exc}; its journal has no header line saying it holds "
                    "every row, so the table cannot be rebuilt from it"
                ) from None
            rows, recovered = [], True
        for number, row in enumerate(rows, 1):
            problem = check_row(row, schema)
            if problem:
                raise ConfigError(
                    f"{path} (row {number})",
                    problem,
                    accepted="rows as sephyr writes them (a damaged or foreign table)",
                )
    merged: dict[str, dict] = {}
    for row in rows + journal_rows:  # the journal is newer than the table: its rows win, in the first one's place
        merged[row["case_id"]] = row
    return list(merged.values()), recovered


def _journal_rows(journal: Path, schema: dict) -> tuple[list[dict], bool]:
    """The journal's rows and whether it is complete (its header line says it holds every row)."""
    if not regular_file_exists(journal):
        return [], False
    rows, complete = [], False
    for number, line in enumerate(read_regular_text(journal, MAX_TABLE_BYTES).splitlines()):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # the line being written when the process died
        except (ValueError, RecursionError) as exc:  # a 5 000-digit integer, nesting deeper than Python's stack
            row, problem = None, f"cannot be read: {type(exc).__name__}: {str(exc)[:80]}"
        else:
            if number == 0 and row == JOURNAL_HEADER:
                complete = True
                continue
            problem = check_row(row, schema)
        if problem:
            raise ConfigError(
                f"{journal} (line {number + 1})",
                problem,
                accepted="one JSON row per line as sephyr writes them (a damaged or foreign journal)",
            )
        rows.append(row)
    return rows, complete


def _column(pa, values: list):
    """A typed column; mixed types (a grid of ints and strings) fall back to strings."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
