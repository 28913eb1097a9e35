"""`cabletrans sweep`: parameter studies and Monte Carlo over experiment specs.

    result = sweep("experiments/sweeps/seed_study.yaml")                 # every local core
    result = sweep("study.yaml", "sweeps/study", cluster=LocalCluster())  # a Dask cluster

A sweep file (`file`) names a base spec and what varies; `plan` expands it into checked runs
keyed by their spec's hash; an executor (`local`: worker processes; `cluster`: Dask) runs
each through `execute` (sim's simulation and log, the report's metrics); `store` keeps the
results in the sweep's folder (resuming where it stopped); `report` draws where runs fail.
docs/sweep.md is the reference.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from cabletrans_cli.sweep.file import is_sweep_file, load_sweep
from cabletrans_cli.sweep.plan import Plan, make_plan
from cabletrans_cli.sweep.run import SweepResult, run_plan
from cabletrans_cli.sweep.store import is_sweep_folder


def sweep(
    path: str | Path,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    cluster: Any = None,
    retry: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Plan the sweep file and run what its folder lacks, on `workers` local processes (default:
    every core) or on a Dask cluster (an address, or a cluster or client object)."""
    plan = make_plan(path)
    if cluster is not None:
        from cabletrans_cli.sweep.cluster import DaskExecutor

        executor = DaskExecutor(cluster)
    else:
        from cabletrans_cli.sweep.local import LocalExecutor

        executor = LocalExecutor(workers)
    return run_plan(plan, out if out is not None else folder_for(plan), executor, progress, retry)


def folder_for(plan: Plan) -> Path:
    """sweeps/NAME/: the same folder every time, so running the sweep again resumes it."""
    import re

    return Path("sweeps") / (re.sub(r"[^\w.-]+", "_", plan.name).strip("._") or "sweep")


__all__ = ["Plan", "SweepResult", "folder_for", "is_sweep_file", "is_sweep_folder", "load_sweep", "make_plan", "run_plan", "sweep"]
