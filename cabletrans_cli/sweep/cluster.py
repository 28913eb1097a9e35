"""The Dask executor: the same runs on a Dask distributed cluster (`pip install
'cabletrans[cluster]'`), for more than one machine.

The cluster is an address (`tcp://HOST:PORT`, a running scheduler), or a cluster or client
object from Python (a `LocalCluster`, dask-jobqueue's `SLURMCluster`, ...). Every worker
needs cabletrans installed and the sweep's folder on a shared file system, where the runs
write their logs. A run's time limit is the run's own (it ends itself); a worker that dies
has its run recorded as crashed.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable

from cabletrans_cli.errors import InputError
from cabletrans_cli.sweep.execute import CRASHED, Task, execute, failed_row


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError("--cluster runs on Dask, which is not installed (pip install 'cabletrans[cluster]').") from None
    return distributed


class DaskExecutor:
    def __init__(self, cluster: Any):
        distributed = _distributed()
        self._own = False
        if isinstance(cluster, distributed.Client):
            self.client = cluster
        else:
            try:
                self.client = distributed.Client(cluster, timeout="20s")
            except OSError as exc:
                raise InputError(f"--cluster {cluster}: cannot reach the Dask scheduler ({exc}).") from None
            except ValueError as exc:
                raise InputError(f"--cluster {cluster}: not a Dask scheduler address or cluster ({exc}).") from None
            self._own = True
        self.name = f"Dask cluster {getattr(self.client, 'scheduler', None) and self.client.scheduler.address}"

    def run(self, tasks: Iterable[Task], on_result: Callable[[dict], None]) -> None:
        distributed = _distributed()
        tasks = list(tasks)
        futures = {self.client.submit(execute, task, key=f"cabletrans-run-{task.key}", pure=False): task for task in tasks}
        try:
            for future in distributed.as_completed(futures):
                try:
                    row = future.result()
                except Exception as exc:  # noqa: BLE001 - the worker died or the task was lost
                    row = failed_row(futures[future], CRASHED, f"{type(exc).__name__}: {exc}")
                on_result(row)
        finally:
            unfinished = [f for f in futures if not f.done()]
            if unfinished:
                self.client.cancel(unfinished)
            if self._own:
                self.client.close()
