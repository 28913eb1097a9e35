"""A sweep's run: the plan's runs the folder has no result for, on an executor, each result
in the folder as it finishes; then the table and the report."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pandas as pd

from cabletrans_cli.outcome import Outcome
from cabletrans_cli.stops import Terminated, stops
from cabletrans_cli.sweep.execute import Task
from cabletrans_cli.sweep.plan import Plan
from cabletrans_cli.sweep.store import Resume, Store


@dataclass
class SweepResult:
    folder: Path
    plan: Plan
    resume: Resume
    ran: int  # runs finished by this call
    stopped: Outcome | None  # interrupted (Ctrl-C) or terminated (SIGTERM); every finished run is in the folder
    table: pd.DataFrame
    report: Path | None

    @property
    def interrupted(self) -> bool:
        return self.stopped is not None

    @property
    def missing(self) -> int:
        """Runs of the plan without a result (an interrupted sweep's)."""
        return len(self.plan.runs) - len(self.table)


def tasks(plan: Plan, store: Store, todo: list) -> list[Task]:
    sweep = plan.sweep
    # absolute paths: a Dask worker may start elsewhere (the folder on a shared file system)
    return [
        Task(run.key, run.spec_yaml, str(plan.base_path.parent.absolute()), str(store.log_path(run.key).absolute()),
             sweep.logs, run.settle, sweep.tracked_below, sweep.time_limit)
        for run in todo
    ]


def run_plan(
    plan: Plan,
    folder: str | Path,
    executor,
    progress: Callable[[int, int], None] | None = None,
    retry: bool = False,
    report: bool = True,
    opened: Callable[[Resume], None] | None = None,
) -> SweepResult:
    """Run what is missing; opened(resume) once the folder says what is done, progress(finished,
    total) after each run (and once at the start)."""
    store = Store(folder)
    resume = store.open(plan, retry)
    if opened is not None:
        opened(resume)
    todo = [run for run in plan.runs if run.key not in resume.done]
    by_key = {run.key: run for run in plan.runs}
    finished = len(plan.runs) - len(todo)
    ran = 0
    if hasattr(executor, "start"):
        executor.start(len(todo))  # before the caller's progress bar starts its thread
    if progress is not None:
        progress(finished, len(plan.runs))

    def on_result(row: dict) -> None:
        nonlocal finished, ran
        run = by_key[row["key"]]
        store.append({"key": run.key, **run.params, **{k: v for k, v in row.items() if k != "key"},
                      "spec": str(store.spec_path(run.key))})
        finished += 1
        ran += 1
        if progress is not None:
            progress(finished, len(plan.runs))

    stopped = None
    # Ctrl-C or SIGTERM stop the runs once; the table is then written whatever comes next
    with stops():
        try:
            executor.run(tasks(plan, store, todo), on_result)
        except KeyboardInterrupt:
            stopped = Outcome.interrupted
        except Terminated:
            stopped = Outcome.terminated
        table = store.write_table()
    html = None
    if report and len(table):
        from cabletrans_cli.sweep.report import write_sweep_report

        html = write_sweep_report(store)
    return SweepResult(Path(folder), plan, resume, ran, stopped, table, html)
