"""Simulation speed of the Python controller: wall time and real-time factor.

Run from the repository root:

    python bench/bench_sim.py [--repeat 5] [--duration 10] [--json PATH]

Cases:
  * the seed example experiments/paper_hover_baseline.yaml as a user runs it (MCAP log at the
    spec's log rate), and the same with logging cut to 1 Hz to show the logging share;
  * teams of n = 2, 4, 8 robots built from the seed example, to show how the cost scales;
  * rigid payloads: experiments/plate_hover_qp.yaml and the bar's baseline and QP, with the
    Python controllers and with the firmware's.

Every run writes its MCAP log to a temporary folder: logging is part of what a user pays.
The headline is the best of N repeats (least disturbed by other processes on the machine);
the median is reported next to it.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from cabletrans_cli.config import resolve
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import load_spec, parse_spec
from common import (
    CABLE_LENGTH, MASS_PER_ROBOT, ROOT, best_and_median, command_line, machine, markdown_table,
    print_header, ring_robots,
)

SEED = ROOT / "experiments" / "paper_hover_baseline.yaml"
TEAM_SIZES = (2, 4, 8)
FROM_VERTICAL = 35.0  # deg, the seed example's cable angle


@dataclass
class Case:
    name: str
    exp: object  # validated Experiment (the spec, so cases can change it)
    runs: list[dict] = field(default_factory=list)

    @property
    def robots(self) -> int:
        return len(self.exp.robots)


def seed_cases(duration: float) -> list[Case]:
    exp = _with(load_spec(SEED), duration=duration)
    return [
        Case("seed, log at spec rate", exp),
        Case("seed, log at 1 Hz", _with(exp, log_rate=1.0)),
    ]


def team_spec(seed, n: int, duration: float):
    """n robots evenly spaced in azimuth around a payload hovering at the origin."""
    data = seed.model_dump(mode="json")
    template = {k: v for k, v in data["robots"][0].items() if k not in ("name", "cable", "position")}
    robots = ring_robots(n, FROM_VERTICAL, **template)
    data.update(
        name=f"hover_team_{n}",
        duration=duration,
        robots=robots,
        payload={"mass": MASS_PER_ROBOT * n, "position": [0, 0, 0], "velocity": [0, 0, 0]},
        reference={"type": "hover", "position": [0, 0, 0]},
    )
    # through the public parser, so the team specs get the same validation as a user's file
    return parse_spec(yaml.safe_dump(data, sort_keys=False), source=f"team of {n}")


def scaling_cases(duration: float) -> list[Case]:
    seed = load_spec(SEED)
    return [Case(f"team of {n}", team_spec(seed, n, duration)) for n in TEAM_SIZES]


RIGID = ("plate_hover_qp.yaml", "bar_hover_baseline.yaml", "bar_hover_qp.yaml")


def rigid_cases(duration: float) -> list[Case]:
    """Each shipped rigid experiment with the Python controllers and with the firmware's."""
    cases = []
    for name in RIGID:
        exp = _with(load_spec(ROOT / "experiments" / name), duration=duration)
        controller = {**exp.model_dump(mode="json").get("controller", {}), "implementation": "firmware"}
        cases += [Case(name.removesuffix(".yaml"), exp),
                  Case(f"{name.removesuffix('.yaml')}, firmware", _with(exp, controller=controller))]
    return cases


def _with(exp, **changes):
    data = exp.model_dump(mode="json")
    data.update(changes)
    return parse_spec(yaml.safe_dump(data, sort_keys=False), source=exp.name)


def run_once(case: Case, folder: Path) -> dict:
    log_path = folder / f"{case.exp.name}_{case.robots}_{int(case.exp.log_rate)}.mcap"
    start = time.perf_counter()
    result = simulate(resolve(case.exp), log_path)
    # RunResult.wall_time covers the loop; the outer time adds team setup and closing the log
    total = time.perf_counter() - start
    return {
        "status": result.status.name,
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "total_time_s": total,
        "log_bytes": log_path.stat().st_size,
        "collisions": len(result.collisions),
    }


def summarise(case: Case) -> dict:
    walls = [r["wall_time_s"] for r in case.runs]
    totals = [r["total_time_s"] for r in case.runs]
    sim = case.runs[0]["sim_time_s"]
    best, median = best_and_median(walls)
    return {
        "case": case.name,
        "robots": case.robots,
        "log_rate_hz": case.exp.log_rate,
        "control_rate_hz": case.exp.control_rate,
        "physics_step_s": case.exp.physics_step,
        "sim_time_s": sim,
        "wall_best_s": best,
        "wall_median_s": median,
        "total_best_s": min(totals),
        "rtf_best": sim / best,
        "rtf_median": sim / median,
        "ms_per_sim_s_best": 1e3 * best / sim,
        "ms_per_sim_s_median": 1e3 * median / sim,
        "log_mb": case.runs[0]["log_bytes"] / 1e6,
        "statuses": sorted({r["status"] for r in case.runs}),
        "completed": all(r["status"] == Outcome.completed.name for r in case.runs),
        "collisions": case.runs[0]["collisions"],
        "runs": case.runs,
    }


def _fit(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Slope and intercept of the least-squares line (cost = fixed part + per-robot part)."""
    if len(xs) < 2:
        return math.nan, math.nan
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    return slope, my - slope * mx


def table(rows: list[dict]) -> str:
    head = (
        "| case | robots | log rate (Hz) | simulated (s) | wall best (s) | wall median (s) "
        "| RTF best | RTF median | ms / sim s (best) | ms / sim s per robot | log (MB) | status |"
    )
    lines = []
    for r in rows:
        status = "completed" if r["completed"] else ", ".join(r["statuses"])
        # min-norm drives every robot above the payload; on_collision: continue keeps it running
        if r["collisions"]:
            status += f" ({r['collisions']} collision{'s' if r['collisions'] > 1 else ''})"
        lines.append(
            f"| {r['case']} | {r['robots']} | {r['log_rate_hz']:g} | {r['sim_time_s']:.1f} "
            f"| {r['wall_best_s']:.3f} | {r['wall_median_s']:.3f} "
            f"| {r['rtf_best']:.1f} | {r['rtf_median']:.1f} "
            f"| {r['ms_per_sim_s_best']:.1f} | {r['ms_per_sim_s_best'] / r['robots']:.1f} "
            f"| {r['log_mb']:.2f} | {status} |"
        )
    return markdown_table(head, lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per case (default 5)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--json", type=Path, help="also write the results as JSON here")
    args = parser.parse_args(argv)
    # shorter runs are dominated by timer resolution and setup, not by the loop
    if args.repeat < 1 or not args.duration >= 0.1:
        parser.error("--repeat must be at least 1 and --duration at least 0.1 s")

    info = machine()
    command = command_line()
    print_header(info, command)

    seed, scaling, rigid = seed_cases(args.duration), scaling_cases(args.duration), rigid_cases(args.duration)
    cases = seed + scaling + rigid
    with tempfile.TemporaryDirectory(prefix="cabletrans-bench-") as tmp:
        folder = Path(tmp)
        # untimed warm-up so lazy imports and first-touch costs do not land in run 1
        simulate(resolve(_with(cases[0].exp, duration=0.2)), folder / "warmup.mcap")
        # round-robin over the cases, so a burst of background load hits every case alike
        for k in range(args.repeat):
            for case in cases:
                case.runs.append(run_once(case, folder))
            print(f"repeat {k + 1}/{args.repeat} done", file=sys.stderr)

    seed_rows = [summarise(c) for c in seed]
    scaling_rows = [summarise(c) for c in scaling]
    share = 1.0 - seed_rows[1]["wall_best_s"] / seed_rows[0]["wall_best_s"]
    print(f"Seed example ({SEED.relative_to(ROOT)}), best and median of {args.repeat} runs:")
    print()
    print(table(seed_rows))
    print()
    extra = seed_rows[0]["ms_per_sim_s_best"] - seed_rows[1]["ms_per_sim_s_best"]
    print(
        f"logging at {seed_rows[0]['log_rate_hz']:g} Hz instead of 1 Hz: {extra:+.1f} ms per "
        f"simulated second, {100 * share:+.1f}% of the wall time "
        f"(best runs; below a few % is within noise)"
    )
    print()
    print(
        f"Scaling: n robots at {FROM_VERTICAL:g} deg from vertical on {CABLE_LENGTH:g} m cables, "
        f"{1e3 * MASS_PER_ROBOT:g} g of payload per robot, hover at the origin:"
    )
    print()
    print(table(scaling_rows))
    print()
    slope, intercept = _fit(
        [r["robots"] for r in scaling_rows], [r["ms_per_sim_s_best"] for r in scaling_rows]
    )
    print(
        f"least-squares line through the best runs: {intercept:.1f} ms + {slope:.1f} ms per robot, "
        f"per simulated second"
    )
    print()
    rigid_rows = [summarise(c) for c in rigid]
    print("Rigid payloads (the shipped experiments; the rigid-body model's C step):")
    print()
    print(table(rigid_rows))
    print()
    setup = max(r["total_best_s"] - r["wall_best_s"] for r in seed_rows + scaling_rows + rigid_rows)
    print(
        f"setup + log finalisation outside RunResult.wall_time: "
        f"at most {1e3 * setup:.0f} ms per run"
    )
    ok = all(r["completed"] for r in seed_rows + scaling_rows + rigid_rows)
    print(f"all runs completed: {'yes' if ok else 'NO'}")

    if args.json is not None:
        report = {
            "date": time.strftime("%Y-%m-%d"),
            "command": command,
            "machine": info,
            "repeat": args.repeat,
            "duration_s": args.duration,
            "logging_share": share,
            "scaling_fit_ms_per_sim_s": {"fixed": intercept, "per_robot": slope},
            "seed": seed_rows,
            "scaling": scaling_rows,
            "rigid": rigid_rows,
        }
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
