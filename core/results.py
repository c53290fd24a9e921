"""The long-format results table of a study (parquet), crash-safe and resumable.

The table is rewritten whole at every flush into a temporary file that is then
renamed over ``results.parquet``: a crash mid-write leaves the previous file
intact, so an interrupted study loses at most the rows since the last flush.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import SephyrError


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise SephyrError("studies need pyarrow: pip install pyarrow") from None
    return pyarrow


class ResultsTable:
    def __init__(self, path: str | Path, grid_keys: list[str] | None = None):
        self.path = Path(path)
        self.grid_keys = list(grid_keys or [])
        self.rows: list[dict] = self.read(self.path) if self.path.exists() else []
        self._dirty = False

    @staticmethod
    def read(path: str | Path) -> list[dict]:
        pa = _pyarrow()
        path = Path(path)
        if path.is_dir():
            path = path / "results.parquet"
        try:
            return pa.parquet.read_table(path).to_pylist()
        except (OSError, pa.ArrowInvalid) as exc:
            raise SephyrError(f"cannot read the results table {path}: {exc}") from None

    def case_ids(self) -> set[str]:
        return {r["case_id"] for r in self.rows}

    def append(self, row: dict) -> None:
        self.rows.append(row)
        self._dirty = True

    def flush(self) -> None:
        if not self._dirty:
            return
        pa = _pyarrow()
        columns: list[str] = []
        for row in self.rows:
            for key in row:
                if key not in columns:
                    columns.append(key)
        data = {c: [r.get(c) for r in self.rows] for c in columns}
        table = pa.table({c: _column(pa, values) for c, values in data.items()})
        tmp = self.path.with_name(self.path.name + ".tmp")
        pa.parquet.write_table(table, tmp)
        os.replace(tmp, self.path)
        self._dirty = False

    def __len__(self) -> int:
        return len(self.rows)


def _column(pa, values: list):
    """A typed column; mixed types (a grid of ints and strings) fall back to strings."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
