"""A rigid payload on the ground (physics: hybrid): its contact shape rests where hand
computation puts it, its weight on the ground, and the shipped flight lifts the plate from the
floor to its tilted hover with the Python controllers (experiments/plate_lift_qp.yaml)."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import Implementation
from cabletrans_cli.control.trajectory import Hover
from cabletrans_cli.errors import InputError
from cabletrans_cli.inputs import Target, load_config
from cabletrans_cli.log import read_log
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.procedure import PayloadReference
from cabletrans_cli.sim import simulate
from specs import config_of

pytest.importorskip("mujoco")
from cabletrans_cli.physics.hybrid import HybridTeam  # noqa: E402

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
LIFT = EXPERIMENTS / "plate_lift_qp.yaml"
G = 9.81
DT = 0.001
PENETRATION = 3e-4  # m: MuJoCo's soft contact lets a resting body this far into the ground at most


def lift_spec(**payload) -> dict:
    data = yaml.safe_load(LIFT.read_text())
    data["payload"].update(payload)
    return data


def bar_spec() -> dict:
    """The bar of bar_hover_qp.yaml, 1 cm across, lying on the floor, its robots beside it."""
    data = yaml.safe_load((EXPERIMENTS / "bar_hover_qp.yaml").read_text())
    data.update(physics="hybrid", ground={"height": 0.0}, flight={"mocap": {"type": "mock"}})
    data["payload"].update(radius=0.005, position=[0, 0, 0.005])
    for robot, x in zip(data["robots"], (0.4, -0.4)):
        robot["position"] = [x, 0.0, 0.015]
    return data


def tilt(q) -> float:
    """deg of the body z axis from vertical."""
    return math.degrees(math.acos(min(1.0, v.quat_body_z(q)[2])))


def lie(data: dict, seconds: float = 1.0):
    """(config, team, states): the team left alone on the ground, motors off."""
    config = config_of(data)
    team, state = HybridTeam.from_config(config)
    states = [state]
    for _ in range(round(seconds / DT)):
        state, _ = team.step(state, [(0.0,) * 4] * len(config.robots), DT, 1)
        states.append(state)
    return config, team, states


@pytest.mark.parametrize("data", [lift_spec(), bar_spec()], ids=["plate", "bar"])
def test_a_rigid_payload_lying_on_the_ground_rests_there_its_weight_on_the_ground(data):
    config, team, states = lie(data)
    m0, radius = config.payload.mass, config.payload.radius
    assert config.starts_on_ground
    assert team.ground_forces()["payload"] == pytest.approx(m0 * G, rel=1e-6)  # the ground carries it all
    end = states[-1].payload
    # on its face (plate) or its side (bar): the centre `radius` above the ground, level
    assert radius - PENETRATION < end.position[2] <= radius
    assert tilt(end.attitude) < 1e-6
    # it settles into the soft contact within micrometres, then does not slide
    assert max(math.hypot(s.payload.position[0], s.payload.position[1]) for s in states) < 1e-5
    assert math.dist(states[len(states) // 2].payload.position, end.position) < 1e-8
    assert v.norm(end.velocity) < 1e-8


def test_a_plate_set_down_on_a_corner_falls_flat_onto_its_face():
    """The rim: a plate rolled 10 deg, its lowest edge on the ground, tips over onto its face."""
    roll = math.radians(10.0)
    edge = 0.1299 * math.sin(roll)  # m: its two low corners below its centre
    config, team, states = lie(lift_spec(attitude=[10, 0, 0], position=[0, 0, 0.005 + edge]), seconds=1.5)
    assert config.payload_bottom == pytest.approx(0.0, abs=1e-9)
    end = states[-1].payload
    assert tilt(end.attitude) < 0.05
    assert 0.005 - PENETRATION < end.position[2] <= 0.005
    assert team.ground_forces()["payload"] == pytest.approx(config.payload.mass * G, rel=1e-3)


def test_where_a_rigid_payload_starts_is_judged_by_its_lowest_point():
    assert config_of(lift_spec(position=[0, 0, 0.0055])).starts_on_ground  # within 1 mm of its face
    hanging = lift_spec(position=[0, 0, 0.5])
    for robot in hanging["robots"]:
        del robot["position"]  # on their taut cables
    assert not config_of(hanging).starts_on_ground
    with pytest.raises(InputError) as info:
        config_of(lift_spec(position=[0, 0, 0.002]))
    assert str(info.value) == ("x.yaml: payload.position: the payload's lowest point (its centre or an attachment "
                               "point, less payload.radius) is 0.003 m below ground.height (0)")


def test_a_robot_starts_within_its_cable_of_its_attachment_point():
    data = lift_spec()
    data["robots"][0]["position"] = [1.2, 0.0, 0.015]  # 1.2 m from the centre, 1.05 m from its corner
    with pytest.raises(InputError) as info:
        config_of(data)
    assert str(info.value) == ("x.yaml: robots[0].position: 1.05 m from its attachment point at the start, "
                               "beyond its 1 m cable")


def test_the_lift_blends_the_attitude_from_where_the_payload_lies_onto_the_reference():
    held = v.quat_from_euler(math.radians(10.0), 0.0, 0.0)
    lying = v.IDENTITY_QUAT
    T = 2.0
    reference = PayloadReference((0.0, 0.0, 0.005), Hover((0.0, 0.0, 0.5)), 3.0, T, 4.0, (lying, held, v.ZERO))
    start, middle, end = (reference(3.0 + tau).payload_attitude for tau in (0.0, T / 2, T))
    assert start.attitude == pytest.approx(lying) and start.body_rate == pytest.approx(v.ZERO)
    assert tilt(middle.attitude) == pytest.approx(5.0)  # the minimum-jerk profile's half-way point
    # its peak rate there: 15/8 of the mean, about the roll axis
    assert middle.body_rate == pytest.approx((1.875 * math.radians(10.0) / T, 0.0, 0.0))
    assert end.attitude == pytest.approx(held) and end.body_rate == pytest.approx(v.ZERO, abs=1e-12)
    assert reference(9.5).payload_attitude.attitude == pytest.approx(held)  # the hold
    assert reference(3.0 + T / 2).position[2] == pytest.approx((0.005 + 0.5) / 2)  # the position alike


# -- the flight ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lift(tmp_path_factory):
    config = load_config(LIFT, Target.sim)
    path = tmp_path_factory.mktemp("lift") / "lift.mcap"
    result = simulate(config, path)
    return config, result, read_log(path)


def samples(log, topic):
    return [(t / 1e9, m) for t, m in log.messages(topic)]


def phase_times(log) -> dict[str, float]:
    return {m["detail"]["phase"]: t / 1e9 for t, m in log.messages("/events") if m["kind"] == "phase"}


def test_the_plate_is_lifted_from_the_floor_to_its_tilted_hover_and_set_down(lift):
    config, result, log = lift
    assert result.status is Outcome.completed
    phases = phase_times(log)
    payload = samples(log, "/payload/state")
    radius = config.payload.radius
    # it lies on the floor through the takeoff and the taut hold ...
    before = [m["position"][2] for t, m in payload if t < phases["switch"]]
    assert max(before) <= radius and min(before) > radius - PENETRATION
    # ... leaves it once the payload controller pulls, and not before
    ends = [t for t, m in log.messages("/events") if m["kind"] == "contact_end" and m["detail"]["bodies"] == ["ground", "payload"]]
    assert len(ends) == 1 and phases["switch"] <= ends[0] / 1e9 < phases["switch"] + 0.1
    # the last second of the hover: within 1 mm of [0, 0, 0.5] and 1 deg of its 10 deg roll
    held = v.quat_from_euler(math.radians(10.0), 0.0, 0.0)
    settled = [m for t, m in payload if phases["switch_back"] - 1.0 <= t < phases["switch_back"]]
    assert max(math.dist(m["position"], (0.0, 0.0, 0.5)) for m in settled) < 1e-3
    assert max(angle(m["orientation"], held) for m in settled) < 1.0
    # set down at the end on its face
    assert payload[-1][1]["position"][2] == pytest.approx(radius, abs=PENETRATION)
    assert tilt(payload[-1][1]["orientation"]) < 0.5


def test_while_the_plate_hovers_the_thrusts_carry_the_team_and_the_cables_its_weight(lift):
    config, result, log = lift
    phases = phase_times(log)
    window = (phases["switch_back"] - 1.0, phases["switch_back"])
    payload = [m for t, m in samples(log, "/payload/state") if window[0] <= t < window[1]]
    lifted, held = [], []
    for r in config.robots:
        states = [m for t, m in samples(log, f"/robots/{r.name}/state") if window[0] <= t < window[1]]
        thrusts = [m for t, m in samples(log, f"/robots/{r.name}/actuation") if window[0] <= t < window[1]]
        cables = [m for t, m in samples(log, f"/robots/{r.name}/cable") if window[0] <= t < window[1]]
        lifted.append(np.mean([a["thrust"] * v.quat_body_z(s["orientation"])[2] for s, a in zip(states, thrusts)]))
        # the vertical part of the tension, along the cable from its attachment point up to the robot
        ends = [v.add(p["position"], v.mat_vec(v.quat_to_matrix(p["orientation"]), r.attachment)) for p in payload]
        held.append(np.mean([c["tension"] * v.normalize(v.sub(s["position"], e))[2]
                             for c, s, e in zip(cables, states, ends)]))
    # at rest the motors carry the whole team, the cables the payload
    assert sum(lifted) == pytest.approx((config.payload.mass + sum(r.model.mass for r in config.robots)) * G, rel=1e-4)
    assert sum(held) == pytest.approx(config.payload.mass * G, rel=1e-4)


def test_no_cable_stretches_beyond_its_length_and_no_robots_collide(lift):
    config, result, log = lift
    payload = [m for _, m in log.messages("/payload/state")]
    worst = 0.0
    for r in config.robots:
        robot = [m for _, m in log.messages(f"/robots/{r.name}/state")]
        for p, q in zip(payload, robot):
            end = v.add(p["position"], v.mat_vec(v.quat_to_matrix(p["orientation"]), r.attachment))
            worst = max(worst, math.dist(q["position"], end) - r.cable.length)
    assert worst < 2e-5  # m: the tendon's give under the lift's loads (its soft constraint)
    assert result.collisions == [] and result.min_distance > 3 * config.collision_distance


def angle(q, r) -> float:
    """deg between two attitudes."""
    R, Rr = (np.array(v.quat_to_matrix(x)).reshape(3, 3) for x in (q, r))
    return math.degrees(math.acos(min(1.0, (np.trace(Rr.T @ R) - 1.0) / 2.0)))


def test_the_bar_is_lifted_level_and_its_robots_kept_apart(tmp_path):
    """The bar of bar_hover_qp.yaml from the floor to a hover at 0.5 m: its two cables, on one
    line through it, cannot turn it about that line; the QP's hyperplanes keep the robots apart."""
    data = bar_spec()
    data.update(duration=3.0, reference={"type": "hover", "position": [0, 0, 0.5]})
    config = config_of(data)
    result = simulate(config, tmp_path / "bar.mcap")
    log = read_log(tmp_path / "bar.mcap")
    assert result.status is Outcome.completed
    phases = phase_times(log)
    settled = [m for t, m in samples(log, "/payload/state") if phases["switch_back"] - 0.5 <= t < phases["switch_back"]]
    assert max(math.dist(m["position"], (0.0, 0.0, 0.5)) for m in settled) < 2e-3
    assert max(tilt(m["orientation"]) for m in settled) < 0.1
    assert result.collisions == [] and result.min_distance > config.collision_distance


@pytest.mark.parametrize("attachments, geoms", [
    ([(0.0, 0.0, 0.0)] * 2, {"sphere": 1}),  # every cable at the centre: the point mass's sphere
    ([(0.03, 0.0, 0.0), (-0.03, 0.0, 0.0)], {"capsule": 1}),  # a bar
    ([(0.15, 0.0, 0.0), (-0.075, 0.13, 0.0), (-0.075, -0.13, 0.0)], {"mesh": 1, "capsule": 3}),  # a plate and its rim
    ([(0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1)], {"mesh": 1}),  # spanning space, with the centre
])
def test_the_contact_shape_follows_the_points_it_is_made_of(attachments, geoms):
    import mujoco

    from cabletrans_cli.physics.hybrid import payload_shape

    asset, shape = payload_shape(attachments, 0.005)
    assert {kind: shape.count(f'type="{kind}"') for kind in geoms} == geoms
    # six walls 1 m from the centre, facing it: how near the shape comes to each is its reach
    walls = "".join(f'<geom type="plane" size="1 1 1" pos="{1.0 * a} {1.0 * b} {1.0 * c}" zaxis="{-a} {-b} {-c}"/>'
                    for a, b, c in np.vstack([np.eye(3), -np.eye(3)]))
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><asset>{asset}</asset><worldbody>{walls}<body><freejoint/>'
        f'<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>{shape}</body></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    points = np.array([(0.0, 0.0, 0.0), *attachments])
    for wall, u in enumerate(np.vstack([np.eye(3), -np.eye(3)])):
        gap = min(mujoco.mj_geomDistance(model, data, wall, g, 2.0, None) for g in range(6, model.ngeom))
        # along each axis: the farthest point and the radius beyond it (MuJoCo keeps meshes in float32)
        assert 1.0 - gap == pytest.approx(max(points @ u) + 0.005, abs=1e-7)


def test_the_firmware_lifts_the_plate_as_the_python_controllers_do(lift, tmp_path):
    """The same flight with the C controllers: through the floor contact and the cables going
    taut they stay within float32's rounding of each other (measured: 1e-7 m, 1e-5 deg at the
    hover's end; the bounds are tests/test_firmware_rigid.py's)."""
    _, python, log = lift
    config = load_config(LIFT, Target.sim, implementation=Implementation.firmware)
    firmware = simulate(config, tmp_path / "firmware.mcap")
    assert firmware.status is Outcome.completed and firmware.qp_failures == 0 and not firmware.collisions
    fw_log = read_log(tmp_path / "firmware.mcap")

    def at_switch_back(run_log):
        t1 = phase_times(run_log)["switch_back"]
        return [m for t, m in samples(run_log, "/payload/state") if t <= t1][-1]

    a, b = at_switch_back(log), at_switch_back(fw_log)
    assert math.dist(a["position"], b["position"]) < 1e-5
    qa, qb = a["orientation"], b["orientation"]
    assert math.degrees(2.0 * math.acos(min(1.0, abs(sum(x * y for x, y in zip(qa, qb)))))) < 1e-3
