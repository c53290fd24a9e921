"""Atomic writes: the whole file or the old one, the umask's mode, no temporary file left behind."""

from __future__ import annotations

import os

import pytest
from sephyr.files import write_atomically, write_text_atomically


def test_a_written_file_takes_the_umask_mode_and_leaves_nothing_beside_it(tmp_path):
    old = os.umask(0o027)
    try:
        write_text_atomically(tmp_path / "out" / "result.json", "{}")
    finally:
        os.umask(old)
    path = tmp_path / "out" / "result.json"
    assert path.read_text() == "{}"
    assert (path.stat().st_mode & 0o777) == 0o640  # not mkstemp's 0600
    assert [p.name for p in path.parent.iterdir()] == ["result.json"]


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    path = tmp_path / "table.parquet"
    path.write_text("old")

    def half_then_fail(tmp):
        tmp.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(path, half_then_fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["table.parquet"]


def test_two_writers_of_one_file_never_share_a_temporary(tmp_path):
    seen = []
    write_atomically(tmp_path / "f", lambda tmp: seen.append(tmp.name) or tmp.write_text("a"))
    write_atomically(tmp_path / "f", lambda tmp: seen.append(tmp.name) or tmp.write_text("b"))
    assert len(set(seen)) == 2 and (tmp_path / "f").read_text() == "b"
