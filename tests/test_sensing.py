"""The sensing model (cabletrans_cli.sensing): motion-capture frames over the radio and each
robot's own estimate. Latency shifts a measurement by the stated delay, noise has the stated
standard deviation, a lost frame holds the last value, a seed reproduces a run; and in closed
loop each robot's controller sees its own noise, so the robots' allocations differ."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from cabletrans_cli import sim
from cabletrans_cli.control.track import PayloadTrack
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.log import read_log
from cabletrans_cli.physics.state import State
from cabletrans_cli.sensing import Sensing
from cabletrans_cli.state import PayloadState, RobotState
from specs import config_of

ROOT = Path(__file__).resolve().parent.parent
HOVER = yaml.safe_load((ROOT / "experiments" / "paper_hover_qp.yaml").read_text())
DT = 0.002  # s, the seed's control period


def moving(t: float) -> State:
    """Both robots and the payload at x = t, y = k, moving at 1 m/s along x."""
    robot = lambda y: RobotState((t, y, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))  # noqa: E731
    return State(t, (robot(0.5), robot(-0.5)), PayloadState((t, 0.0, 0.0), (1.0, 0.0, 0.0)))


def sensing(**section) -> Sensing:
    config = config_of({**HOVER, "sensing": section})
    return Sensing(config, moving(0.0))


def run_views(model: Sensing, ticks: int):
    """(time, views) at every tick of the moving team."""
    return [(k * DT, model.views(moving(k * DT))) for k in range(ticks)]


def test_a_frame_arrives_after_latency_and_radio_delay_and_holds_until_the_next():
    model = sensing(mocap={"rate": 100, "latency": 0.01}, radio={"delay": 0.004})
    for t, views in run_views(model, 1000)[20:]:
        for view in views:
            age = t - view.frame.captured
            assert 0.014 - 1e-9 <= age < 0.024 + 1e-9  # the newest frame 14 ms old or more: frames every 10 ms
            assert round(view.frame.captured / 0.01, 6).is_integer()
            assert view.frame.payload[0] == pytest.approx(view.frame.captured, abs=1e-12)  # where it was at capture


def test_without_latency_a_frame_is_seen_at_the_tick_it_is_captured():
    model = sensing(mocap={"rate": 100})
    for t, views in run_views(model, 200):
        assert views[0].frame.captured == pytest.approx(math.floor(t / 0.01 + 1e-9) * 0.01, abs=1e-12)


def test_mocap_noise_has_the_stated_standard_deviation_per_axis():
    sigma = (0.001, 0.002, 0.004)
    model = sensing(seed=7, mocap={"rate": 500, "noise": list(sigma)})
    errors = []
    for t, views in run_views(model, 20_000)[1:]:
        frame = views[0].frame
        errors.append(np.subtract(frame.payload, (frame.captured, 0.0, 0.0)))
    std = np.std(errors, axis=0)
    assert np.allclose(std, sigma, rtol=0.03)
    assert np.allclose(np.mean(errors, axis=0), 0.0, atol=1e-4)


def test_the_estimate_has_the_stated_noise_and_lag():
    model = sensing(seed=3, estimate={"position_noise": 0.002, "velocity_noise": 0.05, "rate_noise": 0.1})
    samples = [(t, views[1].robot) for t, views in run_views(model, 20_000)]
    position = np.array([np.subtract(r.position, (t, -0.5, 1.0)) for t, r in samples])
    velocity = np.array([np.subtract(r.velocity, (1.0, 0.0, 0.0)) for _, r in samples])
    rate = np.array([r.body_rate for _, r in samples])
    assert np.allclose(position.std(axis=0), 0.002, rtol=0.03)
    assert np.allclose(velocity.std(axis=0), 0.05, rtol=0.03)
    assert np.allclose(rate.std(axis=0), 0.1, rtol=0.03)
    # a first-order lag of 0.1 s behind a ramp: 1 m/s * 0.1 s behind once settled
    lagged = sensing(estimate={"lag": 0.1})
    t, views = run_views(lagged, 1000)[-1]
    assert t - views[0].robot.position[0] == pytest.approx(0.1, rel=0.02)


def test_a_lost_frame_holds_the_last_value_and_each_robot_loses_its_own():
    model = sensing(seed=11, mocap={"rate": 100}, radio={"loss": 0.5})
    previous = None
    held = differ = 0
    for t, views in run_views(model, 5000):
        if previous is not None:
            for now, before in zip(views, previous):
                if now.frame.captured == before.frame.captured:
                    held += 1
                    assert now.frame == before.frame  # the same frame, values and all
        differ += views[0].frame.captured != views[1].frame.captured
        previous = views
    assert held > 0 and differ > 500  # half the frames lost, for each robot on its own


def test_a_dropped_frame_is_lost_to_every_robot():
    model = sensing(seed=5, mocap={"rate": 100, "drop": 0.5})
    captured = {views[0].frame.captured for _, views in run_views(model, 5000)}
    assert 400 < len(captured) < 600  # about half of the 1000 frames
    for _, views in run_views(sensing(seed=5, mocap={"rate": 100, "drop": 0.5}), 5000):
        assert views[0].frame.captured == views[1].frame.captured


def test_positions_are_rounded_to_the_packed_resolution():
    model = sensing(mocap={"rate": 100, "noise": [0.003, 0.003, 0.003], "resolution": 0.001})
    for _, views in run_views(model, 500):
        for x in views[0].frame.payload:
            assert abs(x * 1000 - round(x * 1000)) < 1e-6


def test_the_same_seed_gives_the_same_views():
    section = {"seed": 9, "mocap": {"noise": [0.001] * 3}, "radio": {"loss": 0.2}, "estimate": {"position_noise": 0.001}}
    a, b = run_views(sensing(**section), 300), run_views(sensing(**section), 300)
    assert a == b
    assert a != run_views(sensing(**{**section, "seed": 10}), 300)


def test_the_python_payload_tracker_is_the_firmware_s():
    rng = np.random.default_rng(0)
    python, c = PayloadTrack(0.9), ffi.new("ct_track *")
    lib.ct_track_reset(c)
    for _ in range(500):
        position, dt = tuple(rng.normal(size=3).tolist()), float(rng.choice([0.0, 0.01, 0.02]))
        python.update(position, dt)
        lib.ct_track_update(c, 0.9, position, dt)
        assert np.allclose(python.velocity, (c.velocity.x, c.velocity.y, c.velocity.z), rtol=1e-4, atol=1e-3)
        assert np.allclose(python.position, (c.position.x, c.position.y, c.position.z), atol=1e-6)


REALISTIC = {
    "seed": 1,
    "mocap": {"rate": 100, "latency": 0.01, "noise": [0.0005] * 3, "resolution": 0.001},
    "radio": {"delay": 0.005, "loss": 0.01},
    "estimate": {"position_noise": 0.001, "velocity_noise": 0.01, "attitude_noise": 0.005, "rate_noise": 0.01},
}


@pytest.mark.parametrize("implementation", ["python", "firmware"])
def test_each_robot_allocates_from_its_own_view_and_keeps_its_half_space(implementation, tmp_path):
    data = {**HOVER, "sensing": REALISTIC}
    data["controller"] = {**HOVER["controller"], "implementation": implementation}
    config = config_of(data)
    result = sim.simulate(config, tmp_path / "a.mcap")
    assert result.status.name == "completed" and result.rms_error < 0.02
    log = read_log(tmp_path / "a.mcap")
    names = config.robot_names
    first, second = (log.messages(f"/robots/{r}/allocation") for r in names)
    # each robot tracks the payload from the frames it received: after a lost one their views,
    # and so their QPs, part
    gaps = [float(np.max(np.abs(np.subtract(a["mu"], b["mu"])))) for (_, a), (_, b) in zip(first, second)]
    assert sum(gap > 1e-6 for gap in gaps) > 0.5 * len(gaps) and max(gaps) > 1e-4
    truth = {r: log.messages(f"/robots/{r}/state") for r in names}
    payload = log.messages("/payload/state")
    for i, r in enumerate(names):
        views = log.messages(f"/robots/{r}/view")
        assert len(views) == len(truth[r])
        error = [math.dist(v["position"], s["position"]) for (_, v), (_, s) in zip(views, truth[r])]
        assert 0.0005 < np.median(error) < 0.005  # its own noisy estimate, not the truth
        normal = np.array(config.robots[i].hyperplanes[0].normal)
        normal /= np.linalg.norm(normal)
        # the cable (robot - payload) stays on the allowed side of its plane through the payload,
        # within the margin docs/physics.md states
        side = [float(normal @ np.subtract(s["position"], p["position"])) for (_, s), (_, p) in zip(truth[r], payload)]
        assert max(side) < 0.005


def test_the_sitl_stream_sends_frames_as_the_model_has_them():
    """The SITL's motion-capture stream with a spec's sensing: noisy, rounded frames, sent
    after the latency and the radio delay, some lost."""
    import socket

    import orjson

    from cabletrans_cli.sensing import MocapModel
    from cabletrans_cli.sitl.mocap import MocapStream

    config = config_of({**HOVER, "sensing": {"seed": 2, "mocap": {"latency": 0.01, "noise": [0.002] * 3,
                                                                  "resolution": 0.001, "drop": 0.2},
                                             "radio": {"delay": 0.004}}})
    server, client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with server, client:
        server.bind(("127.0.0.1", 0))
        client.bind(("127.0.0.1", 0))
        client.settimeout(1.0)
        stream = MocapStream(server, config.robot_names, model=MocapModel(config.sensing, np.random.default_rng(2)))
        stream.handle(b'{"cmd": "subscribe"}', client.getsockname(), 0.0)
        assert orjson.loads(client.recv(65536))["ok"]
        client.setblocking(False)
        frames = []
        for k in range(5000):
            t = k * DT
            stream.tick(t, moving(t))
            while True:
                try:
                    frames.append((t, orjson.loads(client.recv(65536))))
                except BlockingIOError:
                    break
    assert 700 < len(frames) < 900  # 1000 frames, a fifth lost
    errors = []
    for sent, frame in frames:
        assert 0.014 - 1e-9 <= sent - frame["t"] < 0.016  # latency and radio delay, to the tick
        x = frame["payload"]["position"][0]
        assert abs(x * 1000 - round(x * 1000)) < 1e-6
        errors.append(x - frame["t"])
    assert np.std(errors) == pytest.approx(math.sqrt(0.002**2 + 0.001**2 / 12), rel=0.1)  # noise and rounding


def test_the_report_shows_each_robot_s_estimation_errors(tmp_path):
    from cabletrans_cli.report.frames import load_run
    from cabletrans_cli.report.metrics import NotAvailable, run_metrics

    sim.simulate(config_of({**HOVER, "sensing": REALISTIC}), tmp_path / "seen.mcap")
    sim.simulate(config_of(HOVER), tmp_path / "truth.mcap")
    seen, truth = run_metrics(load_run(tmp_path / "seen.mcap")), run_metrics(load_run(tmp_path / "truth.mcap"))
    # 1 mm of estimate noise per axis: |error| about 1.5 mm; the payload from 0.5 mm frames
    # rounded to 1 mm; frames 15 ms late at 100 Hz: 15 to 25 ms old
    assert 1.0 < seen["view_position_error_mm"] < 2.5
    assert 0.3 < seen["view_payload_error_mm"] < 3.0
    assert 0.0 < seen["view_payload_velocity_error_mps"] < 0.05
    assert 15.0 <= seen["frame_age_ms"] <= 25.0
    assert isinstance(truth["view_position_error_mm"], NotAvailable)
    assert truth["error_rms_cm"] < seen["error_rms_cm"]  # and its effect: the truth tracks better
    # the tables show the sensing rows beside a run that has them, and leave them out without
    from cabletrans_cli.report import analyse
    from cabletrans_cli.report.tables import comparison_rows

    def groups(paths):
        return {metric.group for metric, _, _ in comparison_rows(analyse(paths))}

    assert "sensing" in groups([tmp_path / "seen.mcap", tmp_path / "truth.mcap"])
    assert "sensing" not in groups([tmp_path / "truth.mcap"])
