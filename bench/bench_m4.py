"""Cortex-M4 instructions of the firmware's allocation QP and payload tick, counted on an
STM32F405 under QEMU by the shared counter (m4count: one tick of a 1 GHz timer per guest
instruction, calibrated on kernels of known length).

Run from the repository root (needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and
qemu-system-arm; the counter is ../shared/tools/m4count, or the folder $M4COUNT names):

    python bench/bench_m4.py [--solves 2000] [--ticks 1000] [--teams 2 3 5 10]
                             [--rigid plate_figure8_qp bar_hover_qp] [--json PATH] [--check]

1. The seed example's QP (bench_firmware.py's problem: 2 robots, one given hyperplane each, F
   the payload weight plus a drifting perturbation), warm (the active set and its factor kept
   between solves, as the controller does) and cold, per solve (bench/firmware/m4_seed_qp.c).
2. One robot's whole payload tick, ct_payload_update with QP and automatic pairwise
   hyperplanes, for teams of 2, 3, 5 and 10: a closed-loop run of the team flying a figure-8 is
   recorded through the firmware's bindings (every robot's ct_input at every tick, the taut-cable
   physics), then every robot replays it on the M4 (bench/firmware/m4_tick.c): median, p99 and
   worst tick over all of them, and how often the active set changed.
3. The same for the shipped rigid-payload experiments (the payload's attitude loop, Eq. (3)
   with the QP's moment rows), recorded on the rigid-body physics.

Both drivers are built with the firmware Makefile's own flags for the Crazyflie. With --check,
exits 1 if the seed's warm solve takes more than 500 instructions (median), a tick more than
34,000 (10% of the 2 ms stabilizer tick at 168 MHz), or a tick's QP is reported infeasible
(ticks stopped by the QP's work bound, ctrlQp.work, fly their fallback and are counted).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from common import (ROOT, command_line, machine, markdown_table, print_header, ring_robots,
                    tool_version)

sys.path.insert(0, str(ROOT))  # run as a script from a checkout

from cabletrans_cli.config import Implementation, resolve  # noqa: E402
from cabletrans_cli.control.interface import Measurement  # noqa: E402
from cabletrans_cli.control.trajectory import make_trajectory  # noqa: E402
from cabletrans_cli.firmware.controllers import FirmwarePayloadController  # noqa: E402
from cabletrans_cli.firmware.native import ffi  # noqa: E402
from cabletrans_cli.inputs import load_config  # noqa: E402
from cabletrans_cli.physics import make_physics  # noqa: E402
from cabletrans_cli.spec import parse_spec  # noqa: E402
from cabletrans_cli.sweep.ring import ring_safety_angle  # noqa: E402

FIRMWARE = ROOT / "firmware"
DRIVERS = ROOT / "bench" / "firmware"
SEED_WARM_LIMIT = 500  # instructions, median warm solve: 100x fewer than OSQP's generated code
TICK_LIMIT = 34_000  # instructions, 10% of the 336,000 cycles of a 2 ms tick at 168 MHz
RESULT = re.compile(r"RESULT K=(\d+) insns_mean=([\d.]+) insns_median=(\d+) insns_min=(\d+) insns_max=(\d+)")


def counter() -> Path:
    folder = Path(os.environ.get("M4COUNT", ROOT.parent / "shared" / "tools" / "m4count"))
    if not (folder / "measure.sh").is_file():
        raise SystemExit(f"no instruction counter at {folder} (set M4COUNT to the m4count folder)")
    return folder


def makefile_flags() -> list[str]:
    """CFLAGS_COMMON and ARM_FLAGS of firmware/Makefile, as the Crazyflie build uses them
    (its include path made absolute; warnings left out: they are the build test's, and the
    counter's start-up code is not written for them)."""
    text = (FIRMWARE / "Makefile").read_text()
    flags = []
    for name in ("CFLAGS_COMMON", "ARM_FLAGS"):
        match = re.search(rf"^{name}\s*=\s*((?:.*\\\n)*.*)$", text, re.M)
        flags += match.group(1).replace("\\\n", " ").split()
    return [f"-I{FIRMWARE / f[2:]}" if f.startswith("-I") else f for f in flags if not f.startswith("-W")]


def count(sources: list[Path], calls: int, defines: dict, includes: list[Path]) -> dict:
    """The counter's figures for `calls` timed calls of bench_run, and the driver's own lines."""
    cmd = [str(counter() / "measure.sh"), "-k", str(calls), "--cflags", " ".join(makefile_flags())]
    for folder in includes:
        cmd += ["-I", str(folder)]
    for name, value in {**defines, "CALLS": calls}.items():
        cmd += ["-D", f"{name}={value}"]
    cmd += [str(s) for s in sources]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    match = RESULT.search(run.stdout)
    if run.returncode or not match:
        raise SystemExit(f"{shlex.join(cmd)} failed:\n{run.stdout[-2000:]}{run.stderr[-2000:]}")
    k, mean, median, low, high = match.groups()
    driver = {key: int(v) for line in run.stdout.splitlines() if line.startswith(("SEED ", "TICKS "))
              for key, v in re.findall(r"(\w+)=(\d+)", line)}
    return {"calls": int(k), "mean": float(mean), "median": int(median), "min": int(low), "max": int(high),
            "driver": driver}


def firmware_sources() -> list[Path]:
    return sorted((FIRMWARE / "src").glob("*.c"))


# ---------------------------------------------------------------------------------------------
# 1. the seed's QP


def seed_qp(args, build: Path) -> list[dict]:
    from bench_firmware import seed_problem, write_seed_header

    write_seed_header(seed_problem(), build / "seed_data.h")
    rows = []
    for start, warm in (("warm", 1), ("cold", 0)):
        row = count([DRIVERS / "m4_seed_qp.c", FIRMWARE / "src" / "qp.c", FIRMWARE / "src" / "wrench.c"],
                    args.solves, {"WARM": warm}, [FIRMWARE / "include", FIRMWARE / "src", DRIVERS, build])
        rows.append({"start": start, **row})
    return rows


# ---------------------------------------------------------------------------------------------
# 2. the payload tick over recorded runs


def team_config(n: int):
    """n robots 35 deg from vertical in a ring, QP with automatic hyperplanes (their safety angle
    holding the ring), flying a figure-8 of 0.3 m in 2 s: the pairs' hyperplanes turn with the
    team, rows come and go."""
    spec = {
        "name": f"m4_team_{n}",
        "payload": {"mass": 0.005 * n},
        "robots": ring_robots(n, 35.0),
        "controller": {"implementation": "firmware", "allocation": "qp",
                       "qp": {"hyperplanes": "auto", "safety_angle": ring_safety_angle(n, 35.0)}},
        "reference": {"type": "figure8", "amplitude": [0.3, 0.3], "period": 2.0},
    }
    return resolve(parse_spec(yaml.safe_dump(spec), source=f"team of {n}"))


def record(config, ticks: int, build: Path) -> dict:
    """Fly the team `ticks` control ticks with the firmware's controllers (through their
    bindings) on the taut-cable physics; write every robot's parameters and inputs."""
    n = len(config.robots)
    team, state = make_physics(config)
    controllers = [FirmwarePayloadController(config, i) for i in range(n)]
    trajectory = make_trajectory(config.reference)
    inputs: list[list[bytes]] = [[] for _ in range(n)]
    active = [None] * n
    changes = not_solved = 0
    for _ in range(ticks):
        reference = trajectory(state.t)
        team_positions = tuple(r.position for r in state.robots)
        motors = []
        for i, controller in enumerate(controllers):
            command, allocation = controller.update(state.t, Measurement(state.robots[i], state.payload, team_positions),
                                                    reference)
            inputs[i].append(bytes(ffi.buffer(controller.input)))
            warm = controller.state.warm
            rows = tuple(warm.rows[k] for k in range(warm.count))
            changes += active[i] is not None and rows != active[i]
            active[i] = rows
            not_solved += allocation.status != "solved"
            motors.append(command.motor_forces)
        state, _ = team.step(state, motors, config.physics_step, config.control_substeps)
    params, records = build / f"params_{config.name}.bin", build / f"inputs_{config.name}.bin"
    params.write_bytes(b"".join(bytes(ffi.buffer(c.params)) for c in controllers))
    records.write_bytes(b"".join(b for robot in inputs for b in robot))
    return {"params": params, "inputs": records, "active_set_changes": changes, "host_not_solved": not_solved,
            "qp_rows": controllers[0].state.qp.rows}


def ticks(args, build: Path) -> list[dict]:
    rows = []
    configs = [team_config(n) for n in args.teams]
    configs += [load_config(ROOT / "experiments" / f"{name}.yaml", implementation=Implementation.firmware)
                for name in args.rigid]
    for config in configs:
        n = len(config.robots)
        run = record(config, args.ticks, build)
        row = count([DRIVERS / "m4_tick.c", *firmware_sources()], n * args.ticks,
                    {"PARAMS": f'"{run.pop("params")}"', "INPUTS": f'"{run.pop("inputs")}"', "TICKS": args.ticks,
                     "PARAMS_SIZE": ffi.sizeof("ct_params"), "INPUT_SIZE": ffi.sizeof("ct_input")},
                    [FIRMWARE / "include", FIRMWARE / "src"])
        # the driver's spans are the counter's figures plus one constant: taken from the
        # minimum, checked on the median and the maximum
        spans = row["driver"]
        offset = spans["min"] - row["min"]
        if (spans["median"] - offset, spans["max"] - offset) != (row["median"], row["max"]):
            raise SystemExit(f"{config.name}: the driver's spans do not match the counter's ({spans}, {row})")
        row["p99"] = spans["p99"] - offset
        rows.append({"run": config.name, "robots": n, **row, **run})
    return rows


# ---------------------------------------------------------------------------------------------
# report


def seed_table(rows: list[dict]) -> str:
    return markdown_table(
        "| seed QP | solves | median | mean | min | max | solved | iterations, max |",
        (f"| {r['start']} | {r['calls']} | {r['median']} | {r['mean']:.0f} | {r['min']} | {r['max']} | "
         f"{r['driver']['solved']} | {r['driver']['iterations_max']} |" for r in rows),
    )


def tick_table(rows: list[dict]) -> str:
    return markdown_table(
        "| run | robots | QP rows | ticks | median | p99 | max | max, % of 2 ms | active-set changes | "
        "solved | stopped by the work bound | fallbacks | iterations, max |",
        (f"| {r['run']} | {r['robots']} | {r['qp_rows']} | {r['calls']} | {r['median']} | {r['p99']} | {r['max']} | "
         f"{100.0 * r['max'] / 336_000:.1f} | {r['active_set_changes']} | {r['driver']['solved']} | "
         f"{r['calls'] - r['driver']['solved'] - r['driver']['infeasible']} | {r['driver']['fallbacks']} | "
         f"{r['driver']['iterations_max']} |" for r in rows),
    )


def failures(seed: list[dict], teams: list[dict]) -> list[str]:
    out = []
    warm = next(r for r in seed if r["start"] == "warm")
    if warm["median"] > SEED_WARM_LIMIT:
        out.append(f"the seed's warm QP takes {warm['median']} instructions (median), over {SEED_WARM_LIMIT}")
    for r in seed:
        if r["driver"]["solved"] != r["calls"]:
            out.append(f"the seed's {r['start']} QP failed {r['calls'] - r['driver']['solved']} solves")
    for r in teams:
        if r["max"] > TICK_LIMIT:
            out.append(f"a tick of {r['run']} takes {r['max']} instructions, over {TICK_LIMIT}")
        if r["driver"]["infeasible"]:
            out.append(f"{r['driver']['infeasible']} ticks of {r['run']} were reported infeasible")
    return out


def tools() -> dict:
    return {"arm_gcc": tool_version(["arm-none-eabi-gcc", "--version"]),
            "qemu": tool_version(["qemu-system-arm", "--version"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--solves", type=int, default=2000, help="timed seed QP solves per start")
    parser.add_argument("--ticks", type=int, default=1000, help="recorded control ticks per team")
    parser.add_argument("--teams", type=int, nargs="*", default=[2, 3, 5, 10])
    parser.add_argument("--rigid", nargs="*", default=["plate_figure8_qp", "bar_hover_qp"],
                        help="shipped rigid-payload experiments (experiments/NAME.yaml) to replay")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--check", action="store_true", help="exit 1 when a bound is broken")
    args = parser.parse_args(argv)
    if args.solves < 1 or args.ticks < 1 or any(not 2 <= n <= 10 for n in args.teams):
        parser.error("--solves and --ticks take 1 or more, --teams 2 to 10")
    if max(args.teams, default=0) * args.ticks > 20_000:
        parser.error("the counter times at most 20,000 calls: teams x ticks must stay within it")
    info = machine(**tools())
    print_header(info, command_line(), f"{info['arm_gcc']}, {info['qemu']}, ")
    print(f"flags: {' '.join(makefile_flags())}\n")
    with tempfile.TemporaryDirectory() as folder:
        build = Path(folder)
        seed = seed_qp(args, build)
        teams = ticks(args, build)
    print(seed_table(seed))
    print()
    print(tick_table(teams))
    problems = failures(seed, teams)
    for problem in problems:
        print(f"FAIL: {problem}")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "seed_qp": seed, "ticks": teams}, indent=1))
    return 1 if args.check and problems else 0


if __name__ == "__main__":
    sys.exit(main())
