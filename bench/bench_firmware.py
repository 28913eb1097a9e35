"""Per-solve and per-tick cost of the C firmware: its allocation QP against OSQP's generated code,
and the whole controller tick against the Python controller.

Run from the repository root (needs gcc and valgrind):

    python bench/bench_firmware.py [--solves 100000] [--ticks 20000] [--python-ticks 2000] [--json PATH]

1. The seed example's QP (experiments/paper_hover_qp.yaml: 2 robots, F = the payload weight
   plus a drifting perturbation per solve, one fixed hyperplane per robot), solved in one run
   by the firmware's ct_qp_solve (bench/firmware/qp_driver.c) and by the C code OSQP generates
   for the same problem with the seed firmware's settings (bench/firmware/osqp_driver.c), warm
   and cold started; OSQP also with eps 1e-6, the accuracy the controller checks, for
   comparison. Both drivers are plain `gcc -O2` builds; OSQP's code is generated into a
   temporary folder, never into the repository.
2. One robot's full controller tick (ct_payload_update, QP with automatic pairwise
   hyperplanes) for n = 2..10 robots in a C driver (bench/firmware/tick_driver.c), next to the
   same controller through its Python bindings and the Python controller (OSQP); and the same
   ticks' QP alone (bench/firmware/team_qp_driver.c), solved by ct_qp_solve and by the code
   OSQP generates with matrix updates (the hyperplanes' normals change every tick), for
   information only.

Times are medians and p99 of per-call clock_gettime (C) or perf_counter_ns (Python) spans,
the C drivers' from the least disturbed of --repeat runs. Instructions per call come from
callgrind as (I2 - I1) / (N2 - N1) over two runs of N1 and N2 calls, so start-up and set-up
cancel. Exits 1 if the firmware's QP is less than 10x faster
than OSQP's generated code (time or instructions), breaks a constraint by more than 1e-6 N,
or leaves a tick unsolved (a tick stopped by the QP's work bound, ctrlQp.work, is counted apart).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # run as a script from a checkout

from cabletrans_cli.config import resolve  # noqa: E402
from cabletrans_cli.control.interface import Measurement  # noqa: E402
from cabletrans_cli.control.trajectory import Reference  # noqa: E402
from cabletrans_cli.controllers import build_controllers  # noqa: E402
from cabletrans_cli.physics import Team  # noqa: E402
from cabletrans_cli.firmware.controllers import FirmwarePayloadController  # noqa: E402
from cabletrans_cli.firmware.native import ffi  # noqa: E402
from cabletrans_cli.firmware.params import parameters  # noqa: E402
from cabletrans_cli.inputs import load_config  # noqa: E402
from cabletrans_cli.spec import parse_spec  # noqa: E402
from cabletrans_cli.state import PayloadState, RobotState  # noqa: E402
from common import (  # noqa: E402
    MASS_PER_ROBOT, command_line, drift, machine, markdown_table, percentile, print_header, ring_robots,
    tool_version,
)

DRIVERS = ROOT / "bench" / "firmware"
FIRMWARE = ROOT / "firmware"
SEED_SPEC = ROOT / "experiments" / "paper_hover_qp.yaml"

REQUIRED_SPEEDUP = 10.0
VIOLATION_LIMIT = 1e-6  # N, what the controller accepts from a QP solution (docs/spec.md)
TIGHT_TOLERANCE = 1e-6  # OSQP's eps_abs = eps_rel for the accuracy-matched comparison row

# The seed firmware's OSQP settings; everything else is OSQP's default. The generated code
# updates vectors only (the seed's hyperplanes are fixed), and in that embedded mode OSQP can
# not refactor its KKT matrix, so rho stays fixed: adaptive rho is off to say so.
OSQP_SETTINGS = dict(
    rho=0.1,
    sigma=1e-6,
    alpha=1.0,
    eps_abs=1e-3,
    eps_rel=1e-3,
    check_termination=25,
    warm_starting=True,
    polishing=False,
    adaptive_rho=False,
    verbose=False,
)

TEAM_SIZES = range(2, 11)
FROM_VERTICAL = (30.0, 35.0)  # deg, range of the robots' cable angles
HOVER = Reference((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
# Motion between ticks: mean-reverting random walks x <- (1 - r) x + N(0, step^2) per axis,
# (step, r), so the team jitters about hover (spread about step / sqrt(2 r)).
ROBOT_OFFSET = (1e-3, 0.02)  # m: about 5 mm, as in bench_qp.py
ROBOT_VELOCITY = (0.01, 0.05)  # m/s: about 3 cm/s
ROBOT_TILT = (0.002, 0.05)  # rad, rotation vector: about 0.4 deg
ROBOT_RATE = (0.02, 0.1)  # rad/s
PAYLOAD_OFFSET = (5e-4, 0.02)  # m: about 2.5 mm
PAYLOAD_VELOCITY = (0.005, 0.05)  # m/s: about 1.6 cm/s, a few % of the weight through kd


# ---------------------------------------------------------------------------------------------
# building and running the drivers


def run(cmd: list, **kwargs) -> str:
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        raise RuntimeError(f"{shlex.join(str(c) for c in cmd)} failed:\n{result.stderr.strip()}")
    return result.stdout


def gcc(sources: list, output: Path, includes: list, std: list) -> Path:
    run(["gcc", "-O2", *std, *(f"-I{i}" for i in includes), *sources, "-lm", "-o", output])
    return output


def driver(cmd: list) -> dict:
    """Run a driver in "time" mode; it prints one JSON line."""
    return json.loads(run(cmd).strip().splitlines()[-1])


def best(repeats: list[dict]) -> dict:
    """The run with the lowest median (least disturbed), with every run's median kept."""
    row = dict(min(repeats, key=lambda r: r["median_ns"]))
    row["repeat_medians_ns"] = [r["median_ns"] for r in repeats]
    return row


def callgrind_total(cmd: list, folder: Path) -> int:
    out = folder / "callgrind.out"
    run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *cmd])
    for line in out.read_text().splitlines():
        if line.startswith("summary:") or line.startswith("totals:"):
            total = int(line.split()[1])
            out.unlink()
            return total
    raise RuntimeError(f"no instruction total in callgrind's output for {cmd[0]}")


def instructions_per_call(make_cmd, n1: int, n2: int, folder: Path) -> float:
    """(I2 - I1) / (N2 - N1): the cost of the calls between N1 and N2, start-up cancelled."""
    i1 = callgrind_total(make_cmd(n1), folder)
    i2 = callgrind_total(make_cmd(n2), folder)
    return (i2 - i1) / (n2 - n1)


# ---------------------------------------------------------------------------------------------
# 1. the seed example's QP


def seed_problem() -> dict:
    """The seed's QP as the firmware builds it from experiments/paper_hover_qp.yaml."""
    exp = load_config(SEED_SPEC)
    if len(exp.robots) != 2 or any(len(r.hyperplanes) != 1 for r in exp.robots):
        raise RuntimeError(f"{SEED_SPEC}: expected 2 robots with one hyperplane each")
    params = parameters(exp, 0)
    return {
        "weight": exp.payload.mass * exp.gravity,
        "normals": [tuple(r.hyperplanes[0].normal) for r in exp.robots],
        "offsets": [r.hyperplanes[0].offset for r in exp.robots],
        # the firmware's own tolerance and iteration limit for this spec
        "tolerance": params.qp_tolerance,
        "max_iterations": params.qp_max_iterations,
    }


def write_seed_header(seed: dict, path: Path) -> None:
    def f(x: float) -> str:
        return f"{float(x)!r}f"

    normals = ", ".join("{" + ", ".join(f(c) for c in n) + "}" for n in seed["normals"])
    path.write_text(
        f"/* The seed example's QP, written by bench/bench_firmware.py from {SEED_SPEC.relative_to(ROOT)} */\n"
        f"#define SEED_WEIGHT {seed['weight']!r}\n"
        f"#define SEED_FORCE {{0.0, 0.0, {seed['weight']!r}}}\n"
        f"#define SEED_NORMALS {{{normals}}}\n"
        f"#define SEED_OFFSETS {{{', '.join(f(o) for o in seed['offsets'])}}}\n"
        f"#define SEED_TOLERANCE {f(seed['tolerance'])}\n"
        f"#define SEED_MAX_ITERATIONS {seed['max_iterations']}\n"
    )


def generate_osqp(seed: dict, folder: Path, tolerance: float | None = None) -> Path:
    """OSQP's embedded C code for the seed's QP, in the row order osqp_driver.c updates;
    tolerance replaces the seed's eps_abs = eps_rel."""
    import osqp
    import scipy.sparse as sparse

    n1, n2 = seed["normals"]
    A = np.zeros((5, 6))
    A[0:3, 0:3] = A[0:3, 3:6] = np.eye(3)  # sum mu = F
    A[3, 0:3], A[4, 3:6] = n1, n2  # n_i . mu_i <= -offset_i
    force = np.array([0.0, 0.0, seed["weight"]])
    lower = np.concatenate((force, [-np.inf, -np.inf]))
    upper = np.concatenate((force, [-o for o in seed["offsets"]]))
    settings = dict(OSQP_SETTINGS)
    if tolerance is not None:
        settings.update(eps_abs=tolerance, eps_rel=tolerance)
    solver = osqp.OSQP()
    # P = I: the seed's 1/2 sum |mu_i|^2 (no smoothing term in its spec)
    P = sparse.identity(6, format="csc")
    solver.setup(P, np.zeros(6), sparse.csc_matrix(A), lower, upper, **settings)
    # extension_name=None: plain C, no Python wrapper (whose build would download pybind11)
    solver.codegen(
        str(folder), parameters="vectors", extension_name=None, use_float=True, prefix="seed_", compile=False
    )
    return folder


def bench_seed_qp(args, build: Path) -> dict:
    seed = seed_problem()
    write_seed_header(seed, build / "seed_data.h")
    ours = gcc(
        [*sorted((FIRMWARE / "src").glob("*.c")), DRIVERS / "qp_driver.c"],
        build / "qp_driver",
        [FIRMWARE / "include", DRIVERS, build],
        ["-std=c99"],
    )
    exes = [(ours, "firmware ct_qp_solve", args.solves, args.callgrind_solves)]
    # the seed's settings, then (for comparison only) a tolerance tight enough for the
    # controller's 1e-6 N check: far more iterations, so fewer solves
    for tolerance, label, solves, counts in (
        (None, "OSQP generated C", args.solves, args.callgrind_solves),
        (TIGHT_TOLERANCE, f"OSQP generated C, eps {TIGHT_TOLERANCE:g}", args.solves // 10, (200, 1000)),
    ):
        gen = generate_osqp(seed, build / f"osqp_generated_{len(exes)}", tolerance)
        exe = gcc(
            [*sorted((gen / "src").glob("*.c")), gen / "seed_workspace.c", DRIVERS / "osqp_driver.c"],
            build / f"osqp_driver_{len(exes)}",
            [gen / "inc" / "public", gen / "inc" / "private", gen, DRIVERS, build],
            [],
        )
        exes.append((exe, label, solves, counts))
    cases = [(*exe, start) for exe in exes for start in ("warm", "cold")]
    # Repeats go round the cases, so a disturbance by another process hits one repeat of
    # each rather than every repeat of one; each case keeps its least disturbed run.
    runs: list[list[dict]] = [[] for _ in cases]
    for _ in range(args.repeat):
        for k, (exe, _, solves, _, start) in enumerate(cases):
            runs[k].append(driver([exe, start, args.warmup, solves, "time"]))
    rows = []
    for (exe, label, _, (n1, n2), start), repeats in zip(cases, runs):
        row = best(repeats)
        table = args.warmup + n2  # the same force table in both callgrind runs

        def cmd(n, exe=exe, start=start, table=table):
            return [exe, start, args.warmup, n, "count", table]

        row["instructions"] = instructions_per_call(cmd, n1, n2, build)
        row["label"] = label
        rows.append(row)
    by = {(r["label"], r["start"]): r for r in rows}
    speedup = {}
    for start in ("warm", "cold"):
        a, b = by[(exes[0][1], start)], by[(exes[1][1], start)]
        speedup[start] = {
            "time": b["median_ns"] / a["median_ns"],
            "instructions": b["instructions"] / a["instructions"],
        }
    return {"seed": seed, "osqp_settings": OSQP_SETTINGS, "rows": rows, "speedup": speedup}


# ---------------------------------------------------------------------------------------------
# 2. the whole controller tick


def team_experiment(n: int, rng: np.random.Generator):
    """n robots 30-35 deg from vertical, evenly spread in azimuth, QP with automatic hyperplanes."""
    polar = rng.uniform(*FROM_VERTICAL, size=n)
    spec = {
        "name": f"bench_team_{n}",
        "payload": {"mass": MASS_PER_ROBOT * n, "position": [0.0, 0.0, 0.0], "velocity": [0.0, 0.0, 0.0]},
        "robots": ring_robots(n, polar.tolist()),
        "controller": {"allocation": "qp", "qp": {"hyperplanes": "auto"}},
        "reference": {"type": "hover", "position": [0.0, 0.0, 0.0]},
    }
    return resolve(parse_spec(yaml.safe_dump(spec), source=f"team of {n}"))


def team_ticks(exp, count: int, rng: np.random.Generator) -> list:
    """(payload, robots) measured at count consecutive ticks: the team jittering about hover."""
    _, state = Team.from_config(exp)
    n = len(state.robots)
    nominal = np.array([r.position for r in state.robots]) - np.array(state.payload.position)

    def walk(x, spec):
        return drift(x, *spec, rng)

    offset, velocity, tilt, rate = (np.zeros((n, 3)) for _ in range(4))
    p_offset, p_velocity = np.zeros(3), np.zeros(3)
    out = []
    for _ in range(count):
        offset, velocity = walk(offset, ROBOT_OFFSET), walk(velocity, ROBOT_VELOCITY)
        tilt, rate = walk(tilt, ROBOT_TILT), walk(rate, ROBOT_RATE)
        p_offset, p_velocity = walk(p_offset, PAYLOAD_OFFSET), walk(p_velocity, PAYLOAD_VELOCITY)
        robots = []
        for i in range(n):
            angle = float(np.linalg.norm(tilt[i]))
            axis = tilt[i] / angle if angle > 0.0 else np.zeros(3)
            quat = (*(math.sin(angle / 2.0) * axis).tolist(), math.cos(angle / 2.0))
            position = p_offset + nominal[i] + offset[i]  # the robots move with the payload
            robots.append(
                RobotState(tuple(position.tolist()), tuple(velocity[i].tolist()), quat, tuple(rate[i].tolist()))
            )
        out.append((PayloadState(tuple(p_offset.tolist()), tuple(p_velocity.tolist())), tuple(robots)))
    return out


def seen_by_first(payload: PayloadState, robots: tuple) -> Measurement:
    """What robot 0's controller measures (the team's positions packed in the timed span, as
    the simulator hands them over)."""
    return Measurement(robots[0], payload, tuple(r.position for r in robots))


def team_files(build: Path, n: int) -> tuple[Path, Path]:
    """The tick driver's PARAMS and INPUTS for the team of n."""
    return build / f"params_{n}.bin", build / f"inputs_{n}.bin"


def python_paths(n: int, args, build: Path) -> dict:
    """One team of n: the firmware through its bindings and the Python controller, timed per
    tick; writes the C driver's parameter and input files."""
    rng = np.random.default_rng(args.seed + n)
    exp = team_experiment(n, rng)
    ticks = team_ticks(exp, args.tick_warmup + args.ticks, rng)

    # Firmware through its bindings, over every tick: the inputs it hands to C are recorded
    # (outside the timed span) for the C driver, so both run on the very same bytes.
    ctrl = FirmwarePayloadController(exp, 0)
    recorded, bindings_us, checksum, iterations_total = [], [], 0.0, 0
    for k, (payload, robots) in enumerate(ticks):
        start = time.perf_counter_ns()
        command, allocation = ctrl.update(0.0, seen_by_first(payload, robots), HOVER)
        elapsed = time.perf_counter_ns() - start
        recorded.append(bytes(ffi.buffer(ctrl.input)))
        # the C driver's checksum, summed in the same order
        checksum += command.thrust
        for c in command.mu_desired:
            checksum += c
        iterations_total += allocation.iterations
        if k >= args.tick_warmup:
            bindings_us.append(elapsed / 1e3)
    params_file, inputs_file = team_files(build, n)
    params_file.write_bytes(bytes(ffi.buffer(ctrl.params)))
    inputs_file.write_bytes(b"".join(recorded))

    # The Python controller as the simulator builds it (QpAllocator, OSQP), same ticks.
    python_ctrl = build_controllers(exp)[0]
    python_us, python_failed = [], 0
    for k, (payload, robots) in enumerate(ticks[: args.tick_warmup + args.python_ticks]):
        start = time.perf_counter_ns()
        _, allocation = python_ctrl.update(0.0, seen_by_first(payload, robots), HOVER)
        elapsed = time.perf_counter_ns() - start
        if k >= args.tick_warmup:
            python_us.append(elapsed / 1e3)
            python_failed += allocation.status != "solved"
    return {
        "robots": n,
        "hyperplanes": n * (n - 1),
        "bindings_checksum": checksum,
        "bindings_iterations_total": iterations_total,
        "bindings_median_us": statistics.median(bindings_us),
        "bindings_p99_us": percentile(bindings_us, 99),
        "python_median_us": statistics.median(python_us),
        "python_p99_us": percentile(python_us, 99),
        "python_not_solved": python_failed,
    }


def bench_teams(args, build: Path) -> list[dict]:
    tick_exe = gcc(
        [*sorted((FIRMWARE / "src").glob("*.c")), DRIVERS / "tick_driver.c"],
        build / "tick_driver",
        [FIRMWARE / "include", DRIVERS],
        ["-std=c99"],
    )
    teams = [python_paths(n, args, build) for n in TEAM_SIZES]
    # repeats round the teams, as for the QP: each team keeps its least disturbed run
    runs: list[list[dict]] = [[] for _ in teams]
    for _ in range(args.repeat):
        for k, team in enumerate(teams):
            files = team_files(build, team["robots"])
            runs[k].append(driver([tick_exe, *files, args.tick_warmup, args.ticks, "time"]))
    n1, n2 = args.callgrind_ticks
    for team, repeats in zip(teams, runs):
        c = team["c"] = best(repeats)

        def cmd(count, files=team_files(build, team["robots"])):
            return [tick_exe, *files, args.tick_warmup, count, "count"]

        c["instructions"] = instructions_per_call(cmd, n1, n2, build)
        team["driver_matches_bindings"] = (
            c["iterations_total"] == team["bindings_iterations_total"]
            and c["checksum"] == team["bindings_checksum"]
        )
    return teams


def generate_team_osqp(problem: dict, folder: Path) -> Path:
    """OSQP's embedded C code for a team's tick QP (problem: team_qp_driver's dump of the first
    tick), with matrix updates so that A's values can change every tick. A is laid out column
    by column as team_qp_driver.c fills it: row a of sum mu = F, then the robot's rows in order."""
    import osqp
    import scipy.sparse as sparse

    n, rows = problem["team_size"], problem["rows"]
    data, indices, indptr = [], [], [0]
    for i in range(n):
        for a in range(3):
            data.append(1.0)
            indices.append(a)
            for r in range(rows):
                if problem["robot"][r] == i:
                    data.append(problem["normal"][r][a])
                    indices.append(3 + r)
            indptr.append(len(data))
    # built from its parts, so entries that happen to be 0 at the first tick stay in the pattern
    A = sparse.csc_matrix((data, indices, indptr), shape=(3 + rows, 3 * n))
    force = np.array(problem["force"], dtype=float)
    lower = np.concatenate((force, np.full(rows, -np.inf)))
    upper = np.concatenate((force, problem["bound"]))
    solver = osqp.OSQP()
    # P = I: the first tick has no previous solution to smooth towards; the driver updates P
    # and q if later ticks' smoothing is not 0 (1/2 |mu|^2 + s |mu - prev|^2)
    solver.setup(sparse.identity(3 * n, format="csc"), np.zeros(3 * n), A, lower, upper, **OSQP_SETTINGS)
    solver.codegen(
        str(folder), parameters="matrices", extension_name=None, use_float=True, prefix="team_", compile=False
    )
    return folder


def bench_team_qp(args, build: Path, teams: list) -> list[dict]:
    """The tick QP alone on every team's recorded ticks: ct_qp_solve against OSQP's generated
    code with matrix updates, both warm started from the last tick. Informative: not checked."""
    sources = sorted((FIRMWARE / "src").glob("*.c"))
    ours = gcc(
        [*sources, DRIVERS / "team_qp_driver.c"],
        build / "team_qp_driver",
        [FIRMWARE / "include", DRIVERS],
        ["-std=c99"],
    )
    cases = []  # (team, label, exe)
    for team in teams:
        n = team["robots"]
        files = team_files(build, n)
        problem = json.loads(run([ours, *files, 0, 1, "dump"]).strip().splitlines()[-1])
        gen = generate_team_osqp(problem, build / f"osqp_team_{n}")
        exe = gcc(
            [*sorted((gen / "src").glob("*.c")), gen / "team_workspace.c", *sources, DRIVERS / "team_qp_driver.c"],
            build / f"team_qp_osqp_{n}",
            [gen / "inc" / "public", gen / "inc" / "private", gen, FIRMWARE / "include", DRIVERS],
            ["-DTEAM_QP_OSQP"],
        )
        team["qp_problem_rows"] = problem["rows"]
        team["qp_smoothing_max"] = problem["smoothing_max"]
        cases += [(team, "firmware", ours), (team, "osqp", exe)]
    runs: list[list[dict]] = [[] for _ in cases]
    for _ in range(args.repeat):
        for k, (team, _, exe) in enumerate(cases):
            runs[k].append(driver([exe, *team_files(build, team["robots"]), args.tick_warmup, args.ticks, "time"]))
    n1, n2 = args.callgrind_ticks
    out = {}
    for (team, label, exe), repeats in zip(cases, runs):
        row = best(repeats)
        table = args.tick_warmup + n2  # the same recorded ticks in both callgrind runs

        def cmd(count, exe=exe, files=team_files(build, team["robots"]), table=table):
            return [exe, *files, args.tick_warmup, count, "count", table]

        row["instructions"] = instructions_per_call(cmd, n1, n2, build)
        out.setdefault(team["robots"], {"robots": team["robots"], "hyperplanes": team["hyperplanes"]})[label] = row
    return list(out.values())


# ---------------------------------------------------------------------------------------------
# report


def tool_versions() -> dict:
    import osqp

    return {
        "gcc": tool_version(["gcc", "--version"]),
        "valgrind": tool_version(["valgrind", "--version"]),
        "osqp": getattr(osqp, "__version__", "unknown"),
    }


def seed_table(rows: list) -> str:
    head = (
        "| solver | start | median (us) | p99 (us) | instructions / solve | iterations median "
        "| iterations max | max n^T mu (N) | max \\|sum mu - F\\| (N) | not solved |"
    )
    lines = []
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['start']} | {r['median_ns'] / 1e3:.3f} | {r['p99_ns'] / 1e3:.3f} "
            f"| {r['instructions']:,.0f} | {r['iterations_median']:g} | {r['iterations_max']} "
            f"| {r['max_violation']:.1e} | {r['max_equality_residual']:.1e} | {r['not_solved']} |"
        )
    return markdown_table(head, lines)


def team_table(rows: list) -> str:
    head = (
        "| robots | hyperplanes | C tick median (us) | C tick p99 (us) | instructions / tick "
        "| QP iterations median | QP iterations max | max violation (N) | not solved | stopped by the work bound "
        "| bindings median (us) | bindings p99 (us) | Python median (us) | Python p99 (us) "
        "| Python / C (median) |"
    )
    lines = []
    for r in rows:
        c = r["c"]
        lines.append(
            f"| {r['robots']} | {r['hyperplanes']} | {c['median_ns'] / 1e3:.2f} | {c['p99_ns'] / 1e3:.2f} "
            f"| {c['instructions']:,.0f} | {c['iterations_median']:g} | {c['iterations_max']} "
            f"| {max(c['max_violation'], c['max_equality_residual']):.1e} | {c['not_solved']} | {c['stopped']} "
            f"| {r['bindings_median_us']:.1f} | {r['bindings_p99_us']:.1f} "
            f"| {r['python_median_us']:.1f} | {r['python_p99_us']:.1f} "
            f"| {r['python_median_us'] * 1e3 / c['median_ns']:.0f}x |"
        )
    return markdown_table(head, lines)


def team_qp_table(rows: list) -> str:
    head = (
        "| robots | hyperplanes | OSQP median (us) | OSQP p99 (us) | OSQP instructions / solve "
        "| OSQP iterations median | OSQP iterations max | OSQP max violation (N) | OSQP not solved "
        "| ct_qp_solve median (us) | ct_qp_solve p99 (us) | ct_qp_solve instructions / solve "
        "| OSQP / ct_qp_solve (median) | OSQP / ct_qp_solve (instructions) |"
    )
    lines = []
    for r in rows:
        o, f = r["osqp"], r["firmware"]
        lines.append(
            f"| {r['robots']} | {r['hyperplanes']} | {o['median_ns'] / 1e3:.2f} | {o['p99_ns'] / 1e3:.2f} "
            f"| {o['instructions']:,.0f} | {o['iterations_median']:g} | {o['iterations_max']} "
            f"| {max(o['max_violation'], o['max_equality_residual']):.1e} | {o['not_solved']} "
            f"| {f['median_ns'] / 1e3:.2f} | {f['p99_ns'] / 1e3:.2f} | {f['instructions']:,.0f} "
            f"| {o['median_ns'] / f['median_ns']:.0f}x | {o['instructions'] / f['instructions']:.0f}x |"
        )
    return markdown_table(head, lines)


def print_report(args, seed: dict, teams: list, team_qp: list) -> None:
    settings = ", ".join(f"{k} {v}" for k, v in OSQP_SETTINGS.items() if k != "verbose")
    timer = max(r["timer_ns"] for r in seed["rows"])
    print(
        f"Seed example QP ({SEED_SPEC.relative_to(ROOT)}): 2 robots, F = (0, 0, {seed['seed']['weight']:.4g}) N "
        f"plus a drifting perturbation of about 6 % per axis per solve, {args.solves} timed solves after "
        f"{args.warmup}, best of {args.repeat} runs; OSQP generated with use_float, vector updates, {settings}; "
        f"firmware tolerance {seed['seed']['tolerance']:.3g} N. The eps {TIGHT_TOLERANCE:g} rows (OSQP held to "
        f"the controller's accuracy, {args.solves // 10} solves) are for comparison only. Times include one "
        f"clock read pair ({timer:.0f} ns); n^T mu counts solved problems only:"
    )
    print()
    print(seed_table(seed["rows"]))
    print()
    for start, s in seed["speedup"].items():
        print(
            f"speed-up vs OSQP codegen, {start} start: {s['time']:.1f}x in time (median), "
            f"{s['instructions']:.1f}x in instructions per solve"
        )
    print()
    print(
        f"One robot's controller tick (ct_payload_update, QP with automatic pairwise hyperplanes): "
        f"{args.ticks} timed ticks per team after {args.tick_warmup} in the C driver (best of {args.repeat} "
        f"runs) and through the bindings, the first {args.python_ticks} of them for the Python controller "
        f"(QpAllocator, OSQP). QP iterations count active-set changes (0: last tick's active set was "
        f"optimal); max violation is the largest n^T mu - bound over the tick's rows or |sum mu - F|:"
    )
    print()
    print(team_table(teams))
    print()
    same = "yes" if all(t["driver_matches_bindings"] for t in teams) else "NO"
    print(f"C driver and Python bindings give bit-identical outputs on the same inputs: {same}")
    python_failed = sum(t["python_not_solved"] for t in teams)
    if python_failed:
        print(f"Python controller: {python_failed} ticks not solved (its fallback was used)")
    print()
    print(
        f"The same ticks' QP alone (informative, not checked): OSQP's generated code with matrix "
        f"updates (codegen parameters=\"matrices\", use_float; A's values and the bounds updated "
        f"every tick, seed settings) against the firmware's ct_qp_solve, both warm started from the "
        f"last tick, {args.ticks} timed solves after {args.tick_warmup} (best of {args.repeat} runs); "
        f"a solve includes posing the tick's data; max violation as above:"
    )
    print()
    print(team_qp_table(team_qp))


def check(seed: dict, teams: list) -> list[str]:
    """What fails the benchmark: too small a speed-up, or a firmware solution that is bad."""
    failures = []
    for start, s in seed["speedup"].items():
        for what, value in s.items():
            if value < REQUIRED_SPEEDUP:
                failures.append(f"{start}-start speed-up in {what} is {value:.1f}x, below {REQUIRED_SPEEDUP:g}x")
    ours = [r for r in seed["rows"] if r["solver"] == "ct_qp_solve"] + [t["c"] for t in teams]
    for r in ours:
        worst = max(r["max_violation"], r["max_equality_residual"])
        if worst > VIOLATION_LIMIT:
            failures.append(f"{r['solver']} ({r['start']}) violates a constraint by {worst:.2g} N")
        if r["not_solved"]:
            failures.append(f"{r['solver']} ({r['start']}) left {r['not_solved']} problems unsolved")
    return failures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--solves", type=int, default=100000, help="timed QP solves per case (default 100000)"
    )
    parser.add_argument("--warmup", type=int, default=1000, help="untimed QP solves first (default 1000)")
    parser.add_argument(
        "--ticks", type=int, default=20000, help="timed C controller ticks per team (default 20000)"
    )
    parser.add_argument("--tick-warmup", type=int, default=200, help="untimed ticks first (default 200)")
    parser.add_argument(
        "--python-ticks", type=int, default=2000, help="timed ticks of the Python controller (default 2000)"
    )
    parser.add_argument(
        "--repeat", type=int, default=5, help="timed runs of each C driver case, the best is kept (default 5)"
    )
    parser.add_argument("--seed", type=int, default=1, help="random seed of the team layouts and motion")
    parser.add_argument("--json", type=Path, help="also write the results as JSON here")
    args = parser.parse_args(argv)
    # callgrind's two runs: solves (the seed's QP) and ticks (per team); enough that the
    # difference is dominated by the calls themselves, few enough to stay quick under valgrind
    args.callgrind_solves, args.callgrind_ticks = (2000, 10000), (1000, 3000)
    if min(args.solves - 1000, args.python_ticks - 100, args.warmup, args.tick_warmup, args.repeat - 1) < 0:
        parser.error("--solves must be at least 1000, --python-ticks 100, --repeat 1, warm-ups 0")
    if args.ticks < max(args.python_ticks, args.callgrind_ticks[1]):
        parser.error(f"--ticks must be at least --python-ticks and {args.callgrind_ticks[1]}")
    for tool in ("gcc", "valgrind"):
        if shutil.which(tool) is None:
            print(f"bench_firmware: {tool} not found (apt-get install {tool})", file=sys.stderr)
            return 2

    info = machine(**tool_versions())
    command = command_line()
    date = time.strftime("%Y-%m-%d")
    print_header(info, command, f"{info['gcc']}, {info['valgrind']}, OSQP {info['osqp']}, ", date)

    with tempfile.TemporaryDirectory(prefix="cabletrans-bench-firmware-") as tmp:
        build = Path(tmp)
        seed = bench_seed_qp(args, build)
        teams = bench_teams(args, build)
        team_qp = bench_team_qp(args, build, teams)

    print_report(args, seed, teams, team_qp)
    failures = check(seed, teams)
    print()
    for f in failures:
        print(f"FAIL: {f}")
    if not failures:
        warm, cold = seed["speedup"]["warm"], seed["speedup"]["cold"]
        print(
            f"PASS: the firmware QP is {warm['time']:.1f}x faster (median time) and needs "
            f"{warm['instructions']:.1f}x fewer instructions than OSQP's generated code, warm started "
            f"({cold['time']:.1f}x and {cold['instructions']:.1f}x cold; required {REQUIRED_SPEEDUP:g}x); "
            f"no firmware solution breaks a constraint by more than {VIOLATION_LIMIT:g} N"
        )

    if args.json is not None:
        report = {
            "date": date, "command": command, "machine": info, "seed_qp": seed, "teams": teams, "team_qp": team_qp,
        }
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
