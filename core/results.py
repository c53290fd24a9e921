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
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import SephyrError
from .files import write_atomically

#: the first line of a journal that holds every row of its table (journals of sephyr before it were emptied)
JOURNAL_HEADER = {"sephyr_journal": 2}


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise SephyrError("studies need pyarrow: pip install pyarrow") from None
    return pyarrow


def _journal(path: Path) -> Path:
    return path.with_name(path.name + ".journal")


class ResultsTable:
    def __init__(self, path: str | Path, grid_keys: list[str] | None = None):
        self.path = Path(path)
        self.grid_keys = list(grid_keys or [])
        # recovered: the parquet file was unreadable and the journal rebuilt it
        rows, self.recovered = _read(self.path) if table_exists(self.path) else ([], False)
        self._rows: dict[str, dict] = {r["case_id"]: r for r in rows}
        self._dirty = self.recovered

    @property
    def rows(self) -> list[dict]:
        return list(self._rows.values())

    @staticmethod
    def read(path: str | Path) -> list[dict]:
        """Every row, parquet and journal merged, one per case id (the last one written)."""
        path = Path(path)
        return _read(path / "results.parquet" if path.is_dir() else path)[0]

    def case_ids(self) -> set[str]:
        return set(self._rows)

    def append(self, row: dict) -> None:
        """Record ``row`` in memory (replacing an earlier row of its case, in its place) and at once in the journal."""
        self._rows[row["case_id"]] = row
        self._dirty = True
        with open(_journal(self.path), "a+b") as fh:  # appends always go to the end; reading is allowed
            if fh.seek(0, os.SEEK_END) == 0:
                fh.write((json.dumps(JOURNAL_HEADER) + "\n").encode())
            else:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":  # a torn line: start this row on a line of its own
                    fh.write(b"\n")
            fh.write((json.dumps(row, default=str) + "\n").encode())

    def flush(self) -> None:
        """Rewrite the parquet file with every row (the journal keeps them too)."""
        if not self._dirty:
            return
        pa = _pyarrow()
        rows = self.rows
        columns: list[str] = []
        for row in rows:
            for key in row:
                if key not in columns:
                    columns.append(key)
        table = pa.table({c: _column(pa, [r.get(c) for r in rows]) for c in columns})
        write_atomically(self.path, lambda tmp: pa.parquet.write_table(table, tmp))
        self._dirty = False

    def __len__(self) -> int:
        return len(self._rows)


def table_exists(path: str | Path) -> bool:
    """Whether a results table (its parquet file or its journal) is at ``path`` (a folder: its results.parquet)."""
    path = Path(path)
    path = path / "results.parquet" if path.is_dir() else path
    return path.exists() or _journal(path).exists()


def _read(path: Path) -> tuple[list[dict], bool]:
    """(rows, whether an unreadable parquet file was rebuilt from the journal)."""
    pa = _pyarrow()
    journal_rows, complete = _journal_rows(_journal(path))
    rows: list[dict] = []
    recovered = False
    if path.exists():
        try:
            rows = pa.parquet.read_table(path).to_pylist()
        except (OSError, pa.ArrowInvalid) as exc:
            if not complete:
                raise SephyrError(
                    f"cannot read the results table {path}: {exc}; its journal does not hold every row "
                    "(written by an older sephyr), so it cannot be rebuilt"
                ) from None
            recovered = True
    merged: dict[str, dict] = {}
    for row in rows + journal_rows:  # the journal is newer than the table: its rows win, in the first one's place
        merged[row.get("case_id")] = row
    return list(merged.values()), recovered


def _journal_rows(journal: Path) -> tuple[list[dict], bool]:
    """The journal's rows and whether it is complete (its header line says it holds every row)."""
    if not journal.exists():
        return [], False
    rows, complete = [], False
    for number, line in enumerate(journal.read_text(encoding="utf-8", errors="replace").splitlines()):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # the line being written when the process died
        if number == 0 and row == JOURNAL_HEADER:
            complete = True
        elif isinstance(row, dict) and "case_id" in row:
            rows.append(row)
    return rows, complete


def _column(pa, values: list):
    """A typed column; mixed types (a grid of ints and strings) fall back to strings."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
