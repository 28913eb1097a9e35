"""One run of a sweep, wherever it runs (a local worker process or a Dask worker): its spec
through `sim`'s simulation and MCAP log writer, its log through the report's metrics, one row
of the results table back. It never raises: an exception is the row's error."""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from cabletrans_cli.config import resolve
from cabletrans_cli.report.frames import load_run
from cabletrans_cli.report.metrics import METRICS, available, run_metrics
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import parse_spec

# how a run that did not end with a simulation outcome is recorded
ERROR, TIMEOUT, CRASHED = "error", "timeout", "crashed"
# the report's metrics under their keys; the row's own status and `tracked` verdict replace the
# report's status text and the name of the tracked body (`tracked_body`)
METRIC_KEYS = [m.key for m in METRICS if m.key not in ("status", "tracked")]


@dataclass(frozen=True)
class Task:
    key: str
    spec_yaml: str
    base_dir: str  # where a csv reference's relative path starts
    log_path: str  # where the run's MCAP goes; kept or deleted as `logs` says
    logs: str  # all | failures | none
    settle: float  # s
    tracked_below: float  # cm
    time_limit: float  # s of wall time


class TimeLimit(Exception):
    """A run's wall time reached the sweep's limit."""


def _time_limit(seconds: float):
    """A progress callback that ends the run (an exception, so its log is finished) once it
    has taken longer than `seconds`."""
    deadline = time.perf_counter() + seconds

    def check(t: float) -> None:
        if time.perf_counter() > deadline:
            raise TimeLimit(f"time limit of {seconds:g} s reached at {t:.2f} s simulated")

    return check


def _plain(value):
    """A metric as a table cell: numbers and text, None for n/a."""
    if not available(value) or value is None:
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def judge(row: dict, tracked_below: float) -> None:
    """The row's verdicts, in place: collided, tracked, qp_failed and success (all three good
    and the simulation completed)."""
    collisions = row.get("collisions")
    error = row.get("error_rms_settled_cm")
    if error is None:
        error = row.get("error_rms_cm")
    ran = row["status"] not in (ERROR, TIMEOUT, CRASHED)
    row["collided"] = bool(collisions) if ran else None
    row["tracked"] = (error is not None and error < tracked_below) if ran else None
    row["qp_failed"] = bool(row.get("qp_failures")) if ran else None
    row["success"] = bool(ran and row["status"] == "completed" and not row["collided"]
                          and row["tracked"] and not row["qp_failed"])


def failed_row(task: Task, status: str, message: str, wall_time: float | None = None) -> dict:
    row = {"key": task.key, "status": status, "error": message, "sim_time_s": None, "wall_time_s": wall_time,
           "log": None, "tracked_body": None, **dict.fromkeys(METRIC_KEYS)}
    judge(row, task.tracked_below)
    return row


def execute(task: Task) -> dict:
    start = time.perf_counter()
    keep = task.logs != "none"
    log_path = Path(task.log_path)
    if not keep:
        handle, name = tempfile.mkstemp(suffix=".mcap", prefix=f"sweep-{task.key}-")
        os.close(handle)
        log_path = Path(name)
    else:
        log_path.parent.mkdir(parents=True, exist_ok=True)
    row = None
    try:
        exp = parse_spec(task.spec_yaml, source=f"run {task.key}", base_dir=Path(task.base_dir))
        config = resolve(exp, f"run {task.key}")
        result = simulate(config, log_path, progress=_time_limit(task.time_limit))
        metrics = run_metrics(load_run(log_path), task.settle)
        row = {"key": task.key, "status": result.status.name, "error": result.message,
               "sim_time_s": result.sim_time, "wall_time_s": None, "log": str(log_path),
               "tracked_body": _plain(metrics["tracked"]), **{k: _plain(metrics[k]) for k in METRIC_KEYS}}
        judge(row, task.tracked_below)
    except TimeLimit as exc:
        row = failed_row(task, TIMEOUT, str(exc))
        row["log"] = str(log_path)
    except Exception as exc:  # noqa: BLE001 - a run that raises is a result; the sweep goes on
        row = failed_row(task, ERROR, f"{type(exc).__name__}: {exc}")
        row["log"] = str(log_path) if log_path.exists() else None
    finally:
        if row is not None and (not keep or (task.logs == "failures" and row["success"])):
            log_path.unlink(missing_ok=True)
            row["log"] = None
    row["wall_time_s"] = time.perf_counter() - start
    return row
