"""The ``local`` executor: this machine's processes (the default)."""

from __future__ import annotations

import os
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Executor, crashed_row
from sephyr.options import Option, at_least


class LocalExecutor(Executor):
    name = "local"
    summary = "a process pool on this machine (workers = 1: in the driver's own process)"
    options = {"workers": Option(1, "int", "worker processes; 1 runs the cases in the driver's process", at_least(1))}

    def run(self, fn, payloads, record) -> None:
        if self.workers == 1:
            for key, config in payloads:
                record(key, fn(config))
            return
        # forkserver: workers start from a clean interpreter, not a fork of a
        # process that may hold Ipopt/OpenMP threads; each builds its own
        # solvers (CasADi objects holding Python callbacks cannot be pickled).
        context = get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
        queue = list(reversed(payloads))
        while queue:
            suspects = _drain(fn, queue, self.workers, context, record)
            # a dead worker takes every case in flight with it: rerun those one
            # per fresh single-worker pool, so only the culprit is marked
            for payload in suspects:
                for key, _ in _drain(fn, [payload], 1, context, record):
                    record(key, crashed_row())


def _drain(fn, queue: list, workers: int, context, record) -> list:
    """Run ``queue`` (popped from its end) through one pool; the payloads in flight if it broke."""
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=watch_driver, initargs=(os.getpid(),)
    ) as pool:
        pending: dict = {}

        def submit() -> None:
            while queue and len(pending) < 2 * workers:
                payload = queue.pop()
                pending[pool.submit(fn, payload[1])] = payload

        submit()
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    payload = pending.pop(future)
                    try:
                        row = future.result()
                    except BrokenProcessPool:
                        return [payload] + list(pending.values())
                    record(payload[0], row)
                submit()
        except BaseException:
            for future in pending:
                future.cancel()
            raise
    return []


DRIVER_POLL_S = 0.5


def watch_driver(driver: int) -> None:
    """Worker initializer: end this worker once the driver is gone.

    A driver killed with SIGKILL runs no shutdown, and its workers (children
    of the forkserver, not of the driver) would solve on for minutes holding
    the caller's pipes; measured before this: all four processes alive 6 s
    after the kill. A daemon thread polls the driver and exits the worker.
    """

    def watch() -> None:
        while process_alive(driver):
            time.sleep(DRIVER_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="sephyr-driver-watch", daemon=True).start()


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    if os.path.isdir("/proc/self"):  # Linux: the state letter tells a zombie
        try:
            with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False
    try:  # no /proc (macOS): ask the kernel
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        return True
    return True


@hookimpl
def sephyr_register_executors(register):
    register.add(LocalExecutor)
