"""`cabletrans fly` against the real SITL: both run as subprocesses on random local ports, the
flight through the real cflib over UDP on 127.0.0.1. The seed's QP hover end to end, a dry
run, and the faults (Ctrl-C, a dropped link, a mocap gap) that must land the team."""

import json
import math
import os
import queue
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from cabletrans_cli.log import read_log
from cabletrans_cli.sitl.mocap import MocapClient
from cabletrans_cli.sitl.server import free_base_port
from test_sitl import sitl

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "experiments" / "paper_hover_qp.yaml"


FLOOR = -4.0  # m: the SITL's floor, below where the payload falls after the landing (no ground contact yet)


def sitl_spec(tmp_path):
    """paper_hover_qp.yaml with the SITL's floor well below the landing payload."""
    data = yaml.safe_load(SPEC.read_text())
    data["ground"] = {"height": FLOOR}
    path = tmp_path / "sitl.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def fly_spec(tmp_path, base, duration=5.0, **flight):
    """paper_hover_qp.yaml with the SITL's URIs and `mocap: sitl`, shortened for tests."""
    data = yaml.safe_load(SPEC.read_text())
    for i, robot in enumerate(data["robots"]):
        robot["uri"] = f"udp://127.0.0.1:{base + i}"
    data["duration"] = duration
    data["ground"] = {"height": FLOOR}
    data["flight"] = {
        "mocap": {"type": "sitl"},
        "takeoff": {"duration": 1.5},
        "taut": {"hold": 0.5},
        "transition": 1.5,
        "hold": 0.5,
        "land": {"height": 0.0, "speed": 0.5},
        **flight,
    }
    path = tmp_path / "fly.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class Fly:
    """`cabletrans fly` as a subprocess whose output lines can be waited for."""

    def __init__(self, spec, tmp_path, *args):
        self.log_path = tmp_path / "fly.mcap"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cabletrans_cli", "fly", str(spec), "--out", str(self.log_path),
             "--cache", str(tmp_path.parent / "cflib-cache"), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
            env={**os.environ, "COLUMNS": "250"},
        )
        self.lines: queue.Queue = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(line) for line in self.proc.stdout], daemon=True).start()

    def wait_for(self, prefix, timeout=60.0) -> str:
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                self.proc.kill()
                pytest.fail(f"no {prefix!r} line: " + "".join(self.seen))
            self.seen.append(line)
            if line.startswith(prefix):
                return line

    def finish(self, timeout=60.0) -> int:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail("the flight did not end: " + "".join(self.seen))
        time.sleep(0.05)
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return code

    @property
    def output(self) -> str:
        return "".join(self.seen)


def events(log, kinds=None):
    return [(t / 1e9, m["kind"], m["detail"]) for t, m in log.messages("/events") if kinds is None or m["kind"] in kinds]


def phase_times(log) -> dict:
    return {d["phase"]: t for t, k, d in events(log, ("phase",))}


def mean_position(log, topic, t0, t1):
    points = [m["position"] for t, m in log.messages(topic) if t0 <= t / 1e9 < t1]
    assert len(points) > 10, topic
    return [statistics.fmean(c) for c in zip(*points)]


def sitl_robot_events(server, kind):
    log = read_log(server.log_path)
    return [(t, d) for t, k, d in events(log) if k == kind]


def supervisor_states(server, robot) -> list[tuple[float, str]]:
    return [(t, d["state"]) for t, d in sitl_robot_events(server, "supervisor") if d["robot"] == robot]


def controller_switches(server, robot) -> list[int]:
    return [d["value"] for _, d in sitl_robot_events(server, "controller_switch") if d["robot"] == robot]


def landed_by_the_flight(server, robot):
    """The high-level land, then the disarm (Flying -> Reset) that stops the motors."""
    lands = [t for t, d in sitl_robot_events(server, "hl_command") if d["robot"] == robot and d["command"] == "land"]
    resets = [t for t, state in supervisor_states(server, robot) if state == "reset"]
    assert lands and resets and resets[-1] > lands[-1], robot


# -- the seed's hover, flown --------------------------------------------------------------


def test_fly_takes_off_switches_hovers_with_the_qp_formation_and_lands(tmp_path):
    # firmware defaults on board: the QP hover below only happens if the upload worked
    with sitl(sitl_spec(tmp_path), tmp_path, "--params", "defaults", robots=2) as server:
        spec = fly_spec(tmp_path, server.base)
        flight = Fly(spec, tmp_path)
        code = flight.finish(timeout=90)
    out = flight.output
    assert code == 0, out
    for check in ("firmware", "payload controller", "battery", "parameters", "controller", "mocap rate", "estimates"):
        assert f"PASS     {check}:" in out
    # learned from the robots: 2026.08's out-of-tree entry
    assert "PASS     payload controller: stabilizer.controller 6 on every robot" in out
    assert "completed: the team flew the reference and landed" in out
    assert out.count("landed, motors off") == 2

    log = read_log(flight.log_path)
    assert log.metadata["mode"] == "flight" and not log.truncated
    phases = phase_times(log)
    order = ["connect", "preflight", "takeoff", "taut", "switch", "track", "switch_back", "land"]
    assert list(phases) == order
    assert [m["detail"]["phase"] for _, m in log.messages("/events") if m["kind"] == "phase"] == order
    # the hover of the last half second before the switch back: the seed's QP formation
    t1 = phases["switch_back"]
    load = mean_position(log, "/payload/state", t1 - 0.5, t1)
    robots = [mean_position(log, f"/robots/{r}/state", t1 - 0.5, t1) for r in ("cf1", "cf2")]
    assert load == pytest.approx([0.0, 0.0, 0.0], abs=0.02)  # the reference
    for r in robots:
        d = [a - b for a, b in zip(r, load)]
        assert math.degrees(math.acos(d[2] / math.hypot(*d))) == pytest.approx(20.0, abs=2.0)
    assert robots[0][1] - load[1] > 0.25 and robots[1][1] - load[1] < -0.25  # opposite sides
    assert math.dist(robots[0], robots[1]) == pytest.approx(0.68, abs=0.05)
    solved = [m for _, m in log.messages("/robots/cf1/allocation")]
    assert solved and all(m["method"] == "qp" for m in solved) and solved[-1]["status"] == "solved"
    ref = [m["position"] for t, m in log.messages("/payload/reference") if t / 1e9 > t1 - 0.5]
    assert ref and all(p == pytest.approx([0, 0, 0], abs=1e-6) for p in ref)
    # landed: down at the landing height, then the motors off by the high-level stop
    [off] = [t for t, k, d in events(log, ("arming",)) if d["armed"] is False]
    for robot in ("cf1", "cf2"):
        z = [m["position"][2] for t, m in log.messages(f"/robots/{robot}/state") if phases["land"] < t / 1e9 < off]
        assert z[0] > 0.8 and z[-1] < 0.15  # from the hover down to the landing height (0 m)
    assert log.messages("/summary")[-1][1]["status"] == "completed"

    # the SITL saw: the upload, the switch, the land, motors off; positions at the stated rate
    for robot in ("cf1", "cf2"):
        landed_by_the_flight(server, robot)
        lands = [d for _, d in sitl_robot_events(server, "hl_command") if d["robot"] == robot and d["command"] == "land"]
        assert len(lands) == 1
        # booted on the payload controller (6), the upload's 1, the switch to 6, back to 1
        assert controller_switches(server, robot) == [1, 6, 1]
    sitl_log = read_log(server.log_path)
    counts = sitl_log.messages("/summary")[-1][1]["robots"]
    frames = [t / 1e9 for t, m in log.messages("/mocap/frames")]
    window = frames[-1] - frames[0]
    summary = log.messages("/summary")[-1][1]
    for robot in ("cf1", "cf2"):
        c = counts[robot]
        # own position, the other robot's and the payload's, one packed packet per frame
        assert c["external_positions"] == c["team_positions"] == c["payload_positions"]
        assert c["external_positions"] == summary["robots"][robot]["position_packets"]
        assert c["external_positions"] / window == pytest.approx(100.0, rel=0.1)
        assert c["setpoints"] == summary["robots"][robot]["setpoints"] + 1  # + cflib's parting zero thrust

    # `cabletrans report` reads a flight like a simulation
    done = subprocess.run(
        [sys.executable, "-m", "cabletrans_cli", "report", str(flight.log_path), "--out", str(tmp_path / "report")],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "report" / "report.html").exists()
    assert "the payload controller's phase of the flight" in done.stdout
    # over the payload controller's phase, the seed's QP hover: cables ~19.8 deg, robots 0.679 m apart
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())["runs"][0]["metrics"]
    assert metrics["cable_angle_settled_deg"] == pytest.approx(19.8, abs=0.3)
    assert metrics["min_distance_settled_m"] == pytest.approx(0.679, abs=0.005)
    assert metrics["min_distance_m"] > 0.6  # the way into the formation, from the sagged one
    assert metrics["duration_s"] == pytest.approx(phases["switch_back"] - phases["track"], abs=0.05)


def test_fly_learns_the_out_of_tree_entry_of_an_older_release(tmp_path):
    """Up to 2023.11 the out-of-tree controller was stabilizer.controller 5 (and there was no
    Lee): the flight asks the robots, not its own table."""
    with sitl(sitl_spec(tmp_path), tmp_path, "--release", "2023.11", robots=2) as server:
        flight = Fly(fly_spec(tmp_path, server.base, duration=1.0), tmp_path)
        code = flight.finish(timeout=90)
    assert code == 0, flight.output
    assert "PASS     payload controller: stabilizer.controller 5 on every robot" in flight.output
    for robot in ("cf1", "cf2"):
        assert controller_switches(server, robot) == [1, 5, 1]
    notes = [d for _, k, d in events(read_log(flight.log_path), ("controller_switch",))]
    assert [n["values"] for n in notes] == [{"cf1": 5, "cf2": 5}, {"cf1": 1, "cf2": 1}]
    assert all(not n["unconfirmed"] for n in notes)


def test_a_robot_without_the_payload_controller_fails_the_preflight_before_arming(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, "--firmware", "stock", robots=2) as server:
        flight = Fly(fly_spec(tmp_path, server.base), tmp_path)
        code = flight.finish(timeout=60)
    out = flight.output
    assert code == 1 and "Unable to find" not in out, out
    [fail] = [line for line in out.splitlines() if line.startswith("FAIL")]
    assert fail == ("FAIL     firmware: cf1, cf2 do not run the cabletrans payload controller (no "
                    "ctrlPayload.controller among the parameters): flash firmware/crazyflie (docs/firmware.md)")
    kinds = {k for _, k, _ in events(read_log(server.log_path))}
    assert not kinds & {"arming", "hl_command", "stand_released", "controller_switch"}
    counts = read_log(server.log_path).messages("/summary")[-1][1]["robots"]
    assert all(c["setpoints"] == 0 for c in counts.values())


def test_fly_flies_the_seed_flight_from_the_floor_in_the_hybrid_sitl(tmp_path):
    """paper_flight_qp.yaml: robots and payload on the SITL's floor (hybrid physics), takeoff,
    taut cables measured by mocap, the payload lifted and hovered at 0.4 m, set down, landed."""
    pytest.importorskip("mujoco")
    data = yaml.safe_load((ROOT / "experiments" / "paper_flight_qp.yaml").read_text())
    base = free_base_port(2)
    for i, robot in enumerate(data["robots"]):
        robot["uri"] = f"udp://127.0.0.1:{base + i}"
    data["duration"] = 4.0
    spec = tmp_path / "flight.yaml"
    spec.write_text(yaml.safe_dump(data))
    with sitl(spec, tmp_path, robots=2, base=base) as server:
        flight = Fly(spec, tmp_path)
        code = flight.finish(timeout=120)
    out = flight.output
    assert code == 0, out
    assert "completed: the team flew the reference and landed" in out and out.count("landed, motors off") == 2
    sitl_log = read_log(server.log_path)
    sitl_events = events(sitl_log)
    assert "stand_released" not in {k for _, k, _ in sitl_events}  # it started on the floor
    lifted = [t for t, k, d in sitl_events if k == "contact_end" and d["bodies"] == ["ground", "payload"]]
    set_down = [t for t, k, d in sitl_events if k == "contact" and d["bodies"] == ["ground", "payload"]]
    assert lifted and set_down and set_down[-1] > lifted[0]
    for robot in ("cf1", "cf2"):
        landed_by_the_flight(server, robot)
    done = subprocess.run(
        [sys.executable, "-m", "cabletrans_cli", "report", str(flight.log_path), "--out", str(tmp_path / "report")],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())["runs"][0]["metrics"]
    assert metrics["cable_angle_settled_deg"] == pytest.approx(19.8, abs=0.5)
    assert metrics["min_distance_settled_m"] == pytest.approx(0.505, abs=0.01)
    assert metrics["violation_share_pct"] == 0.0


# -- dry run ---------------------------------------------------------------------------------


def test_dry_run_uploads_and_checks_but_never_arms_or_sends_a_setpoint(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, "--params", "defaults", robots=2) as server:
        spec = fly_spec(tmp_path, server.base)
        flight = Fly(spec, tmp_path, "--dry-run")
        code = flight.finish(timeout=60)
    out = flight.output
    assert code == 0, out
    assert "dry run passed" in out and "PASS     parameters:" in out and "PASS     mocap rate:" in out
    assert "phase    takeoff" not in out
    sitl_log = read_log(server.log_path)
    counts = sitl_log.messages("/summary")[-1][1]["robots"]
    kinds = {k for _, k, _ in events(sitl_log)}
    for robot in ("cf1", "cf2"):
        assert counts[robot]["setpoints"] == 0  # not even cflib's parting zero-thrust one
        assert counts[robot]["external_positions"] > 50  # the mocap check forwarded positions
    assert not kinds & {"arming", "hl_command", "emergency_stop", "stand_released"}
    for robot in ("cf1", "cf2"):
        assert controller_switches(server, robot) == [1]  # the upload's single-robot controller, nothing else
        assert [state for _, state in supervisor_states(server, robot)][-1] == "ready_to_fly"
    # the upload did happen (firmware defaults -> the spec's values)
    params = {(d["robot"], d["name"]): d["value"] for _, k, d in events(sitl_log) if k == "param"}
    assert params[("cf1", "ctrlPayload.massP")] == pytest.approx(0.010)
    assert params[("cf2", "ctrlHyperplanes.r1h0y")] == pytest.approx(0.1091)
    assert params[("cf2", "ctrlTeam.payloadId")] == 255
    log = read_log(flight.log_path)
    assert log.metadata["dry_run"] == "true" and not log.truncated
    assert list(phase_times(log)) == ["connect", "preflight"]
    assert "/payload/reference" not in log.topics()


# -- faults ----------------------------------------------------------------------------------


def _fly_until_tracking(tmp_path, server, **flight):
    spec = fly_spec(tmp_path, server.base, duration=20.0, **flight)
    f = Fly(spec, tmp_path)
    f.wait_for("phase    track", timeout=60)
    time.sleep(1.0)
    return f


def test_ctrl_c_mid_flight_lands_the_team(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, robots=2) as server:
        flight = _fly_until_tracking(tmp_path, server)
        flight.proc.send_signal(signal.SIGINT)
        code = flight.finish()
    assert code == 130, flight.output
    assert "abort    Ctrl-C" in flight.output and "interrupted (Ctrl-C): the team was landed" in flight.output
    for robot in ("cf1", "cf2"):
        landed_by_the_flight(server, robot)
    log = read_log(flight.log_path)
    assert not log.truncated
    kinds = [k for _, k, _ in events(log)]
    assert kinds.index("abort") < kinds.index("land") and kinds[-1] == "exit"
    assert "abort_landing" in phase_times(log)


def test_a_dropped_link_stops_the_lost_robot_at_once_and_lands_the_others(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, robots=2) as server:
        flight = _fly_until_tracking(tmp_path, server)
        with MocapClient(server.mocap_port) as control:
            assert control.mute("cf2")["ok"]  # cf2's radio link is gone for good
        code = flight.finish()
    out = flight.output
    assert code == 1, out
    assert "abort    cf2: link lost (no packet for" in out
    assert "robot    cf2        link lost" in out and "emergency stop sent" in out
    log = read_log(flight.log_path)
    assert not log.truncated
    [(lost, _, _)] = events(log, ("link_lost",))
    [(stop, _, detail)] = [e for e in events(log, ("emergency_stop",)) if e[2].get("robot") == "cf2"]
    assert 0.0 <= stop - lost < 0.1  # at once, not after the others have landed
    # cf2 heard nothing more (not even the emergency stop): its supervisor's commander watchdog
    # levelled it after 0.5 s and locked it after 2 s
    states = [state for _, state in supervisor_states(server, "cf2")]
    assert states[-3:] == ["warning_level_out", "except_free_fall", "locked"]
    [fall] = [d for _, d in sitl_robot_events(server, "supervisor") if d["robot"] == "cf2" and d["state"] == "except_free_fall"]
    assert fall["because"] == ["commander watchdog"]
    # cf1 was landed; its outcome is what the SITL says became of it: cf2's dead weight on its
    # cable takes cf1 down, and without contact physics the SITL freezes the team on its floor
    [(land, detail)] = [(t, d) for t, d in sitl_robot_events(server, "hl_command")
                        if d["robot"] == "cf1" and d["command"] == "land"]
    [line] = [line for line in out.splitlines() if line.startswith("robot    cf1")]
    frozen = [t for t, _ in sitl_robot_events(server, "frozen")]
    if "landed, motors off" in line:  # then the team was not down on the floor before its landing ended
        assert not frozen or frozen[0] >= land + detail["duration"]
    else:  # the team reached the floor while cf1 was still flown: its supervisor's crashed bit
        assert frozen and "stopped in flight by its own supervisor (crashed)" in line
    assert "the team was landed" not in out
    assert log.messages("/summary")[-1][1]["status"] == "aborted"


def test_a_robot_emergency_stopped_in_the_air_is_a_fault_not_a_completed_flight(tmp_path):
    """Someone else's emergency stop reaches cf2 mid-flight: its supervisor locks it, and the
    flight sees that in supervisor.info, lands cf1 and says what became of cf2."""
    with sitl(sitl_spec(tmp_path), tmp_path, robots=2) as server:
        flight = _fly_until_tracking(tmp_path, server)
        with MocapClient(server.mocap_port) as control:
            assert control.emergency_stop("cf2")["ok"]
        code = flight.finish()
    out = flight.output
    assert code == 1, out
    assert "abort    cf2: stopped in flight by its own supervisor (locked" in out
    assert "completed" not in out and "the team was landed" not in out
    [line] = [line for line in out.splitlines() if line.startswith("robot    cf2")]
    assert "stopped in flight by its own supervisor (locked" in line
    lands = [d["robot"] for _, d in sitl_robot_events(server, "hl_command") if d["command"] == "land"]
    assert "cf1" in lands and "cf2" not in lands
    assert read_log(flight.log_path).messages("/summary")[-1][1]["status"] == "aborted"


def test_a_mocap_gap_lands_the_team(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, robots=2) as server:
        flight = _fly_until_tracking(tmp_path, server)
        with MocapClient(server.mocap_port) as control:
            assert control.pause()["ok"]  # frames stop until resumed (never, here)
        code = flight.finish()
    out = flight.output
    assert code == 1, out
    assert "abort    mocap: no complete frame for 0.2" in out
    assert out.count("landed, motors off") == 2
    for robot in ("cf1", "cf2"):
        landed_by_the_flight(server, robot)
    # back on the single-robot controller before the landing
    assert controller_switches(server, "cf1") == [1, 6, 1]
    assert not read_log(flight.log_path).truncated


# -- input and connection errors -------------------------------------------------------------


def test_bad_input_is_one_sentence_and_exit_2(tmp_path):
    base = free_base_port(2)
    spec = fly_spec(tmp_path, base)
    data = yaml.safe_load(spec.read_text())
    del data["robots"][1]["uri"]
    spec.write_text(yaml.safe_dump(data))
    done = subprocess.run([sys.executable, "-m", "cabletrans_cli", "fly", str(spec)], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert done.returncode == 2
    assert "robots[1].uri (cf2): cabletrans fly needs a URI for every robot" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    data = yaml.safe_load(fly_spec(tmp_path, base).read_text())
    del data["flight"]
    spec.write_text(yaml.safe_dump(data))
    done = subprocess.run([sys.executable, "-m", "cabletrans_cli", "fly", str(spec)], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert done.returncode == 2 and "needs the spec's flight section" in done.stderr


def test_a_silent_robot_fails_the_connection_naming_it(tmp_path):
    with sitl(sitl_spec(tmp_path), tmp_path, robots=2) as server:
        spec = fly_spec(tmp_path, server.base, timeouts={"connect": 2.0})
        data = yaml.safe_load(spec.read_text())
        silent = free_base_port(1)
        data["robots"][1]["uri"] = f"udp://127.0.0.1:{silent}"  # nothing listens there
        data["flight"]["mocap"]["port"] = server.mocap_port
        spec.write_text(yaml.safe_dump(data))
        started = time.monotonic()
        flight = Fly(spec, tmp_path)
        code = flight.finish(timeout=30)
        elapsed = time.monotonic() - started
    assert code == 1, flight.output
    assert f"connection failed: nothing was armed (cf2 (udp://127.0.0.1:{silent}):" in flight.output
    assert elapsed < 15
    counts = read_log(server.log_path).messages("/summary")[-1][1]["robots"]
    assert counts["cf1"]["setpoints"] == 0


def test_fly_lifts_a_rigid_plate_from_the_floor_to_its_attitude_and_sets_it_down(tmp_path):
    """plate_lift_qp.yaml on the hybrid SITL: the plate's pose reaches the robots on the app
    channel, its reference attitude with the setpoints, blended from how it lay."""
    data = yaml.safe_load((ROOT / "experiments" / "plate_lift_qp.yaml").read_text())
    spec = tmp_path / "plate.yaml"
    spec.write_text(yaml.safe_dump(data))
    names = [r["name"] for r in data["robots"]]
    with sitl(spec, tmp_path, robots=3) as server:
        for i, robot in enumerate(data["robots"]):
            robot["uri"] = f"udp://127.0.0.1:{server.base + i}"
        data["flight"]["mocap"] = {"type": "sitl"}
        fly = tmp_path / "fly.yaml"
        fly.write_text(yaml.safe_dump(data))
        flight = Fly(fly, tmp_path)
        code = flight.finish(timeout=120)
    assert code == 0, flight.output
    assert "completed: the team flew the reference and landed" in flight.output
    log = read_log(flight.log_path)
    phases = phase_times(log)
    states = [(t / 1e9, m) for t, m in log.messages("/payload/state")]
    before = [m["position"][2] for t, m in states if t < phases["switch"]]
    assert before and max(before) < 0.006  # on the floor until the payload controller lifts it
    t1 = phases["switch_back"]
    held = [m for t, m in states if t1 - 1.0 <= t < t1]
    assert len(held) > 40  # the log's 50 Hz
    for m in held:
        assert math.dist(m["position"], (0.0, 0.0, 0.5)) < 0.02
        x, y, z, w = m["orientation"]
        assert math.degrees(2.0 * math.atan2(x, w)) == pytest.approx(10.0, abs=3.0)  # the roll asked for
    assert states[-1][1]["position"][2] < 0.01  # set down again
    counts = read_log(server.log_path).messages("/summary")[-1][1]["robots"]
    sent = log.messages("/summary")[-1][1]["robots"]
    for robot in names:
        # every pose and reference the flight sent reached the app task (UDP on one machine loses none)
        assert counts[robot]["app_packets"] == sent[robot]["pose_packets"] + sent[robot]["reference_packets"]
        assert sent[robot]["pose_packets"] > 100 and sent[robot]["reference_packets"] > 100
