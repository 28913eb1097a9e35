"""Sweep throughput: runs per minute of `cabletrans sweep` on 1 and 2 local workers for the seed
example, and the cost per run against a bare `cabletrans sim` of the same specs.

Run from the repository root:

    python bench/bench_sweep.py [--runs 24] [--repeat 3] [--duration 10] [--implementation python] [--json PATH]

The sweep is the seed example (`experiments/paper_hover_qp.yaml`, as it is: Python controllers,
10 s) with min-norm against QP, over `--runs / 2` payload masses from 9 to 11 g. Each worker
count runs it into a fresh folder (the default `logs: failures`: min-norm's collided runs keep
their logs), timed from the call to the last result: the workers' start is included. The worker
counts alternate, `--repeat` times each; the best (least disturbed) repeat is the headline, the
median next to it.

Per-run cost: the same specs each as `python -m cabletrans_cli sim SPEC --out LOG` (what a shell
loop over sim does: interpreter, imports, simulation and log), and each simulated in this
process (`sim.simulate`, imports done), and then its log read back into the report's metrics
(what a sweep's run does besides simulating). The sweep's run on one worker is compared with
the command, its steady rate (from its first result to its last) with the in-process times. Exits 1 when
2 workers are below 1.8x the runs per minute of one, or a sweep's run costs more than 1.1x a
bare `cabletrans sim`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from cabletrans_cli.config import resolve
from cabletrans_cli.report.frames import load_run
from cabletrans_cli.report.metrics import run_metrics
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import parse_spec
from cabletrans_cli.sweep import make_plan, run_plan
from cabletrans_cli.sweep.local import LocalExecutor
from common import ROOT, command_line, machine, markdown_table, print_header

SEED = ROOT / "experiments" / "paper_hover_qp.yaml"


def sweep_file(folder: Path, runs: int, duration: float, implementation: str) -> Path:
    masses = [round(0.009 + 0.002 * k / max(1, runs // 2 - 1), 6) for k in range(runs // 2)]
    data = {"base": str(SEED), "name": "bench_sweep", "set": {"duration": duration},
            "grid": {"payload.mass": masses}, "implementations": [implementation]}
    path = folder / "bench_sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def timed_sweep(path: Path, folder: Path, workers: int) -> dict:
    stamps: list[float] = []
    start = time.perf_counter()
    result = run_plan(make_plan(path), folder, LocalExecutor(workers),
                      progress=lambda done, total: stamps.append(time.perf_counter()), report=False)
    wall = time.perf_counter() - start
    n = len(result.table)
    results = stamps[1:]  # the first call is the start
    steady = (results[-1] - results[0]) / (n - 1) if n > 1 else float("nan")
    assert (result.table["status"] == "completed").all(), result.table[["status", "error"]]
    return {"workers": workers, "runs": n, "wall_s": wall, "runs_per_min": 60 * n / wall,
            "per_run_s": wall / n, "steady_per_run_s": steady}


def bare_sims(plan, folder: Path) -> dict:
    cli, inproc, metrics = [], [], []
    for k, run in enumerate(plan.runs):
        spec = folder / f"run{k}.yaml"
        spec.write_text(run.spec_yaml)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cabletrans_cli", "sim", str(spec), "--out", str(folder / f"cli{k}.mcap")],
                       check=False, capture_output=True, cwd=folder)
        cli.append(time.perf_counter() - start)
        config = resolve(parse_spec(run.spec_yaml))
        start = time.perf_counter()
        simulate(config, folder / f"inproc{k}.mcap")
        inproc.append(time.perf_counter() - start)
        start = time.perf_counter()
        run_metrics(load_run(folder / f"inproc{k}.mcap"), run.settle)
        metrics.append(time.perf_counter() - start)
    return {"cli_per_run_s": statistics.fmean(cli), "simulate_per_run_s": statistics.fmean(inproc),
            "metrics_per_run_s": statistics.fmean(metrics)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=24, help="runs of the sweep (even: min-norm and QP per mass)")
    parser.add_argument("--repeat", type=int, default=3, help="sweeps per worker count")
    parser.add_argument("--duration", type=float, default=10.0, help="s simulated per run")
    parser.add_argument("--implementation", default="python", choices=["python", "firmware"])
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    info = machine()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = sweep_file(tmp, args.runs, args.duration, args.implementation)
        repeats: dict[int, list[dict]] = {1: [], 2: []}
        for k in range(args.repeat):
            for w in (1, 2):
                repeats[w].append(timed_sweep(path, tmp / f"w{w}-{k}", w))
        bare = bare_sims(make_plan(path), tmp)
    sweeps = []
    for w, runs in repeats.items():
        best = max(runs, key=lambda r: r["runs_per_min"])
        sweeps.append({**best, "median_runs_per_min": statistics.median(r["runs_per_min"] for r in runs),
                       "steady_per_run_s": min(r["steady_per_run_s"] for r in runs)})
    one, two = sweeps
    speedup = two["runs_per_min"] / one["runs_per_min"]
    vs_cli = one["per_run_s"] / bare["cli_per_run_s"]
    vs_floor = one["steady_per_run_s"] / bare["simulate_per_run_s"]
    print_header(info, command_line())
    print(markdown_table(
        "| workers | runs | wall (s), best | runs/min, best | runs/min, median | s per run, best | s per run, steady |",
        [f"| {s['workers']} | {s['runs']} | {s['wall_s']:.2f} | {s['runs_per_min']:.1f} | {s['median_runs_per_min']:.1f} | "
         f"{s['per_run_s']:.3f} | {s['steady_per_run_s']:.3f} |" for s in sweeps]))
    print()
    print(f"2 workers: {speedup:.2f}x the runs per minute of 1 (target at least 1.8x)")
    print(f"bare `cabletrans sim` per run: {bare['cli_per_run_s']:.3f} s; sweep on 1 worker: {one['per_run_s']:.3f} s "
          f"= {vs_cli:.2f}x (target at most 1.10x)")
    floor = bare["simulate_per_run_s"] + bare["metrics_per_run_s"]
    print(f"simulate() alone per run: {bare['simulate_per_run_s']:.3f} s; the sweep's steady run: "
          f"{one['steady_per_run_s']:.3f} s = {vs_floor:.2f}x")
    print(f"simulate() + the report's metrics (the log read back) per run: {floor:.3f} s; the sweep's steady run "
          f"= {one['steady_per_run_s'] / floor:.2f}x (the runner's own cost per run)")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "sweeps": sweeps, "repeats": repeats, "bare": bare, "speedup": speedup,
                                         "vs_cli": vs_cli, "vs_simulate": vs_floor,
                                         "vs_simulate_and_metrics": one["steady_per_run_s"] / floor}, indent=1))
    return 0 if speedup >= 1.8 and vs_cli <= 1.10 else 1


if __name__ == "__main__":
    sys.exit(main())
