"""The long-format results table of a study (parquet), crash-safe and resumable.

Two files: ``results.parquet``, rewritten every few rows into a temporary file
that is renamed over the old one (a crash mid-write leaves the previous table
intact), and ``results.parquet.journal``, to which every finished row is
appended as one JSON line the moment it arrives. Reading merges both, by case
id, so a killed study loses only the cases that were in flight; a torn last
journal line (killed mid-write) is ignored.
"""

from __future__ import annotations

import json
from pathlib import Path

from .errors import SephyrError
from .files import write_atomically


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
        self.rows: list[dict] = self.read(self.path) if (self.path.exists() or _journal(self.path).exists()) else []
        self._dirty = False

    @staticmethod
    def read(path: str | Path) -> list[dict]:
        """Every row, parquet and journal merged, one per case id."""
        pa = _pyarrow()
        path = Path(path)
        if path.is_dir():
            path = path / "results.parquet"
        rows: list[dict] = []
        if path.exists():
            try:
                rows = pa.parquet.read_table(path).to_pylist()
            except (OSError, pa.ArrowInvalid) as exc:
                raise SephyrError(f"cannot read the results table {path}: {exc}") from None
        journal = _journal(path)
        if journal.exists():
            for line in journal.read_text(encoding="utf-8").splitlines():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue  # the line being written when the process died
        seen: set[str] = set()
        unique = []
        for row in rows:
            if row.get("case_id") not in seen:
                seen.add(row.get("case_id"))
                unique.append(row)
        return unique

    def case_ids(self) -> set[str]:
        return {r["case_id"] for r in self.rows}

    def append(self, row: dict) -> None:
        self.rows.append(row)
        self._dirty = True
        with open(_journal(self.path), "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row, default=str) + "\n")

    def flush(self) -> None:
        """Rewrite the parquet file with every row, then empty the journal."""
        if not self._dirty:
            return
        pa = _pyarrow()
        columns: list[str] = []
        for row in self.rows:
            for key in row:
                if key not in columns:
                    columns.append(key)
        table = pa.table({c: _column(pa, [r.get(c) for r in self.rows]) for c in columns})
        write_atomically(self.path, lambda tmp: pa.parquet.write_table(table, tmp))
        # a crash between the rename and this truncation only leaves duplicates, merged on read
        with open(_journal(self.path), "w", encoding="utf-8"):
            pass
        self._dirty = False

    def __len__(self) -> int:
        return len(self.rows)


def _column(pa, values: list):
    """A typed column; mixed types (a grid of ints and strings) fall back to strings."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
