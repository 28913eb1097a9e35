"""Speed of the simulator on the figures the speed work is held to, side by side with another
checkout (the previous implementation), in one run: this machine is noisy, so the ratios
between the two, taken alternately, are the figures to trust.

Run from the repository root:

    python bench/bench_speed.py [--against DIR] [--rounds 3] [--json PATH] [--where]

DIR is another checkout of cabletrans with its extension built (e.g. a `git worktree` of the
previous revision and `python setup.py build_ext --inplace` in it). Cases: the seed hover
(experiments/paper_hover_qp.yaml, paper_hover_baseline.yaml) with the firmware's and the
Python controllers, 10 robots with automatic hyperplanes (QP), and the firmware's cost per
robot from 2 to 10. Each round runs every case once in each checkout, in a fresh process.

--where adds, for the cases with the Python controllers, where their time goes per simulated
second (this checkout, one run each): the loop, the controllers, and OSQP's own time as OSQP
reports it (solve, matrix update, polish): the floor the Python reference implementation sets.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from pathlib import Path

import yaml

from common import ROOT, command_line, machine, markdown_table, print_header, ring_robots

sys.path.insert(0, str(ROOT))  # this checkout's: the runs it measures start their own
from cabletrans_cli.sweep.ring import ring_safety_angle  # noqa: E402

FROM_VERTICAL = 35.0  # deg, the seed example's cable angle
MASS_PER_ROBOT = 0.005  # kg


def team(n: int, implementation: str, duration: float) -> dict:
    """n robots in a ring under a payload at hover, QP with automatic hyperplanes whose safety
    angle holds the ring."""
    return {
        "name": f"team_{n}",
        "duration": duration,
        "payload": {"mass": MASS_PER_ROBOT * n},
        "robots": ring_robots(n, FROM_VERTICAL),
        "controller": {"implementation": implementation, "allocation": "qp",
                       "qp": {"hyperplanes": "auto", "safety_angle": ring_safety_angle(n, FROM_VERTICAL)}},
        "reference": {"type": "hover", "position": [0, 0, 0]},
    }


def seed(name: str, implementation: str) -> dict:
    data = yaml.safe_load((ROOT / "experiments" / name).read_text())
    data["controller"]["implementation"] = implementation
    return data


def cases() -> list[tuple[str, dict]]:
    out = [
        ("seed QP, firmware", seed("paper_hover_qp.yaml", "firmware")),
        ("seed min-norm, Python", seed("paper_hover_baseline.yaml", "python")),
        ("seed QP, Python", seed("paper_hover_qp.yaml", "python")),
        ("10 robots QP, firmware", team(10, "firmware", 10.0)),
        ("10 robots QP, Python", team(10, "python", 2.0)),
    ]
    out += [(f"{n} robots QP, firmware", team(n, "firmware", 10.0)) for n in (2, 5)]
    return out


# Runs in a fresh process inside the checkout it measures, with only the public entry points
# (spec text -> resolve -> simulate), so an older checkout runs it as well.
CHILD = r"""
import json, sys, tempfile
from pathlib import Path
from cabletrans_cli.config import resolve
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import parse_spec
import yaml
out = {}
with tempfile.TemporaryDirectory() as folder:
    for name, data in json.loads(sys.stdin.read()):
        config = resolve(parse_spec(yaml.safe_dump(data), source="bench.yaml"))
        result = simulate(config, Path(folder) / "run.mcap")
        out[name] = {"rtf": result.real_time_factor, "status": result.status.name, "ticks": round(result.sim_time * 500)}
print(json.dumps(out))
"""


def measure(checkout: Path, todo: list[tuple[str, dict]]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    run = subprocess.run([sys.executable, "-c", CHILD], input=json.dumps(todo), cwd=checkout, env=env,
                         capture_output=True, text=True, timeout=3600)
    if run.returncode:
        raise SystemExit(f"{checkout}: {run.stderr.strip().splitlines()[-1]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def where_the_time_goes(todo: list[tuple[str, dict]]) -> str:
    import tempfile
    import time

    sys.path.insert(0, str(ROOT))
    from cabletrans_cli.config import resolve
    from cabletrans_cli.control.allocation import QpAllocator
    from cabletrans_cli.controllers import ControllerTeam
    from cabletrans_cli.sim import simulate
    from cabletrans_cli.spec import parse_spec

    spent = {}
    allocate, update = QpAllocator.allocate, ControllerTeam.update

    def timed_allocate(self, *args):
        out = allocate(self, *args)
        info = self._core.info
        spent["osqp"] += info.solve_time + info.update_time + info.polish_time
        spent["solves"] += 1
        return out

    def timed_update(self, *args, **kwargs):
        start = time.perf_counter()
        out = update(self, *args, **kwargs)
        spent["controllers"] += time.perf_counter() - start
        return out

    rows = []
    QpAllocator.allocate, ControllerTeam.update = timed_allocate, timed_update
    try:
        for name, data in todo:
            if "Python" not in name:
                continue
            spent.update(osqp=0.0, solves=0, controllers=0.0)
            config = resolve(parse_spec(yaml.safe_dump(data), source="bench.yaml"))
            with tempfile.TemporaryDirectory() as folder:
                result = simulate(config, Path(folder) / "run.mcap")
            per = 1e3 / result.sim_time  # ms per simulated second
            loop, osqp = result.wall_time * per, spent["osqp"] * per
            rows.append(f"| {name} | {loop:.1f} | {spent['controllers'] * per:.1f} | {osqp:.1f} | "
                        f"{spent['solves'] / result.sim_time:.0f} | {1e3 / osqp if osqp else math.inf:.1f} |")
    finally:
        QpAllocator.allocate, ControllerTeam.update = allocate, update
    return markdown_table("| case | loop (ms / sim s) | controllers (ms / sim s) | OSQP's own (ms / sim s) | "
                          "QP solves / sim s | RTF at most, OSQP alone |", rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--against", type=Path, help="another checkout to measure alternately")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--where", action="store_true", help="where the Python controllers' time goes")
    args = parser.parse_args()
    print_header(machine(), command_line())
    todo = cases()
    trees = {"this": ROOT} | ({"against": args.against.resolve()} if args.against else {})
    runs: dict[str, dict[str, list[float]]] = {tree: {name: [] for name, _ in todo} for tree in trees}
    for _ in range(args.rounds):
        for tree, path in trees.items():
            for name, result in measure(path, todo).items():
                runs[tree][name].append(result["rtf"])
    head = "| case | RTF best | RTF median |" + (" previous best | previous median | median ratio |" if args.against else "")
    rows = []
    for name, _ in todo:
        now = runs["this"][name]
        row = f"| {name} | {max(now):.2f} | {statistics.median(now):.2f} |"
        if args.against:
            before = runs["against"][name]
            ratio = statistics.median(now) / statistics.median(before)
            row += f" {max(before):.2f} | {statistics.median(before):.2f} | {ratio:.2f} |"
        rows.append(row)
    print(markdown_table(head, rows))
    # the cost of one robot-second at 2, 5 and 10 robots (firmware): linear when constant
    per_robot = {n: 1.0 / (n * statistics.median(runs["this"][f"{n} robots QP, firmware"])) for n in (2, 5, 10)}
    print("\nfirmware, wall s per simulated robot-second: " + ", ".join(f"{n}: {c * 1e3:.2f} ms" for n, c in per_robot.items())
          + f"; 10 against 2 robots: {per_robot[10] / per_robot[2]:.2f}x per robot")
    if args.where:
        print("\n" + where_the_time_goes(todo))
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
