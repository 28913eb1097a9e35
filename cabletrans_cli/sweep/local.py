"""The local executor: long-lived worker processes, one run at a time each.

Each worker imports the simulator once and then runs task after task, so a run costs what its
simulation and its metrics cost. A worker that outlives its run's time limit (stuck where the
run's own limit cannot look, e.g. in C) is killed and replaced, as is one that dies; its run is
recorded as timed out or crashed and the sweep goes on. The workers sit in their own process
group: Ctrl-C reaches only the sweep, which stops them and keeps every finished result.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from multiprocessing.connection import wait
from typing import Callable, Iterable

from cabletrans_cli.sweep.execute import CRASHED, TIMEOUT, Task, failed_row

GRACE = 5.0  # s past a run's own time limit before its worker is killed


def _worker(conn, inherited) -> None:
    if hasattr(os, "setpgid"):
        os.setpgid(0, 0)  # out of the terminal's process group: Ctrl-C is the sweep's to handle
    for other in inherited:  # the sweep's ends of the other workers' pipes, copied by fork
        other.close()
    from cabletrans_cli.sweep.execute import execute

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return  # the sweep is gone
        if task is None:
            return
        row = execute(task)
        try:
            conn.send(row)
        except OSError:
            return  # the sweep stopped while this run went on: its result goes with it


class _Worker:
    def __init__(self, context, others: list["_Worker"]):
        self.conn, child = context.Pipe()
        inherited = [w.conn for w in others] if context.get_start_method() == "fork" else []
        self.process = context.Process(target=_worker, args=(child, inherited), daemon=True)
        self.process.start()
        child.close()
        self.task: Task | None = None
        self.deadline = 0.0

    def give(self, task: Task) -> None:
        self.task = task
        self.deadline = time.monotonic() + task.time_limit + GRACE
        self.conn.send(task)

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.process.join(1.0 if not kill else 5.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5.0)
        self.conn.close()


def _death(code: int | None) -> str:
    if code is None:
        return "its pipe closed"
    return f"killed by signal {-code}" if code < 0 else f"exit code {code}"


class LocalExecutor:
    """Runs tasks on `workers` processes (default: every core)."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.name = f"{self.workers} local worker{'s' if self.workers != 1 else ''}"
        # Linux: fork, a copy of this process with the simulator imported, in milliseconds
        # (started before the progress bar's thread, see start); elsewhere a fresh interpreter
        self.context = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
        self.pool: list[_Worker] = []

    def _new_worker(self) -> _Worker:
        return _Worker(self.context, self.pool)

    def start(self, runs: int) -> None:
        """Start the workers for this many runs (at most one each), before anything starts a thread."""
        from cabletrans_cli.sweep import execute  # noqa: F401 - imported once, into every forked worker

        while len(self.pool) < min(self.workers, runs):
            self.pool.append(self._new_worker())

    def run(self, tasks: Iterable[Task], on_result: Callable[[dict], None]) -> None:
        """Every task's row to on_result as it finishes; a KeyboardInterrupt stops the workers
        (their runs unfinished) and is raised again."""
        pending = list(tasks)
        pending.reverse()  # pop() from the end: the first task first
        if not pending:
            self.close()
            return
        self.start(len(pending))
        pool = self.pool
        try:
            for worker in pool:
                worker.give(pending.pop())
                if not pending:
                    break
            while any(w.task is not None for w in pool):
                busy = [w for w in pool if w.task is not None]
                timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
                ready = wait([w.conn for w in busy], timeout=timeout)
                now = time.monotonic()
                for k, worker in enumerate(pool):
                    if worker.task is None:
                        continue
                    row = None
                    if worker.conn in ready:
                        try:
                            row = worker.conn.recv()
                        except (EOFError, OSError):
                            worker.process.join(5.0)
                            row = failed_row(worker.task, CRASHED, f"the worker process died ({_death(worker.process.exitcode)})")
                    elif now >= worker.deadline:
                        row = failed_row(worker.task, TIMEOUT,
                                         f"time limit of {worker.task.time_limit:g} s reached; the worker was killed")
                    if row is None:
                        continue
                    if worker.conn not in ready or row["status"] == CRASHED:  # killed or dead: a fresh one
                        worker.stop(kill=True)
                        worker = pool[k] = self._new_worker()
                    worker.task = None
                    on_result(row)
                    if pending:
                        worker.give(pending.pop())
        finally:
            self.close()

    def close(self) -> None:
        for worker in self.pool:
            worker.stop(kill=worker.task is not None)
        self.pool = []
