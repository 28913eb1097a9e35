"""The `cabletrans` command line as a user meets it: real processes, exit codes, stderr, logs."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from cabletrans_cli.inputs import load_config
from cabletrans_cli.log import read_log

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
BASELINE = EXPERIMENTS / "paper_hover_baseline.yaml"
SINGLE = EXPERIMENTS / "single_cf_step.yaml"

# rich's width without a terminal, fixed: the long paths below then test wrapping and cropping
ENV = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "COLUMNS", "LINES")}
ENV.update(COLUMNS="80", NO_COLOR="1", PYTHONUNBUFFERED="1")


def cabletrans(*args, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cabletrans_cli", *map(str, args)],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def baseline(**changes) -> dict:
    data = yaml.safe_load(BASELINE.read_text())
    data.update(changes)
    return data


def write_spec(path: Path, data: dict | str) -> Path:
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def events(log, kind: str | None = None) -> list[dict]:
    found = [m for _, m in log.messages("/events")]
    return found if kind is None else [e for e in found if e["kind"] == kind]


def exit_event(log) -> dict:
    # the exit event closes the run: it is the last event of the log
    last = events(log)[-1]
    assert last["kind"] == "exit"
    return last


def summary_line(stdout: str, label: str) -> str:
    lines = [line for line in stdout.splitlines() if line.startswith(label)]
    assert len(lines) == 1, stdout
    return lines[0]


def assert_one_line_error(stderr: str, *needles: str) -> str:
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------------------------------
# validate


def test_validate_accepts_the_paper_baseline(tmp_path):
    done = cabletrans("validate", BASELINE, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    lines = done.stdout.strip().splitlines()
    # one line, although longer than the 80 columns
    assert len(lines) == 1, done.stdout
    assert lines[0].startswith("ok ")
    assert str(BASELINE) in lines[0]
    assert "2 robot(s)" in lines[0]


def test_validate_counts_the_robots_of_the_single_robot_spec(tmp_path):
    done = cabletrans("validate", SINGLE, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "1 robot(s)" in done.stdout
    assert "no payload" in done.stdout


def _with_robot(index: int, **changes) -> dict:
    data = baseline()
    data["robots"][index].update(changes)
    return data


def _with_cable(index: int, **cable) -> dict:
    data = baseline()
    data["robots"][index]["cable"] = cable
    return data


def _duplicate_names() -> dict:
    data = baseline()
    data["robots"][1]["name"] = data["robots"][0]["name"]
    return data


# (spec content or None for a missing file, what the error line must name)
BAD_SPECS = {
    "unknown field": (_with_robot(0, speed=3), ["robots[0].speed", "unknown field"]),
    "wrong type": (baseline(duration="fast"), ["duration", "expected a number"]),
    "negative mass": (baseline(payload={"mass": -0.01}), ["payload.mass", "greater than 0"]),
    "zero-length cable": (
        _with_cable(1, length=0, direction=[0, 0, -1]),
        ["robots[1].cable.length", "greater than 0"],
    ),
    "non-unit direction": (
        _with_cable(0, length=1.0, direction=[0, 0.5, -0.5]),
        ["robots[0].cable.direction", "unit vector"],
    ),
    "empty robot list": (baseline(robots=[]), ["robots", "at least one robot"]),
    "duplicate names": (_duplicate_names(), ["robots[1].name", "duplicate", "cf1"]),
    "yaml syntax error": ("name: x\nrobots: [cf1\nreference: {type: hover}\n", ["YAML syntax error", "line"]),
    "missing file": (None, ["cannot read spec file"]),
}


@pytest.mark.parametrize("command", ["validate", "sim"])
@pytest.mark.parametrize("case", list(BAD_SPECS))
def test_bad_spec_is_one_line_and_exit_2(tmp_path, command, case):
    content, needles = BAD_SPECS[case]
    # a long absolute path: the error must still name it whole, on one line
    spec = tmp_path / "a_spec_file_with_a_deliberately_long_name_to_test_wrapping.yaml"
    if content is not None:
        write_spec(spec, content)
    done = cabletrans(command, spec, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert_one_line_error(done.stderr, str(spec), *needles)
    assert done.stdout == ""
    # nothing was simulated, so no log was started
    assert not (tmp_path / "logs").exists()


# ---------------------------------------------------------------------------------------------
# the firmware's limits, wherever the firmware runs

QP_SPEC = EXPERIMENTS / "paper_hover_qp.yaml"


def _qp(implementation="firmware", **changes) -> dict:
    data = yaml.safe_load(QP_SPEC.read_text())
    data["controller"]["implementation"] = implementation
    data.update(changes)
    return data


def _five_hyperplanes(implementation="firmware") -> dict:
    data = _qp(implementation)
    data["robots"][0]["hyperplanes"] *= 5  # the same one five times: the QP still holds at hover
    return data


def _heavy_robot() -> dict:
    data = _qp()
    data["robots"][0]["mass"] = 2.0
    return data


def _tight_qp() -> dict:
    data = _qp()
    data["controller"]["qp"]["tolerance"] = 1e-9
    return data


def _eleven_robots() -> dict:
    data = _qp()
    data["robots"] = [{"name": f"cf{k}", "cable": {"length": 1.0, "angles": {"from_vertical": 30, "azimuth": 33 * k}}}
                      for k in range(11)]
    data["controller"] = {"implementation": "firmware"}
    return data


FIRMWARE_LIMITS = {
    "hyperplanes per robot": (_five_hyperplanes, ["robots[0].hyperplanes", "at most 4 hyperplanes per robot (got 5)"]),
    "a parameter's range": (_heavy_robot, ["robots[0].mass", "the firmware takes 0.001 to 1 kg (ctrlRobot.mass) (got 2)"]),
    "float32 tolerance": (_tight_qp, ["controller.qp.tolerance", "the firmware takes 1e-07 to 1 N (ctrlQp.tol)"]),
    "team size": (_eleven_robots, ["robots: the firmware flies at most 10 robots (got 11)"]),
}


@pytest.mark.parametrize("command", ["validate", "sim"])
@pytest.mark.parametrize("case", list(FIRMWARE_LIMITS))
def test_a_firmware_spec_beyond_the_firmwares_limits_is_one_line_and_exit_2(tmp_path, command, case):
    make, needles = FIRMWARE_LIMITS[case]
    spec = write_spec(tmp_path / "firmware.yaml", make())
    done = cabletrans(command, spec, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert_one_line_error(done.stderr, str(spec), *needles)
    assert not (tmp_path / "logs").exists()


def test_the_python_controller_has_no_firmware_limits_but_the_firmware_run_checks_them(tmp_path):
    spec = write_spec(tmp_path / "python.yaml", _five_hyperplanes("python"))
    assert cabletrans("validate", spec, cwd=tmp_path).returncode == 0
    done = cabletrans("sim", spec, "--duration", "0.1", "--out", tmp_path / "py.mcap", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for args in (["sim", spec, "--implementation", "firmware"], ["sitl", spec, "--duration", "0.1"]):
        done = cabletrans(*args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        assert_one_line_error(done.stderr, "robots[0].hyperplanes", "at most 4 hyperplanes")


def test_a_spec_to_fly_is_validated_against_the_firmware(tmp_path):
    data = _five_hyperplanes("python")
    for i, robot in enumerate(data["robots"]):
        robot["uri"] = f"udp://127.0.0.1:{19850 + i}"
    data["flight"] = {"mocap": {"type": "sitl"}}
    done = cabletrans("validate", write_spec(tmp_path / "fly.yaml", data), cwd=tmp_path)
    assert done.returncode == 2
    assert_one_line_error(done.stderr, "robots[0].hyperplanes", "at most 4 hyperplanes")


def test_debug_shows_the_traceback(tmp_path):
    spec = write_spec(tmp_path / "bad.yaml", baseline(duration="fast"))
    done = cabletrans("--debug", "validate", spec, cwd=tmp_path)
    assert done.returncode != 0
    assert "Traceback" in done.stderr
    assert "InputError" in done.stderr
    assert "duration" in done.stderr


def test_markup_like_file_names_are_printed_verbatim(tmp_path):
    # rich would swallow "[bold]" as a style tag; a user's file name is never markup
    spec = write_spec(tmp_path / "[bold]bad.yaml", baseline(duration="fast"))
    done = cabletrans("validate", spec.name, cwd=tmp_path)
    assert done.returncode == 2
    assert_one_line_error(done.stderr, "[bold]bad.yaml: duration")


def test_markup_like_spec_names_are_printed_verbatim(tmp_path):
    # "[/x]" would be a closing tag without an opening one: a rich error, not an ok line
    spec = write_spec(tmp_path / "odd.yaml", baseline(name="[/x]"))
    done = cabletrans("validate", spec, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "'[/x]'" in done.stdout


@pytest.mark.parametrize(
    "args",
    [["--duration", "-1"], ["--allocation", "greedy"]],
    ids=["negative-duration", "unknown-allocation"],
)
def test_bad_arguments_exit_2(tmp_path, args):
    done = cabletrans("sim", BASELINE, "--out", "x.mcap", *args, cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert args[0] in done.stderr
    assert not (tmp_path / "x.mcap").exists()


# ---------------------------------------------------------------------------------------------
# sim: a normal run and its log


def test_sim_writes_a_complete_log_and_a_summary(tmp_path):
    out = tmp_path / "runs" / "a_deliberately_long_log_file_name_for_the_summary.mcap"
    done = cabletrans("sim", BASELINE, "--out", out, "--duration", 1, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr

    assert "completed" in summary_line(done.stdout, "status")
    assert re.search(r"real-time factor \d+(\.\d+)?x", summary_line(done.stdout, "wall time"))
    # the path is printed whole, not cropped to the terminal width
    assert summary_line(done.stdout, "log").split(None, 1)[1] == str(out)

    log = read_log(out)
    assert log.truncated is False
    meta = log.metadata
    assert meta["mode"] == "sim"
    assert meta["allocation"] == "min_norm"
    assert meta["implementation"] == "python"
    assert meta["version"]
    spec = yaml.safe_load(meta["spec"])
    assert spec["name"] == "paper_hover_baseline"
    assert spec["duration"] == 1.0  # the spec as run, with the override

    topics = log.topics()
    for topic in (
        "/payload/state",
        "/payload/reference",
        "/robots/cf1/state",
        "/robots/cf2/state",
        "/robots/cf2/command",
        "/robots/cf1/allocation",
        "/events",
    ):
        assert topic in topics

    states = log.messages("/robots/cf1/state")
    assert states and all(len(m["orientation"]) == 4 for _, m in states)
    commands = log.messages("/robots/cf2/command")
    assert commands and all(len(m["motor_forces"]) == 4 for _, m in commands)
    assert exit_event(log)["detail"]["status"] == "completed"


def test_sim_without_out_writes_under_logs_in_the_cwd(tmp_path):
    done = cabletrans("sim", BASELINE, "--duration", 0.5, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    written = list((tmp_path / "logs").iterdir())
    assert len(written) == 1
    assert re.fullmatch(r"paper_hover_baseline-min_norm-\d{8}-\d{6}\.mcap", written[0].name)
    assert summary_line(done.stdout, "log").split(None, 1)[1] == f"logs/{written[0].name}"
    assert read_log(written[0]).truncated is False


def test_runs_in_the_same_second_never_overwrite_each_other(tmp_path):
    for _ in range(2):
        assert cabletrans("sim", BASELINE, "--duration", 0.05, cwd=tmp_path).returncode == 0
    assert len(list((tmp_path / "logs").iterdir())) == 2


def test_duration_override(tmp_path):
    done = cabletrans("sim", BASELINE, "--out", "x.mcap", "--duration", 0.5, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    log = read_log(tmp_path / "x.mcap")
    (t_end, summary), = log.messages("/summary")
    # the spec says 10 s
    assert summary["sim_time_s"] == pytest.approx(0.5, abs=1e-6)
    assert t_end == pytest.approx(0.5e9, abs=1e3)
    last_state = log.messages("/payload/state")[-1][0]
    assert 0.45e9 <= last_state < 0.5e9


def test_allocation_override_replaces_the_spec_choice(tmp_path):
    data = baseline()
    data["controller"]["allocation"] = "qp"
    spec = write_spec(tmp_path / "qp.yaml", data)
    done = cabletrans("sim", spec, "--out", "x.mcap", "--duration", 0.5, "--allocation", "min-norm", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    log = read_log(tmp_path / "x.mcap")
    assert log.metadata["allocation"] == "min_norm"
    assert yaml.safe_load(log.metadata["spec"])["controller"]["allocation"] == "min_norm"
    assert {m["method"] for _, m in log.messages("/robots/cf1/allocation")} == {"min_norm"}


def test_qp_override_on_a_min_norm_spec(tmp_path):
    done = cabletrans("sim", BASELINE, "--out", "x.mcap", "--duration", 0.5, "--allocation", "qp", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    log = read_log(tmp_path / "x.mcap")
    assert log.metadata["allocation"] == "qp"
    assert yaml.safe_load(log.metadata["spec"])["controller"]["allocation"] == "qp"
    for robot in ("cf1", "cf2"):
        assert {m["method"] for _, m in log.messages(f"/robots/{robot}/allocation")} == {"qp"}


# ---------------------------------------------------------------------------------------------
# sim: runs that end early


def test_collision_with_on_collision_stop(tmp_path):
    spec = write_spec(tmp_path / "stop.yaml", baseline(on_collision="stop"))
    done = cabletrans("sim", spec, "--out", "x.mcap", "--duration", 3, cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert "collided" in summary_line(done.stdout, "status")

    log = read_log(tmp_path / "x.mcap")
    assert log.truncated is False
    (collision,) = events(log, "collision")
    assert sorted(collision["detail"]["pair"]) == ["cf1", "cf2"]
    assert 0 < collision["time"] < 3
    assert collision["detail"]["distance"] < 0.1  # the spec's collision distance
    end = exit_event(log)
    assert end["detail"]["status"] == "collision"
    # stopped at the collision, not at the end of the 3 s
    assert end["time"] == pytest.approx(collision["time"])
    assert log.messages("/payload/state")[-1][0] <= round(collision["time"] * 1e9)


def test_collision_with_on_collision_continue_completes(tmp_path):
    # the baseline spec itself says `continue`: the same collision is only recorded
    done = cabletrans("sim", BASELINE, "--out", "x.mcap", "--duration", 2, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    log = read_log(tmp_path / "x.mcap")
    assert events(log, "collision")
    assert exit_event(log)["detail"]["status"] == "completed"
    assert exit_event(log)["time"] == pytest.approx(2.0)


def test_divergence_stops_the_run(tmp_path):
    # At the bounds: motors of 1000 N, a tiny inertia and attitude gains far beyond what the
    # 2 ms control period can hold: the discrete attitude loop is unstable and the rates explode.
    spec = write_spec(
        tmp_path / "diverge.yaml",
        {
            "name": "diverge",
            "duration": 5,
            "robots": [{"name": "cf1", "position": [0, 0, 1], "max_motor_force": 1000, "inertia": [1e-9, 1e-9, 1e-9]}],
            "controller": {"gains": {"attitude": {"kr": 100, "komega": 10}}},
            "reference": {"type": "hover", "position": [1, 0, 1]},
        },
    )
    done = cabletrans("sim", spec, "--out", "x.mcap", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert "diverged" in summary_line(done.stdout, "status")

    log = read_log(tmp_path / "x.mcap")
    assert log.truncated is False
    end = exit_event(log)
    assert end["detail"]["status"] == "diverged"
    assert end["time"] < 5
    assert log.messages("/robots/cf1/state")


@pytest.mark.parametrize("reference, code", [((0, 0, 0), 0), ((0, 0, -1), 1)], ids=["above", "reached"])
def test_ground_plane(tmp_path, reference, code):
    # the baseline payload starts at z = 0, the ground 0.5 m below; a reference 1 m down takes it there
    data = baseline(ground={"height": -0.5})
    data["reference"] = {"type": "hover", "position": list(reference)}
    spec = write_spec(tmp_path / "ground.yaml", data)
    done = cabletrans("sim", spec, "--out", "x.mcap", "--duration", 3, cwd=tmp_path)
    assert done.returncode == code, done.stderr
    log = read_log(tmp_path / "x.mcap")
    assert log.truncated is False
    status = exit_event(log)["detail"]["status"]
    if code:
        assert "ground contact" in summary_line(done.stdout, "status")
        assert status == "ground_contact"
    else:
        assert status == "completed"


def test_a_taut_spec_cannot_start_on_or_below_the_ground(tmp_path):
    for height, problem in ((0.0, "on the ground: the taut model cannot start there"), (0.5, "0.5 m too low")):
        spec = write_spec(tmp_path / "ground.yaml", baseline(ground={"height": height}))
        done = cabletrans("validate", spec, cwd=tmp_path)
        assert done.returncode == 2 and "payload.position: " in done.stderr and problem in done.stderr, done.stderr
        assert "Traceback" not in done.stderr


# ---------------------------------------------------------------------------------------------
# Ctrl-C


def _default_sigint() -> None:
    # a shell's background job inherits SIGINT ignored; a user's terminal delivers it
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _signalled_sim(tmp_path, signals, gap=0.0):
    """A 600 s sim sent `signals` (gap s apart) a second after its log appeared; (process,
    stdout, stderr, log path)."""
    out = tmp_path / "x.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cabletrans_cli", "sim", str(BASELINE), "--out", str(out), "--duration", "600"],
        cwd=tmp_path,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 30
        while not out.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the log file never appeared"
            time.sleep(0.02)
        time.sleep(1.0)
        assert proc.poll() is None, "the 600 s run ended before the signal"
        for sig in signals:
            if proc.poll() is not None:
                break
            proc.send_signal(sig)
            time.sleep(gap)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc, stdout, stderr, out


def test_ctrl_c_finishes_the_log(tmp_path):
    proc, stdout, stderr, out = _signalled_sim(tmp_path, [signal.SIGINT])
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    assert "KeyboardInterrupt" not in stderr
    assert "interrupted" in summary_line(stdout, "status")

    log = read_log(out)
    assert log.truncated is False
    end = exit_event(log)
    assert end["detail"]["status"] == "interrupted"
    assert 0 < end["time"] < 600
    last_state = log.messages("/payload/state")[-1][0]
    assert 0 < last_state <= round(end["time"] * 1e9)
    (_, summary), = log.messages("/summary")
    assert summary["status"] == "interrupted"
    assert math.isfinite(summary["sim_time_s"])


@pytest.mark.parametrize("run", range(3))
def test_repeated_ctrl_c_still_finishes_the_log_and_prints_the_summary(tmp_path, run):
    proc, stdout, stderr, out = _signalled_sim(tmp_path, [signal.SIGINT] * 5, gap=0.001)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and "Exception ignored" not in stderr and "Aborted" not in stderr, stderr
    assert "interrupted" in summary_line(stdout, "status")
    log = read_log(out)
    assert log.truncated is False and exit_event(log)["detail"]["status"] == "interrupted"
    (_, summary), = log.messages("/summary")
    assert summary["status"] == "interrupted"


def test_sigterm_finishes_the_log_like_ctrl_c(tmp_path):
    proc, stdout, stderr, out = _signalled_sim(tmp_path, [signal.SIGTERM])
    assert proc.returncode == 143, (stdout, stderr)
    assert "Traceback" not in stderr
    assert "terminated" in summary_line(stdout, "status")
    log = read_log(out)
    assert log.truncated is False and exit_event(log)["detail"]["status"] == "terminated"
    (_, summary), = log.messages("/summary")
    assert summary["status"] == "terminated"


def test_a_run_that_crashes_says_so_in_its_log(tmp_path, monkeypatch):
    from cabletrans_cli.physics.taut_native import NativeTeam as Team
    from cabletrans_cli.sim import simulate

    original = Team.step
    calls = []

    def failing(self, *args, **kwargs):
        calls.append(1)
        if len(calls) > 100:
            raise RuntimeError("a bug in the physics")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Team, "step", failing)
    out = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="a bug in the physics"):
        simulate(load_config(BASELINE), out)
    log = read_log(out)
    assert log.truncated is False
    end = exit_event(log)
    assert end["detail"]["status"] == "failed" and "RuntimeError: a bug in the physics" in end["detail"]["message"]
    (_, summary), = log.messages("/summary")
    assert summary["status"] == "failed"


def test_a_bad_override_names_the_option(tmp_path):
    done = cabletrans("sim", BASELINE, "--duration", "0", cwd=tmp_path)
    assert done.returncode == 2
    assert_one_line_error(done.stderr, "--duration 0: duration: must be greater than 0")


def test_any_spec_name_gives_a_log_file_the_file_system_takes(tmp_path):
    (tmp_path / "logs").mkdir()
    name = "Hängelast / run: " + "x" * 230  # 256 characters, a slash, non-ASCII
    spec = write_spec(tmp_path / "long.yaml", baseline(name=name, duration=0.05))
    done = cabletrans("sim", spec, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    [log] = (tmp_path / "logs").iterdir()
    assert log.name.startswith("Hängelast_run_xxx") and log.name.endswith(".mcap")
    assert len(log.name.encode()) <= 255
    assert read_log(log).metadata["config"]  # the name itself is kept whole in the log
