"""The ``local`` executor: this machine's processes (the default)."""

from __future__ import annotations

import sys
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
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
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


@hookimpl
def sephyr_register_executors(register):
    register.add(LocalExecutor)
