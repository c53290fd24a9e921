"""The ``dask`` executor: cases on a dask.distributed cluster.

Without a scheduler address it starts a ``LocalCluster`` of ``workers``
processes with one thread each (Ipopt is not thread-safe).  Cases travel as
plain dicts; results stream back with ``as_completed`` and the driver alone
writes the table.  When a worker is lost mid-case the scheduler re-runs the
case elsewhere; a case that keeps killing workers ends as ``KilledWorker``
and becomes a crashed row.
"""

from __future__ import annotations

from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Executor, crashed_row
from sephyr.options import Option, at_least


class DaskExecutor(Executor):
    name = "dask"
    summary = "a dask.distributed cluster (a LocalCluster when no scheduler address is given)"
    requires = ("distributed",)
    install_hint = "pip install 'sephyr[dask]'"
    options = {
        "scheduler": Option("", "str", "scheduler address, e.g. tcp://host:8786 (empty: start a LocalCluster)"),
        "workers": Option(2, "int", "LocalCluster worker processes (one thread each)", at_least(1)),
        "memory_limit": Option("auto", "str", "LocalCluster memory limit per worker (dask syntax, e.g. '4GiB')"),
    }

    def run(self, fn, payloads, record) -> None:
        try:
            from distributed import Client, KilledWorker, LocalCluster, as_completed
        except ImportError:
            raise ConfigError(
                "executor.name",
                "'dask' needs dask.distributed, which is not installed",
                accepted="pip install 'sephyr[dask]', or executor 'local'",
            ) from None
        cluster = None
        if self.scheduler:
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    "executor.scheduler",
                    f"cannot reach the Dask scheduler {self.scheduler!r}: {exc}",
                    accepted="the address a `dask scheduler` prints, e.g. tcp://host:8786",
                ) from None
        else:
            # loopback only: the scheduler, the workers and the dashboard
            cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                memory_limit=self.memory_limit,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
            )
            client = Client(cluster)
        try:
            futures = {client.submit(fn, config, key=f"sephyr-case-{key}", pure=False): key for key, config in payloads}
            for future in as_completed(futures):
                key = futures[future]
                try:
                    row = future.result()
                except KilledWorker:
                    row = crashed_row("the case killed every Dask worker it ran on (segfault or out of memory)")
                record(key, row)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


@hookimpl
def sephyr_register_executors(register):
    register.add(DaskExecutor)
