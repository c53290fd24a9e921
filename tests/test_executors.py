"""Executors: local processes and Dask, on loopback only."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import sephyr
from conftest import ROOT
from sephyr.errors import PluginNotFound
from sephyr.interfaces import Executor
from sephyr.manager import PluginManager
from sephyr.studies import load_study, make_executor, run_study
from sephyr.studies.table import ResultsTable

distributed = pytest.importorskip("distributed")

SMOKE = ROOT / "studies" / "smoke.toml"
TIMING = {"wall_time_s", "wall_per_iter_s", "build_time_s", "t_ls_s", "t_qp_s"}


def without_timings(rows):
    return {r["case_id"]: {k: v for k, v in r.items() if k not in TIMING} for r in rows}


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0", host="127.0.0.1"
    ) as c:
        yield c


def test_dask_table_equals_local_table(tmp_path, cluster):
    study = load_study(SMOKE)
    local = run_study(study, tmp_path / "local", executor=make_executor("local", {"workers": 1}), progress=False)
    dask = run_study(
        study,
        tmp_path / "dask",
        executor=make_executor("dask", {"scheduler": cluster.scheduler_address}),
        progress=False,
    )
    a, b = without_timings(local.rows), without_timings(dask.rows)
    assert a.keys() == b.keys() and len(a) == 8
    for key in a:
        for col, value in a[key].items():
            if isinstance(value, float):
                assert b[key][col] == pytest.approx(value, abs=1e-9), col
            else:
                assert b[key][col] == value, col


def test_dask_local_cluster_started_by_the_executor(tmp_path):
    table = run_study(load_study(SMOKE), tmp_path, executor=make_executor("dask", {"workers": 2}), progress=False)
    assert len(table) == 8 and all(r["success"] for r in table.rows)


def test_worker_killed_mid_study_still_one_row_per_case(tmp_path, cluster):
    spec = load_study(SMOKE).to_dict()
    spec["grid"]["scenario.pair"] = list(range(10))  # 40 cases
    study = load_study(spec)
    out = tmp_path / "out"
    executor = make_executor("dask", {"scheduler": cluster.scheduler_address})
    errors = []
    thread = threading.Thread(target=lambda: _run(study, out, executor, errors))
    thread.start()
    journal = out / "results.parquet.journal"
    deadline = time.time() + 120
    while time.time() < deadline and not (journal.exists() and journal.read_text().count("\n") >= 3):
        time.sleep(0.05)
    client = distributed.Client(cluster.scheduler_address)
    victim = sorted(client.scheduler_info()["workers"])[0]
    try:
        client.run(os._exit, 1, workers=[victim])  # the worker process dies; its nanny restarts it
    except (OSError, distributed.comm.core.CommClosedError):
        pass  # the dying worker cannot answer
    client.close()
    thread.join(timeout=300)
    assert not errors, errors
    rows = ResultsTable.read(out)
    ids = [r["case_id"] for r in rows]
    assert len(ids) == len(set(ids)) == 40
    assert all(r["status"] != "crashed" for r in rows)


def _run(study, out, executor, errors):
    try:
        run_study(study, out, executor=executor, progress=False, flush_every=5)
    except Exception as exc:  # surfaced by the assertion in the test
        errors.append(exc)


class Reverse(Executor):
    """A third-party executor: runs the cases in the driver, last first."""

    name = "reverse"

    def run(self, fn, payloads, record):
        for key, config in reversed(payloads):
            record(key, fn(config))


class ReversePlugin:
    @sephyr.hookimpl
    def sephyr_register_executors(self, register):
        register.add(Reverse)


def test_third_party_executor_is_picked_up_by_name(tmp_path):
    manager = PluginManager(blocked=[])
    manager.register(ReversePlugin(), name="reverse")
    executor = make_executor("reverse", {}, plugins=manager)
    study = load_study(SMOKE)
    table = run_study(study, tmp_path, executor=executor, progress=False)
    cases = [c.case_id for c in study.cases()]
    assert [r["case_id"] for r in table.rows] == cases[::-1]


def test_missing_dask_names_the_extra(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    with pytest.raises(PluginNotFound, match=r"sephyr\[dask\]"):
        make_executor("dask", {})


def test_executor_options_are_validated():
    with pytest.raises(sephyr.ConfigError, match=r"executor\.workers"):
        make_executor("local", {"workers": 0})
    with pytest.raises(sephyr.ConfigError, match=r"executor\.colour"):
        make_executor("dask", {"colour": 1})


def _descendants(pid: int) -> list[int]:
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="reads the process tree from /proc")
def test_workers_die_with_a_killed_driver(tmp_path):
    """SIGKILL leaves the driver no shutdown: its workers, forkserver and resource tracker must still go."""
    from sephyr.plugins.executors.local import DRIVER_POLL_S, process_alive

    study = tmp_path / "study.toml"
    study.write_text(
        f'base = "{ROOT / "examples" / "holonomic.toml"}"\n[grid]\n"scenario.seed" = {{ range = [0, 40] }}\n'
        '"scenario.obstacles" = [10]\n'
    )
    cmd = [sys.executable, "-m", "sephyr.cli", "study", str(study), "--out", str(tmp_path / "out"), "--workers", "2"]
    driver = subprocess.Popen([*cmd, "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(_descendants(driver.pid)) < 4:  # tracker, forkserver, 2 workers
        time.sleep(0.05)
    helpers = _descendants(driver.pid)
    assert len(helpers) >= 3, helpers
    driver.kill()
    driver.wait()
    deadline = time.time() + 30 * DRIVER_POLL_S
    while time.time() < deadline and any(process_alive(p) for p in helpers):
        time.sleep(0.1)
    assert not [p for p in helpers if process_alive(p)]
