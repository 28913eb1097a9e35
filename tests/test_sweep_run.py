"""Sweeps that run: a small grid on local workers and on a Dask LocalCluster, resuming after an
interruption, a run that raises or outlives its time limit, and the command line around them."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from cabletrans_cli.sweep import make_plan, run_plan
from cabletrans_cli.sweep.local import LocalExecutor
from cabletrans_cli.sweep.store import Store

ROOT = Path(__file__).resolve().parents[1]
SEED_QP = ROOT / "experiments" / "paper_hover_qp.yaml"
ENV = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "COLUMNS", "LINES")}
ENV.update(COLUMNS="200", NO_COLOR="1", PYTHONUNBUFFERED="1")

# Short cables close the seed's min-norm pair within a second (first contact at about 0.9 s for
# 0.5 m cables), while the QP's hyperplanes hold them apart: each run simulates 1.2 s.
GRID = {"payload.mass": [0.01, 0.015], "robots[*].cable.length": [0.5, 0.6]}


def write_sweep(tmp_path: Path, name: str = "grid", base: Path = SEED_QP, **fields) -> Path:
    data = {"base": str(base), "set": {"duration": 1.2}, "grid": GRID, "implementations": ["firmware"], **fields}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cabletrans(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cabletrans_cli", *map(str, args)], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


RESULTS = ["key", "status", "success", "collided", "tracked", "qp_failed", "collisions", "min_distance_m",
           "error_rms_settled_cm", "qp_failures", "sim_time_s"]


@pytest.fixture(scope="module")
def local_grid(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    path = write_sweep(tmp)
    result = run_plan(make_plan(path), tmp / "out", LocalExecutor(2))
    return path, tmp / "out", result


def test_a_small_grid_on_local_workers_separates_min_norm_from_qp(local_grid):
    _, folder, result = local_grid
    table = result.table
    assert len(table) == 8 and not result.interrupted and result.missing == 0
    assert (table["status"] == "completed").all()
    min_norm, qp = table[table["allocation"] == "min_norm"], table[table["allocation"] == "qp"]
    # the seed's failure: min-norm pulls both robots over the payload, into each other
    assert min_norm["collided"].all() and (min_norm["min_distance_m"] < 0.1).all()
    assert not min_norm["success"].any()
    # the QP keeps them apart, without a fallback, and the payload where it should be
    assert not qp["collided"].any() and (qp["min_distance_m"] > 0.3).all()
    assert (qp["qp_failures"] == 0).all() and qp["success"].all()
    # the table on disk is the table returned, as Parquet and as CSV
    on_disk = pd.read_parquet(folder / "runs.parquet")
    pd.testing.assert_frame_equal(on_disk[RESULTS], table[RESULTS])
    assert len(pd.read_csv(folder / "runs.csv")) == 8
    # logs: only the failures' (min-norm's), each a log `cabletrans report` reads
    assert all(Path(p).exists() for p in min_norm["log"]) and qp["log"].isna().all()
    # every run's spec reruns it alone
    spec = yaml.safe_load(Path(table["spec"].iloc[0]).read_text())
    assert spec["payload"]["mass"] == table["payload.mass"].iloc[0]


def test_the_report_shows_where_min_norm_collides_and_qp_does_not(local_grid):
    _, folder, result = local_grid
    html = Path(result.report).read_text()
    assert "Worst runs" in html and "cabletrans sim" in html
    for figure in ("success-1.png", "min-norm-vs-qp.png", "distributions.png"):
        assert (folder / "figures" / figure).stat().st_size > 1000
    from cabletrans_cli.sweep.report import contrast

    both = contrast(result.table)
    assert len(both) == 4 and both["contrast"].all()


def test_the_same_grid_on_a_dask_cluster_gives_the_same_table(local_grid, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, _, local = local_grid
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        from cabletrans_cli.sweep import sweep

        result = sweep(path, tmp_path / "dask", cluster=cluster)  # the Python API, with a cluster object
        # and from the command line, by the scheduler's address
        command = cabletrans("sweep", path, "--out", tmp_path / "cli", "--cluster", cluster.scheduler_address, cwd=tmp_path)
    assert len(result.table) == 8
    pd.testing.assert_frame_equal(result.table[RESULTS], local.table[RESULTS])
    assert command.returncode == 0, command.stderr
    assert "8 run now on Dask cluster tcp://" in command.stdout
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "cli" / "runs.parquet")[RESULTS], local.table[RESULTS])


class StopAfter:
    """The local executor, with Ctrl-C after `runs` results."""

    def __init__(self, runs: int):
        self.inner, self.runs, self.given = LocalExecutor(2), runs, []

    def run(self, tasks, on_result):
        tasks = list(tasks)
        self.given = [t.key for t in tasks]
        done = [0]

        def stop(row):
            on_result(row)
            done[0] += 1
            if done[0] == self.runs:
                raise KeyboardInterrupt

        self.inner.run(tasks, stop)


def test_resume_after_an_interruption_runs_only_the_missing_runs(tmp_path):
    path = write_sweep(tmp_path)
    plan = make_plan(path)
    first = run_plan(plan, tmp_path / "out", StopAfter(3))
    assert first.interrupted and len(first.table) == 3 and first.missing == 5
    kept = set(first.table["key"])
    again = StopAfter(100)
    second = run_plan(make_plan(path), tmp_path / "out", again)
    assert not second.interrupted and len(second.table) == 8
    assert set(again.given) == {r.key for r in plan.runs} - kept  # only the missing five ran
    assert set(second.resume.done) == kept


def test_a_run_that_raises_is_recorded_and_the_rest_finish(tmp_path):
    path = write_sweep(tmp_path, logs="all")
    plan = make_plan(path)
    broken = plan.runs[2].key
    # its log cannot be written: a folder stands where the file goes
    (tmp_path / "out" / "logs" / f"{broken}.mcap").mkdir(parents=True)
    result = run_plan(plan, tmp_path / "out", LocalExecutor(2))
    table = result.table.set_index("key")
    assert len(table) == 8
    assert table.loc[broken, "status"] == "error" and "Error" in table.loc[broken, "error"]
    assert not table.loc[broken, "success"]
    others = table.drop(broken)
    assert (others["status"] == "completed").all() and others["log"].map(lambda p: Path(p).exists()).all()


def test_a_run_past_its_time_limit_is_recorded_as_a_timeout(tmp_path):
    path = write_sweep(tmp_path, implementations=["python"], grid={"payload.mass": [0.01]}, allocations=["qp"],
                       time_limit=0.02, set={"duration": 3.0})
    result = run_plan(make_plan(path), tmp_path / "out", LocalExecutor(1))
    (row,) = result.table.to_dict("records")
    assert row["status"] == "timeout" and "time limit of 0.02 s" in row["error"]
    assert row["success"] is False or row["success"] == 0


def test_the_command_line_resumes_and_detects_a_changed_base_spec(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text(SEED_QP.read_text())
    path = write_sweep(tmp_path, base=base, grid={"payload.mass": [0.01]})
    first = cabletrans("sweep", path, "--out", tmp_path / "out", "--workers", "1", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert "2 runs, 0 already done, 2 run now" in first.stdout
    again = cabletrans("sweep", path, "--out", tmp_path / "out", "--workers", "1", cwd=tmp_path)
    assert "2 runs, 2 already done, 0 run now" in again.stdout
    base.write_text(SEED_QP.read_text().replace("collision_distance: 0.1", "collision_distance: 0.12"))
    changed = cabletrans("sweep", path, "--out", tmp_path / "out", "--workers", "1", cwd=tmp_path)
    assert changed.returncode == 0, changed.stderr
    assert "base spec" in changed.stderr and "changed" in changed.stderr and "2 earlier results are set aside" in changed.stderr
    assert "2 runs, 0 already done, 2 run now" in changed.stdout
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert (table["collision_distance_m"] == 0.12).all()
    report = cabletrans("report", tmp_path / "out", cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    assert "min-norm (firmware)" in report.stdout and (tmp_path / "out" / "report.html").exists()


@pytest.mark.parametrize("stop, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_stops_the_sweep_with_every_finished_run_kept(tmp_path, stop, code):
    path = write_sweep(tmp_path, implementations=["python"], set={"duration": 4.0},
                       grid={"payload.mass": [0.01, 0.011, 0.012, 0.013, 0.014, 0.015]})
    rows = tmp_path / "out" / "runs.jsonl"
    process = subprocess.Popen([sys.executable, "-m", "cabletrans_cli", "sweep", str(path), "--out", str(tmp_path / "out"),
                                "--workers", "1"], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and (not rows.exists() or len(rows.read_text().splitlines()) < 2):
        time.sleep(0.05)
    process.send_signal(stop)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    done = [json.loads(line) for line in rows.read_text().splitlines()]
    assert 2 <= len(done) < 12
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert len(table) == len(done) and (table["status"] == "completed").all()
    assert "missing (interrupted)" in stdout
    store = Store(tmp_path / "out")
    assert set(store.rows()) == {row["key"] for row in done}


def test_a_bad_sweep_file_exits_2_naming_the_axis(tmp_path):
    path = write_sweep(tmp_path, grid={"robots[*].cable.length": [0.5, 0.0]})
    for command in ("validate", "sweep"):
        result = cabletrans(command, path, cwd=tmp_path)
        assert result.returncode == 2
        assert "grid robots[*].cable.length = 0:" in result.stderr and "must be greater than 0" in result.stderr
        assert "Traceback" not in result.stderr
    assert not (tmp_path / "sweeps").exists()  # nothing ran


def test_validate_prints_what_a_sweep_file_runs(tmp_path):
    result = cabletrans("validate", write_sweep(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "sweep 'grid' of 8 runs over payload.mass (2), robots[*].cable.length (2); firmware with min-norm and qp" in result.stdout


def test_the_qp_holds_the_pair_where_the_safety_angle_puts_it(tmp_path):
    # Two robots held apart by the automatic hyperplane alone lean in from 35 deg until each
    # cable is the safety angle alpha from vertical: they settle 2 l sin(alpha) apart. This is
    # what the seed study's figure rests on (docs/sweep.md).
    path = write_sweep(tmp_path, allocations=["qp"], settle=3.0,
                       set={"duration": 4.0, "robots[*].hyperplanes": [], "controller.qp.hyperplanes": "auto"},
                       grid={"robots[*].cable.length": [0.5, 1.0], "controller.qp.safety_angle": [20.0]})
    table = run_plan(make_plan(path), tmp_path / "out", LocalExecutor(2), report=False).table
    for _, row in table.iterrows():
        length, alpha = row["robots[*].cable.length"], math.radians(row["controller.qp.safety_angle"])
        assert row["min_distance_settled_m"] == pytest.approx(2 * length * math.sin(alpha), rel=0.01)
        assert row["cable_angle_settled_deg"] == pytest.approx(20.0, abs=0.2)
        assert row["success"]


def tasks_of(tmp_path: Path, **fields) -> list:
    from cabletrans_cli.sweep.run import tasks

    path = write_sweep(tmp_path, **fields)
    return tasks(make_plan(path), Store(tmp_path / "out"), make_plan(path).runs)


def test_a_worker_past_the_time_limit_is_killed_and_replaced(tmp_path, monkeypatch):
    from dataclasses import replace

    import cabletrans_cli.sweep.local as local

    monkeypatch.setattr(local, "GRACE", 0.0)  # the hard limit at the run's own: the kill comes first
    first, second = tasks_of(tmp_path, grid={"payload.mass": [0.01]})
    rows = []
    local.LocalExecutor(1).run([replace(first, time_limit=0.001), second], rows.append)
    assert rows[0]["key"] == first.key and rows[0]["status"] == "timeout" and "the worker was killed" in rows[0]["error"]
    assert rows[1]["key"] == second.key and rows[1]["status"] == "completed"  # on a fresh worker


def test_a_worker_that_dies_has_its_run_recorded_as_crashed(tmp_path):
    import threading

    first, second = tasks_of(tmp_path, implementations=["python"], set={"duration": 20.0}, allocations=["qp"],
                             grid={"payload.mass": [0.01, 0.011]})
    executor = LocalExecutor(1)
    executor.start(2)
    pid = executor.pool[0].process.pid
    threading.Timer(0.5, os.kill, (pid, signal.SIGKILL)).start()
    rows = []
    executor.run([first, replace_duration(second, 1.0)], rows.append)
    assert rows[0]["status"] == "crashed" and "killed by signal 9" in rows[0]["error"]
    assert rows[1]["status"] == "completed"


def replace_duration(task, duration: float):
    from dataclasses import replace

    data = yaml.safe_load(task.spec_yaml)
    data["duration"] = duration
    return replace(task, spec_yaml=yaml.safe_dump(data, sort_keys=False))


def test_noise_seeds_draw_the_measurement_noise_anew(tmp_path):
    path = write_sweep(tmp_path, allocations=["qp"], seeds=[0, 1, 0 + 2], grid={},
                       set={"duration": 1.2, "sensing.mocap.noise": [0.002, 0.002, 0.002]})
    table = run_plan(make_plan(path), tmp_path / "out", LocalExecutor(2), report=False).table
    assert list(table["sensing.seed"]) == [0, 1, 2] and table["success"].all()
    # the robots see the payload through 2 mm of noise per axis: the median of |N(0, s^2 I_3)| is
    # 1.538 s, 3.08 mm (a 1.2 s run's sample of it), differently per seed
    seen = table["view_payload_error_mm"]
    assert list(seen) == pytest.approx([1.538 * 2.0] * 3, rel=0.2)
    assert table["error_rms_cm"].nunique() == 3
