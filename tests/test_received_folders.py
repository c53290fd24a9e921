"""Study folders from elsewhere, or damaged: links, FIFOs, forged and broken rows, long studies.

A study folder may be received from a colleague (or an attacker): ``sephyr report`` and ``--resume`` must
never write or read through a link in it, never block on a FIFO, and never count a row the study does not
define. Every such folder ends in exit 2 with the file (and line) named, or is reported without the rows it
should not count.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import tomllib

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import ROOT
from sephyr.errors import ConfigError
from sephyr.progress import Progress
from sephyr.studies import load_study, run_study
from sephyr.studies.report import make_report
from sephyr.studies.table import ResultsTable

EVIL_VARIANT = "x\nssh-ed25519 AAAAC3 evil@host"


def _study() -> dict:
    base = tomllib.loads((ROOT / "examples" / "holonomic.toml").read_text())
    base["transcription"]["N"] = 12
    return {
        "base": base,
        "grid": {"scenario.obstacles": [1], "scenario.pair": {"range": [0, 2]}},
        "variants": [{"name": "plain"}, {"name": EVIL_VARIANT, "filters": {"collision_tolerance": 1e-7}}],
    }


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "out"
    run_study(load_study(_study()), out, progress=False)
    return out


@pytest.fixture
def folder(finished, tmp_path):
    copy = tmp_path / "received"
    shutil.copytree(finished, copy)
    return copy


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sephyr.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_the_report_escapes_names_and_writes_no_line_of_its_own_choosing(folder):
    text = make_report(folder).read_text()
    assert not any(line.startswith("ssh-ed25519") for line in text.splitlines())
    assert r"x\\x0assh-ed25519 AAAAC3 evil@host" in text  # renders as x\x0assh-ed25519 ...
    assert "| plain |" in text


@pytest.mark.parametrize("name", ["report.md", "report.json", "environment.json", "study.toml"])
def test_a_link_in_the_folder_is_refused_and_its_target_untouched(folder, tmp_path, name):
    victim = tmp_path / "authorized_keys"
    victim.write_text("mine\n")
    target = folder / name
    target.unlink(missing_ok=True)
    target.symlink_to(victim)
    proc = _cli("report", str(folder))
    assert proc.returncode == 2 and f"{name}: is a symbolic link" in proc.stderr, proc.stderr
    with pytest.raises(ConfigError, match="is a symbolic link"):
        run_study(load_study(_study()), folder, resume=True, progress=False)
    assert victim.read_text() == "mine\n" and target.is_symlink()


def test_a_linked_lock_file_is_never_truncated(folder, tmp_path):
    victim = tmp_path / "precious"
    victim.write_text("keep me")
    (folder / ".sephyr-study.lock").unlink(missing_ok=True)
    (folder / ".sephyr-study.lock").symlink_to(victim)
    with pytest.raises(ConfigError, match="symbolic link"):
        run_study(load_study(_study()), folder, resume=True, progress=False)
    assert victim.read_text() == "keep me"


@pytest.mark.parametrize("name", ["results.parquet.journal", "results.parquet", "environment.json"])
def test_a_fifo_in_the_folder_is_refused_at_once(folder, name):
    (folder / name).unlink()
    os.mkfifo(folder / name)
    proc = _cli("report", str(folder), timeout=60)  # blocked forever before
    assert proc.returncode == 2 and f"{name}: is a FIFO" in proc.stderr, proc.stderr
    with pytest.raises(ConfigError, match="is a FIFO"):
        run_study(load_study(_study()), folder, resume=True, progress=False)


def test_results_parquet_as_a_folder_is_refused(folder):
    (folder / "results.parquet").unlink()
    (folder / "results.parquet").mkdir()
    proc = _cli("report", str(folder))
    assert proc.returncode == 2 and "results.parquet: is a folder" in proc.stderr
    with pytest.raises(ConfigError, match="is a folder"):
        run_study(load_study(_study()), folder, resume=True, progress=False)


def _journal_line(folder, text: str) -> None:
    with open(folder / "results.parquet.journal", "a", encoding="utf-8") as fh:
        fh.write(text + "\n")


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        ('{"case_id": null, "formulation": "decoupled", "success": true}', "case_id None is not a case id"),
        ('{"case_id": ["a"], "formulation": "decoupled"}', "is not a case id"),
        ('{"case_id": "' + "a" * 16 + '", "formulation": "decoupled", "success": "yes"}', "success = 'yes'"),
        ('{"case_id": "' + "a" * 16 + '", "formulation": "decoupled", "iterations": ' + "9" * 5000 + "}", "digits"),
        ("[" * 100_000 + "]" * 100_000, "RecursionError"),
        ('{"case_id": "' + "a" * 16 + '"}', "formulation is missing"),
        ("[1, 2]", "not a table"),
    ],
)
def test_a_damaged_journal_line_names_the_file_and_line(folder, line, problem):
    lines = (folder / "results.parquet.journal").read_text().count("\n")
    _journal_line(folder, line)
    proc = _cli("report", str(folder))
    assert proc.returncode == 2, proc.stderr
    assert f"results.parquet.journal (line {lines + 1})" in proc.stderr and problem in proc.stderr, proc.stderr
    with pytest.raises(ConfigError, match=r"\(line"):
        run_study(load_study(_study()), folder, resume=True, progress=False)


def test_a_forged_row_of_a_case_the_study_lacks_is_reported_and_ignored(folder, capsys):
    row = ResultsTable.read(folder)[0]
    _journal_line(folder, json.dumps({**row, "case_id": "0123456789abcdef", "success": True}))
    run_study(load_study(_study()), folder, resume=True, progress=False)
    assert "1 rows" in capsys.readouterr().err
    text = make_report(folder).read_text()
    assert text.startswith("# Study report") and "4 cases." in text and "Partial" not in text


def test_the_cli_counts_only_the_studys_cases(folder, tmp_path):
    row = ResultsTable.read(folder)[0]
    _journal_line(folder, json.dumps({**row, "case_id": "0123456789abcdef", "success": True}))
    study_file = tmp_path / "study.toml"
    shutil.copy(folder / "study.toml", study_file)  # the definition the folder holds, as a user would rerun it
    proc = _cli("study", str(study_file), "--out", str(folder), "--resume", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("4 cases in") and "they are ignored" in proc.stderr


def test_a_foreign_parquet_without_case_ids_is_refused(folder):
    (folder / "results.parquet.journal").unlink()
    pq.write_table(pa.table({"x": [1, 2]}), folder / "results.parquet")
    proc = _cli("report", str(folder))
    assert proc.returncode == 2 and "results.parquet (row 1): case_id None is not a case id" in proc.stderr


@pytest.mark.parametrize(
    ("name", "text", "problem"),
    [
        ("environment.json", "{not json", "environment.json: is not JSON"),
        ("environment.json", "[1, 2]", "environment.json: is not a machine record"),
        ("study.toml", "[study\nname = 1", "study.toml (line 1): invalid TOML"),
        ("study.cases", "not a case line\n", "study.cases (line 1)"),
    ],
)
def test_a_damaged_study_file_names_itself(folder, name, text, problem):
    (folder / name).write_text(text)
    proc = _cli("report", str(folder))
    assert proc.returncode == 2 and problem in proc.stderr, proc.stderr
    assert "internal error" not in proc.stderr


def test_the_table_is_rewritten_a_logarithmic_number_of_times(tmp_path):
    table = ResultsTable(tmp_path / "results.parquet")
    writes = 0
    for i in range(3000):
        table.append({"case_id": f"{i:016x}", "formulation": "decoupled"})
        if table.due(20):
            table.flush()
            writes += 1
    table.flush()
    # every 20 rows would be 150 writes; a tenth of the table at a time, 10 + log(3000/200)/log(1.1) ≈ 38
    assert 30 <= writes <= 45
    assert len(ResultsTable.read(tmp_path)) == 3000
    assert pq.read_table(tmp_path / "results.parquet").num_rows == 3000


def test_progress_to_a_log_prints_a_line_at_least_every_few_seconds():
    quiet, chatty = io.StringIO(), io.StringIO()
    slow, fast = Progress(1000, stream=quiet, every=3600.0), Progress(1000, stream=chatty, every=0.0)
    for _ in range(50):
        slow.update()
        fast.update()
    assert quiet.getvalue().count("\n") == 1  # the first decile only
    assert chatty.getvalue().count("\n") == 50
