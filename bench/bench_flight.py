"""Speed of the seed's whole flight on the hybrid (MuJoCo) physics: wall time and real-time factor.

Run from the repository root:

    python bench/bench_flight.py [--repeat 3] [--json PATH]

Cases: experiments/paper_flight_qp.yaml and paper_flight_baseline.yaml (payload and robots on
the floor, takeoff, taut cables, the payload controller's hover at 0.4 m, landing) with the
Python controllers and with the C firmware controllers through the bindings, each as a user
runs it (MCAP log at the spec's rate, Foxglove scene included) and the QP flight again with
logging cut to 1 Hz to show the logging share; and experiments/plate_lift_qp.yaml (a rigid
plate lifted from the floor to a tilted hover, Python controllers). Every run writes its log to a temporary folder.
The headline is the best of N repeats, the median is next to it.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from cabletrans_cli.config import resolve
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import load_spec, with_overrides
from common import ROOT, best_and_median, command_line, machine, markdown_table, print_header

EXPERIMENTS = ROOT / "experiments"
TARGETS = {"python": 20.0, "firmware": 50.0}  # real-time factors the flight should reach


@dataclass
class Case:
    name: str
    spec: str
    implementation: str
    log_rate: float | None = None  # None: the spec's
    runs: list[dict] = field(default_factory=list)

    def config(self):
        exp = with_overrides(load_spec(EXPERIMENTS / self.spec), implementation=self.implementation)
        if self.log_rate is not None:
            exp = exp.model_copy(update={"log_rate": self.log_rate})
        return resolve(exp)


def cases() -> list[Case]:
    out = []
    for implementation in ("python", "firmware"):
        out.append(Case(f"QP flight, {implementation}", "paper_flight_qp.yaml", implementation))
        out.append(Case(f"QP flight, {implementation}, log at 1 Hz", "paper_flight_qp.yaml", implementation, 1.0))
        out.append(Case(f"baseline flight, {implementation}", "paper_flight_baseline.yaml", implementation))
    out.append(Case("plate lift, python", "plate_lift_qp.yaml", "python"))  # a rigid payload: Python only
    return out


def run_once(case: Case, config, folder: Path) -> dict:
    log_path = folder / f"{case.spec}_{case.implementation}_{case.log_rate}.mcap"
    start = time.perf_counter()
    result = simulate(config, log_path)
    return {
        "status": result.status.name,
        "message": result.message,
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,  # the loop; the outer time adds setup and closing the log
        "total_time_s": time.perf_counter() - start,
        "control_ticks": round(result.sim_time * config.controller.rate),
        "log_bytes": log_path.stat().st_size,
    }


def summarise(case: Case) -> dict:
    walls = [r["wall_time_s"] for r in case.runs]
    sim = case.runs[0]["sim_time_s"]
    best, median = best_and_median(walls)
    return {
        "case": case.name,
        "implementation": case.implementation,
        "spec": case.spec,
        "sim_time_s": sim,
        "wall_best_s": best,
        "wall_median_s": median,
        "rtf_best": sim / best,
        "rtf_median": sim / median,
        "us_per_tick_best": 1e6 * best / case.runs[0]["control_ticks"],
        "log_mb": case.runs[0]["log_bytes"] / 1e6,
        "statuses": sorted({r["status"] for r in case.runs}),
        "runs": case.runs,
    }


def table(rows: list[dict]) -> str:
    head = (
        "| case | simulated (s) | wall best (s) | wall median (s) | RTF best | RTF median "
        "| us per control tick (best) | log (MB) | status |"
    )
    lines = [
        f"| {r['case']} | {r['sim_time_s']:.2f} | {r['wall_best_s']:.3f} | {r['wall_median_s']:.3f} "
        f"| {r['rtf_best']:.1f} | {r['rtf_median']:.1f} | {r['us_per_tick_best']:.0f} | {r['log_mb']:.2f} "
        f"| {', '.join(r['statuses'])} |"
        for r in rows
    ]
    return markdown_table(head, lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (default 3)")
    parser.add_argument("--json", type=Path, help="also write the results as JSON here")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")

    info = machine()
    command = command_line()
    print_header(info, command)
    todo = [(case, case.config()) for case in cases()]
    with tempfile.TemporaryDirectory(prefix="cabletrans-bench-") as tmp:
        folder = Path(tmp)
        # untimed warm-up: MuJoCo's model compile, lazy imports, first-touch costs
        for case, config in todo[:2]:
            run_once(case, config, folder)
        # round-robin, so a burst of background load hits every case alike
        for k in range(args.repeat):
            for case, config in todo:
                case.runs.append(run_once(case, config, folder))
            print(f"repeat {k + 1}/{args.repeat} done", file=sys.stderr)

    rows = [summarise(case) for case, _ in todo]
    print(f"Seed flight on the hybrid physics, best and median of {args.repeat} runs:")
    print()
    print(table(rows))
    print()
    for r in rows:
        target = TARGETS[r["implementation"]]
        if r["case"].endswith(r["implementation"]) and r["spec"].startswith("paper_"):  # the seed's, as a user runs it
            verdict = "meets" if r["rtf_best"] >= target else "below"
            print(f"{r['case']}: {r['rtf_best']:.1f}x real time, {verdict} the {target:g}x target")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "command": command, "cases": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
