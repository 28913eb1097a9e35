"""A sweep's folder: what was asked, every finished run, the table, logs and specs.

    sweep.json      the sweep: its file, its base spec and the base spec's hash, its axes
    runs.jsonl      one line per finished run, appended as it finishes (what survives Ctrl-C or a crash)
    runs.parquet    the table of the sweep's runs: parameters, status, verdicts, the report's metrics
    runs.csv        the same table as CSV
    specs/KEY.yaml  each run's whole spec: `cabletrans sim specs/KEY.yaml` reruns it alone
    logs/KEY.mcap   each run's log (all, failures only or none, as the sweep file's `logs` says)
    report.html     success over each pair of axes, metric distributions, the worst runs

A run is known by its key, the hash of its spec, so running the sweep again runs only the
runs the folder has no result for, and a changed base spec or sweep file changes exactly the
runs it changes.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from cabletrans_cli.errors import InputError
from cabletrans_cli.sweep.execute import CRASHED, ERROR, TIMEOUT
from cabletrans_cli.sweep.plan import Plan

META, ROWS, PARQUET, CSV = "sweep.json", "runs.jsonl", "runs.parquet", "runs.csv"
RETRIABLE = (ERROR, TIMEOUT, CRASHED)


def is_sweep_folder(path: str | os.PathLike) -> bool:
    return Path(path).is_dir() and (Path(path) / META).is_file()


@dataclass
class Resume:
    done: dict[str, dict] = field(default_factory=dict)  # key -> row, of this plan's runs
    set_aside: int = 0  # earlier results that are no run of this plan
    base_changed: bool = False  # the base spec's hash differs from the folder's


class Store:
    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)

    def path(self, name: str) -> Path:
        return self.folder / name

    def log_path(self, key: str) -> Path:
        return self.folder / "logs" / f"{key}.mcap"

    def spec_path(self, key: str) -> Path:
        return self.folder / "specs" / f"{key}.yaml"

    # -- what the folder holds --------------------------------------------------------------

    def meta(self) -> dict:
        try:
            return json.loads(self.path(META).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{self.path(META)}: not a sweep's description ({exc}).") from None

    def rows(self) -> dict[str, dict]:
        """key -> the latest row of every run the folder has a result for; a line cut short by
        a crash is skipped."""
        rows: dict[str, dict] = {}
        try:
            lines = self.path(ROWS).read_text().splitlines()
        except FileNotFoundError:
            return rows
        for line in lines:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict) and "key" in row:
                rows[row["key"]] = row
        return rows

    # -- a sweep's run ----------------------------------------------------------------------

    def open(self, plan: Plan, retry: bool = False) -> Resume:
        """Create or reopen the folder for the plan; what is already done."""
        try:
            (self.folder / "specs").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"Cannot create the sweep folder {self.folder}: {exc.strerror or exc}.") from None
        resume = Resume()
        if self.path(META).exists():
            before = self.meta()
            resume.base_changed = before.get("base_hash") != plan.base_hash
        keys = {run.key for run in plan.runs}
        for key, row in self.rows().items():
            if key not in keys:
                resume.set_aside += 1
            elif not (retry and row.get("status") in RETRIABLE):
                resume.done[key] = row
        meta = {
            "name": plan.name,
            "sweep_file": str(plan.sweep_path),
            "base_spec": str(plan.base_path),
            "base_hash": plan.base_hash,
            "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "axes": plan.axes,
            "sampled": plan.sampled,
            "columns": plan.columns,
            "keys": [run.key for run in plan.runs],
            "tracked_below_cm": plan.sweep.tracked_below,
            "settle_s": plan.sweep.settle,
        }
        self.path(META).write_text(json.dumps(meta, indent=1, default=str))
        for run in plan.runs:
            path = self.spec_path(run.key)
            if not path.exists():
                path.write_text(run.spec_yaml)
        return resume

    def append(self, row: dict) -> None:
        with self.path(ROWS).open("a") as f:
            clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
            f.write(json.dumps(clean, default=_json_default, allow_nan=False) + "\n")
            f.flush()

    def table(self, meta: dict | None = None) -> pd.DataFrame:
        """The sweep's runs with a result, in plan order: one row each (their parameters came
        with them, see `append`)."""
        meta = meta or self.meta()
        rows = self.rows()
        records = [{"run": index, **rows[key]} for index, key in enumerate(meta["keys"]) if key in rows]
        return pd.DataFrame.from_records(records)

    def write_table(self) -> pd.DataFrame:
        frame = self.table()
        frame.to_csv(self.path(CSV), index=False)
        try:
            frame.to_parquet(self.path(PARQUET), index=False)
        except ImportError:
            pass  # pyarrow absent: the CSV has it all
        return frame


def _json_default(value):
    if hasattr(value, "item"):
        return value.item()  # numpy scalars
    return str(value)
