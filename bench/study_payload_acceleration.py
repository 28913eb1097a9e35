"""The seed's finding on the payload's acceleration (Sec. IV-C), reproduced with sensing: what
each choice of `controller.payload_acceleration` does when the robots know the payload only
from 100 Hz motion capture over the radio.

Run from the repository root:

    python bench/study_payload_acceleration.py [--seeds 20] [--workers 2] [--json PATH]

Cases: the seed QP hover (experiments/paper_hover_qp.yaml) and the same team on a figure-8,
with the firmware's controllers (what flies) and the sensing of REALISTIC below, over N noise
seeds each: `reference`, `zero`, `estimated` without any filter (the payload's position
differenced twice), and `estimated` with both filters at the best of a small grid (searched
on both scenarios, 3 seeds each). A run holds
when it completes without a collision and the payload stays within HELD m of its reference at
every logged sample.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

from cabletrans_cli.config import resolve
from cabletrans_cli.log import read_log
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import parse_spec
from common import ROOT, command_line, machine, markdown_table, print_header

HELD = 0.1  # m: the largest tracking error of a run that holds
# 100 Hz motion capture as in the seed's lab; 0.5 mm of position noise per axis and 10 ms from
# capture to the host's send (a marker-based system's jitter and processing, assumed); 1 mm
# rounding (crazyflie-firmware's packed external positions are whole millimetres); 5 ms and
# 1 % loss on the radio (assumed); the on-board estimate with 1 mm, 0.01 m/s, 0.005 rad and
# 0.01 rad/s of noise (assumed, the order of the Kalman filter's own spread in a mocap lab)
REALISTIC = {
    "mocap": {"rate": 100, "latency": 0.01, "noise": [0.0005, 0.0005, 0.0005], "resolution": 0.001},
    "radio": {"delay": 0.005, "loss": 0.01},
    "estimate": {"position_noise": 0.001, "velocity_noise": 0.01, "attitude_noise": 0.005, "rate_noise": 0.01},
}
FIGURE8 = {"type": "figure8", "center": [0, 0, 0], "amplitude": [0.6, 0.3], "period": 10.0, "ramp": 3.0}
GRID = [(v, a) for v in (0.5, 0.7, 0.9, 0.95) for a in (0.0, 0.5, 0.9, 0.98)]  # (velocity, acceleration) filters


def spec(scenario: str, seed: int, acceleration: str, velocity_filter: float, acceleration_filter: float) -> dict:
    data = yaml.safe_load((ROOT / "experiments" / "paper_hover_qp.yaml").read_text())
    data["controller"].update(
        implementation="firmware",
        payload_acceleration=acceleration,
        payload_velocity_filter=velocity_filter,
        payload_acceleration_filter=acceleration_filter,
    )
    data["sensing"] = {"seed": seed, **REALISTIC}
    if scenario == "figure-8":
        data["reference"] = FIGURE8
        data["duration"] = 13.0
    return data


def run(case: tuple) -> dict:
    scenario, seed, acceleration, vf, af = case
    config = resolve(parse_spec(yaml.safe_dump(spec(scenario, seed, acceleration, vf, af)), source="study.yaml"))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "run.mcap"
        result = simulate(config, path)
        log = read_log(path)
        errors = [math.dist(s["position"], r["position"])
                  for (_, s), (_, r) in zip(log.messages("/payload/state"), log.messages("/payload/reference"))]
    worst = max(errors) if errors and all(math.isfinite(e) for e in errors) else math.inf
    held = result.status.name == "completed" and not result.collisions and worst <= HELD
    return {"scenario": scenario, "seed": seed, "acceleration": acceleration, "velocity_filter": vf,
            "acceleration_filter": af, "status": result.status.name, "held": held,
            "rms_error_m": result.rms_error, "worst_error_m": worst}


def choices(best: tuple[float, float]) -> list[tuple[str, str, float, float]]:
    """(label, payload_acceleration, velocity filter, acceleration filter)."""
    return [
        ("reference", "reference", 0.9, 0.0),
        ("zero", "zero", 0.9, 0.0),
        ("estimated, no filter", "estimated", 0.0, 0.0),
        (f"estimated, filters {best[0]} / {best[1]}", "estimated", *best),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    print_header(machine(), command_line())
    with ProcessPoolExecutor(args.workers) as pool:
        trial = list(pool.map(run, [(scenario, s, "estimated", v, a) for v, a in GRID
                                    for scenario in ("hover", "figure-8") for s in range(3)]))
        scores = {(v, a): [r for r in trial if (r["velocity_filter"], r["acceleration_filter"]) == (v, a)] for v, a in GRID}
        best = min(GRID, key=lambda k: (-sum(r["held"] for r in scores[k]), max(r["rms_error_m"] for r in scores[k])))
        cases = [(scenario, seed, acc, vf, af, label) for scenario in ("hover", "figure-8")
                 for label, acc, vf, af in choices(best) for seed in range(args.seeds)]
        runs = list(pool.map(run, [c[:5] for c in cases]))
    for r, c in zip(runs, cases):
        r["choice"] = c[5]
    rows = []
    for scenario in ("hover", "figure-8"):
        for label, *_ in choices(best):
            group = [r for r in runs if r["scenario"] == scenario and r["choice"] == label]
            held = [r for r in group if r["held"]]
            rms = f"{statistics.median([r['rms_error_m'] for r in held]) * 1000:.1f}" if held else "-"
            worst = statistics.median([r["worst_error_m"] for r in group]) * 1000
            rows.append(f"| {scenario} | {label} | {len(held)}/{len(group)} | {rms} | {_mm(worst)} |")
    print(f"grid on both (3 seeds each): best filters {best}")
    for (v, a), group in scores.items():
        print(f"  velocity {v} acceleration {a}: held {sum(r['held'] for r in group)}/{len(group)}, "
              f"rms {max(r['rms_error_m'] for r in group) * 1000:.1f} mm at worst")
    print()
    print(markdown_table("| scenario | payload_acceleration | held | median rms error of those held (mm) | median worst error (mm) |", rows))
    if args.json:
        args.json.write_text(json.dumps({"grid": [{**r} for r in trial], "runs": runs, "best": best}, indent=1))
    return 0


def _mm(x: float) -> str:
    return "diverged" if not math.isfinite(x) else f"{x:.1f}" if x < 1e4 else f"{x:.2g}"


if __name__ == "__main__":
    sys.exit(main())
