"""The SITL's parts in-process: the variable table (C and Python agree), the virtual
Crazyflie's CRTP services and commander, the planner. The end-to-end tests with the real cflib
over UDP are in test_sitl.py."""

import math
from dataclasses import replace
import random
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from cflib.crazyflie.log import LogTocElement
from cflib.crazyflie.param import ParamTocElement
from cflib.utils.encoding import compress_quaternion

from cabletrans_cli.physics import Team
from cabletrans_cli.firmware import table as tv
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.inputs import Target, load_config
from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl.planner import Planner, PlannerState
from cabletrans_cli.sitl.commander import ABS, VELOCITY
from cabletrans_cli.sitl.release import Release
from cabletrans_cli.config import SensingSettings
from cabletrans_cli.sitl.robot import VirtualCrazyflie
from cabletrans_cli.sitl.service import yaw_of
from cabletrans_cli.sitl.supervisor import State
from cabletrans_cli.spec import Experiment

ROOT = Path(__file__).resolve().parent.parent
SPEC = str(ROOT / "experiments" / "paper_hover_qp.yaml")
CLIENT = ("127.0.0.1", 40000)
TYPE_NAMES = ["UINT8", "UINT16", "UINT32", "INT8", "INT16", "INT32", "FLOAT"]
HOMES = [tv.PARAMS, tv.INPUT, tv.OUTPUT, tv.GLUE, tv.STOCK, tv.SITL]


@pytest.fixture(scope="module")
def table():
    return tv.load_table()


@pytest.fixture(scope="module")
def exp():
    return load_config(SPEC, Target.sitl)


def packet(port, channel, data: bytes) -> bytes:
    return crtp.Packet(port, channel, data).encode()


def answers(robot, port, channel, data, t=0.0):
    return [crtp.Packet.decode(d) for d in robot.handle(packet(port, channel, data), CLIENT, t)]


def v_add(a, b):
    return tuple(x + y for x, y in zip(a, b))


def truths(exp):
    """Each robot's true state at the start (the SITL gives its robots nothing else)."""
    return Team.from_config(exp)[1].robots


RNG = random.Random(0)


# -- the table -------------------------------------------------------------------------


def _member_offset(struct_name: str, field: str) -> int:
    parts = []
    for part in field.split("."):
        name, *indices = part.replace("]", "").split("[")
        parts.append(name)
        parts.extend(int(i) for i in indices)
    return ffi.offsetof(struct_name, *parts)


def test_the_c_table_and_the_python_parse_of_the_def_file_agree(table):
    entries = [lib.ct_var_at(i) for i in range(lib.ct_var_count())]
    python = [(p, 1) for p in table.params] + [(v, 0) for v in table.logs]
    assert len(entries) == len(python)
    for c, (var, is_param) in zip(entries, python):
        assert (ffi.string(c.group).decode(), ffi.string(c.name).decode()) == (var.group, var.name)
        assert c.is_param == is_param
        assert TYPE_NAMES[c.type] == var.type.name
        assert HOMES[c.home] == var.home
        if is_param:
            assert bool(c.readonly) == var.readonly
            for got, want in ((c.value, var.default), (c.min, var.minimum), (c.max, var.maximum)):
                assert got == pytest.approx(want, rel=1e-6)
        if var.home in (tv.PARAMS, tv.INPUT, tv.OUTPUT):
            struct_name = {tv.PARAMS: "ct_params", tv.INPUT: "ct_input", tv.OUTPUT: "ct_output"}[var.home]
            assert c.offset == _member_offset(struct_name, var.field)
        else:
            assert c.offset == -1


def test_the_table_holds_what_the_flight_command_needs(table):
    names = {p.full_name for p in table.params}
    for name in ("stabilizer.controller", "ctrlPayload.massP", "ctrlPayload.cableLen", "ctrlPayload.team",
                 "ctrlPayload.index", "ctrlPayload.kpx", "ctrlPayload.alloc", "ctrlQp.maxIter",
                 "ctrlHyperplanes.n0", "ctrlHyperplanes.r9h3a"):
        assert name in names
    logs = {v.full_name for v in table.logs}
    for name in ("stateEstimate.x", "stateEstimate.qw", "pm.vbat", "ctOut.thrust", "ctrlPayload.muX",
                 "ctrlPayload.qpStatus", "ctrlPayload.qpIter", "ctrlPayload.qpUs", "motor.m4"):
        assert name in logs
    for var in table.params + table.logs:
        assert len(var.group) + len(var.name) <= tv.NAME_MAX


def test_table_defaults_match_the_spec_and_vehicle_defaults(table):
    exp = Experiment.model_validate({"name": "d", "robots": [{"name": "a"}], "reference": {"type": "hover"}})
    robot, gains = exp.robots[0], exp.controller.gains
    expected = {
        "ctrlRobot.mass": robot.mass, "ctrlRobot.Jx": robot.inertia[0], "ctrlRobot.arm": robot.arm_length,
        "ctrlRobot.kappa": robot.torque_thrust_ratio, "ctrlRobot.fMax": robot.max_motor_force,
        "ctrlRobot.g": exp.gravity, "ctrlRobot.dt": 1.0 / exp.control_rate,
        "ctrlAtt.kRx": gains.attitude.kr[0], "ctrlAtt.kWz": gains.attitude.komega[2],
        "ctrlPos.kpx": gains.position.kp[0], "ctrlPos.kdz": gains.position.kd[2],
        "ctrlPayload.kpz": gains.payload.kp[2], "ctrlPayload.kdz": gains.payload.kd[2],
        "ctrlPayload.kqx": gains.cable.kq[0], "ctrlPayload.kwx": gains.cable.kw[0],
        "ctrlQp.maxIter": exp.controller.qp.max_iterations,
    }
    for name, value in expected.items():
        assert table.param(name).default == pytest.approx(value), name


@pytest.mark.parametrize(
    "line, problem",
    [
        ("CT_PARAM(ctrlPayload, aNameThatIsFarTooLong, FLOAT, RW, mass, 0, 0, 1, \"\", \"\")", "longer than 24"),
        ("CT_PARAM(other, mass, FLOAT, RW, mass, 0, 0, 1, \"\", \"\")", "outside its param group"),
        ("CT_PARAM(ctrlPayload, m, FLOAT, RW, mass, 5, 0, 1, \"\", \"\")", "outside [0, 1]"),
        ("CT_PARAM(ctrlPayload, m, BOOL, RW, mass, 0, 0, 1, \"\", \"\")", "unknown type"),
        ("CT_PARAM(ctrlPayload, m, FLOAT, RW, mass, 0, 0, 1, \"\")", "takes 10 arguments"),
        ("CT_LOG(ctrlPayload, m, FLOAT, params, mass, \"\", \"\")", "outside its log group"),
    ],
)
def test_a_broken_table_line_is_named(line, problem):
    text = f"CT_PARAM_GROUP_START(ctrlPayload)\n{line}\nCT_PARAM_GROUP_STOP(ctrlPayload)\n"
    with pytest.raises(tv.TableError, match="line 2") as info:
        tv.parse(text)
    assert problem in str(info.value)


def test_duplicates_and_unclosed_groups_are_refused():
    line = 'CT_PARAM(g, m, FLOAT, RW, mass, 0, 0, 1, "", "")\n'
    with pytest.raises(tv.TableError, match="defined twice"):
        tv.parse("CT_PARAM_GROUP_START(g)\n" + line + line + "CT_PARAM_GROUP_STOP(g)\n")
    with pytest.raises(tv.TableError, match="never closed"):
        tv.parse("CT_PARAM_GROUP_START(g)\n" + line)


def test_toc_items_decode_with_cflibs_own_classes(table):
    for p in table.params:
        element = ParamTocElement(p.ident, p.toc_item())
        assert (element.group, element.name) == (p.group, p.name)
        assert element.pytype == p.type.fmt
        assert element.access == (ParamTocElement.RO_ACCESS if p.readonly else ParamTocElement.RW_ACCESS)
    for var in table.logs:
        element = LogTocElement(var.ident, var.toc_item())
        assert (element.group, element.name) == (var.group, var.name)
        assert element.pytype == var.type.fmt.replace("I", "L")


# -- a robot in process ----------------------------------------------------------------------

DT = 0.002


def booted(exp, table, index=0, release=Release(), **kw):
    """A robot powered on at its start state, its supervisor run up to ReadyToFly."""
    robot = VirtualCrazyflie(exp, index, table, release=release, **kw)
    robot.boot(truths(exp)[index], random.Random(0))
    run(robot, 0.0, 0.3, truths(exp)[index])
    assert robot.supervisor.state is State.ready_to_fly
    return robot


def run(robot, t0, t1, truth, each=None):
    """Control ticks from t0 to t1 with the robot held at `truth`; each(t) before every tick."""
    for k in range(round((t1 - t0) / DT)):
        t = t0 + k * DT
        if each is not None:
            each(t)
        robot.control(t, DT, truth)
    return t1


def write(robot, name, value, t=0.0):
    p = robot.params.table.param(name)
    return answers(robot, crtp.PARAM, crtp.PARAM_WRITE, struct.pack("<H", p.ident) + tv.pack(p.type, value), t)


def position_setpoint(robot, position, t):
    answers(robot, crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_POSITION, *position, 0.0), t)


def own_position(robot, position, t):
    item = struct.pack("<Bhhh", robot.localization.address_id, *(round(1000 * c) for c in position))
    answers(robot, crtp.LOCALIZATION, crtp.LOC_POSITION_PACKED, item, t)


def kinds(robot):
    return [e[1] for e in robot.events.items]


# -- boot, controllers, parameters --------------------------------------------------------------


def test_boot_runs_the_supervisor_to_ready_to_fly_on_the_out_of_tree_controller(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    robot.boot(truths(exp)[0], random.Random(0))
    states = []
    run(robot, 0.0, 0.3, truths(exp)[0], lambda t: states.append(robot.supervisor.state))
    # auto-armed through the pre-flight checks, one state per 40 ms supervisor tick
    assert list(dict.fromkeys(states)) == [State.not_initialized, State.preflight_checks_not_passed,
                                          State.preflight_checks_passed, State.arming, State.ready_to_fly]
    bits = robot.supervisor_bits()
    assert bits & (1 << 1) and bits & (1 << 3) and not bits & (1 << 4)  # armed, can fly, not flying
    # an out-of-tree build boots into its controller, which gets the idle high-level
    # commander's null setpoint: zero thrust
    assert robot.onboard.stock["stabilizer.controller"] == 6 == robot.onboard.stock["ctrlPayload.controller"]
    assert robot.stabilizer.glue.ticks == round(0.3 / DT)
    assert robot.stabilizer.glue.command == lib.CT_COMMAND_STOP
    assert robot.stabilizer.forces == (0.0,) * 4 and robot.onboard.output.thrust == 0.0


@pytest.mark.parametrize("release, writes", [
    # (value written, what runs after it: the value read back)
    (Release("2026.08"), [(5, 5), (6, 6), (7, 6), (1, 1), (0, 6), (255, 6)]),
    (Release("2023.11"), [(5, 5), (6, 5), (1, 1), (0, 5), (4, 4)]),
    (Release("2026.08", "stock"), [(5, 5), (6, 5), (0, 1), (3, 3)]),
])
def test_stabilizer_controller_follows_the_release_table(exp, table, release, writes):
    robot = booted(exp, table, release=release)
    assert robot.onboard.stock["stabilizer.controller"] == release.auto_select
    t = 0.3
    for value, running in writes:
        [echo] = write(robot, "stabilizer.controller", value, t)
        assert echo.data[2] == value  # the echo is the value asked for, as on board
        ticks = robot.stabilizer.glue.ticks if robot.stabilizer.glue else None
        t = run(robot, t, t + 0.02, truths(exp)[0])
        [read] = answers(robot, crtp.PARAM, crtp.PARAM_READ, echo.data[:2], t)
        assert read.data[3] == running, (value, running)  # a fresh read shows what runs
        if robot.stabilizer.glue is not None:
            advanced = robot.stabilizer.glue.ticks - ticks
            assert advanced == (10 if running == release.payload_controller else 0)
    assert "controller_rejected" in kinds(robot)


def test_a_stock_image_has_no_payload_controller_in_its_tables(exp, table):
    robot = booted(exp, table, release=Release("2026.08", "stock"))
    names = {p.full_name for p in robot.params.table.params}
    logs = {v.full_name for v in robot.logging.table.logs}
    assert "stabilizer.controller" in names and "ctrlPayload.controller" not in names
    homes = {p.home for p in robot.params.table.params} | {v.home for v in robot.logging.table.logs}
    assert homes == {tv.STOCK, tv.SITL}
    assert "stateEstimate.x" in logs and "motor.m1" in logs
    # numbered as that image numbers them: from 0, without gaps
    assert [p.ident for p in robot.params.table.params] == list(range(len(names)))


def test_switching_to_the_payload_controller_starts_it_without_memory(exp, table):
    robot = booted(exp, table)
    write(robot, "stabilizer.controller", 1)
    run(robot, 0.3, 0.32, truths(exp)[0])
    robot.onboard.state.integral.x = 0.5
    robot.stabilizer.glue.track.count = 2
    write(robot, "stabilizer.controller", 6)
    run(robot, 0.32, 0.34, truths(exp)[0])
    assert robot.onboard.state.integral.x == 0.0 and robot.stabilizer.glue.track.count == 0
    assert "controller_switch" in kinds(robot)


def test_param_write_reaches_the_c_controller(exp, table):
    robot = booted(exp, table)
    write(robot, "stabilizer.controller", 1)
    truth = truths(exp)[0]
    above = v_add(truth.position, (0.0, 0.0, 0.1))
    t = run(robot, 0.3, 0.4, truth, lambda t: position_setpoint(robot, above, t))
    before = robot.stabilizer.stock.output.thrust
    p = table.param("ctrlPos.kpz")
    [reply] = answers(robot, crtp.PARAM, crtp.PARAM_WRITE, struct.pack("<Hf", p.ident, 70.0))
    assert reply.data == struct.pack("<Hf", p.ident, 70.0)
    assert robot.onboard.params.kp.z == 70.0
    run(robot, t, t + 0.01, truth, lambda t: position_setpoint(robot, above, t))
    # the same z error, a larger gain: more thrust
    assert robot.stabilizer.stock.output.thrust > before + 0.05
    [read] = answers(robot, crtp.PARAM, crtp.PARAM_READ, struct.pack("<H", p.ident))
    assert read.data == struct.pack("<HBf", p.ident, 0, 70.0)


def test_rejected_and_read_only_writes(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    mass = table.param("ctrlPayload.massP")
    [reply] = answers(robot, crtp.PARAM, crtp.PARAM_WRITE, struct.pack("<Hf", mass.ident, -1.0))
    # the answer carries the value still in force
    assert struct.unpack("<Hf", reply.data)[1] == pytest.approx(0.01)
    assert robot.onboard.params.payload_mass == pytest.approx(0.01)
    for name in ("ctrlRobot.dt", "ctrlPayload.controller"):
        p = table.param(name)
        assert answers(robot, crtp.PARAM, crtp.PARAM_WRITE, struct.pack("<H", p.ident) + tv.pack(p.type, 3)) == []
    assert robot.onboard.params.dt == pytest.approx(0.002)
    assert robot.onboard.stock["ctrlPayload.controller"] == 6
    assert robot.counters.bad == 0


def test_malformed_and_unknown_packets_are_counted_never_fatal(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    garbage = [
        b"",
        bytes(40),
        packet(0x1, 0, b"\x01"),  # unused port
        packet(crtp.PARAM, crtp.PARAM_WRITE, b"\x05"),  # truncated write
        packet(crtp.PARAM, crtp.PARAM_READ, b"\xff\xff\x00"),  # read with an extra byte
        packet(crtp.LOG, crtp.LOG_SETTINGS, bytes([crtp.LOG_CREATE_V2, 1, 7, 0])),  # half an op
        packet(crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_POSITION, math.nan, 0, 1, 0)),
        packet(crtp.GENERIC_COMMANDER, 0, bytes([99])),  # unknown setpoint type
        packet(crtp.HIGH_LEVEL, 0, struct.pack("<BBff", crtp.HL_TAKEOFF, 0, 1.0, -1.0)),  # negative duration
        packet(crtp.HIGH_LEVEL, 0, bytes([crtp.HL_GO_TO_2, 0])),  # cut short
        packet(crtp.LOCALIZATION, crtp.LOC_POSITION, b"\x00" * 5),
        packet(crtp.SUPERVISOR, crtp.SUPERVISOR_COMMAND, bytes([0x7F])),
        packet(crtp.PLATFORM, crtp.PLATFORM_VERSION, bytes([9])),
    ]
    for datagram in garbage:
        assert robot.handle(datagram, CLIENT, 0.0) == []
    assert robot.counters.bad == len(garbage)
    assert robot.link.client is None  # garbage does not take the link over
    # and the robot still answers
    [reply] = answers(robot, crtp.LINK, crtp.LINK_SOURCE, b"")
    assert reply.data.startswith(b"Bitcraze Crazyflie")
    [version] = answers(robot, crtp.PLATFORM, crtp.PLATFORM_VERSION, bytes([crtp.VERSION_FIRMWARE]))
    assert version.data[1:] == b"2026.08"


def test_log_block_limits_and_data_layout(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    x, vbat = table.log("stateEstimate.x"), table.log("pm.vbat")
    ops = struct.pack("<BHBH", 7, x.ident, 7, vbat.ident)
    [created] = answers(robot, crtp.LOG, crtp.LOG_SETTINGS, bytes([crtp.LOG_CREATE_V2, 3]) + ops)
    assert created.data == bytes([crtp.LOG_CREATE_V2, 3, 0])
    [again] = answers(robot, crtp.LOG, crtp.LOG_SETTINGS, bytes([crtp.LOG_CREATE_V2, 3]) + ops)
    assert again.data[2] == crtp.EEXIST
    six = struct.pack("<BH", 7, x.ident) * 6
    [full] = answers(robot, crtp.LOG, crtp.LOG_SETTINGS, bytes([crtp.LOG_APPEND_V2, 3]) + six)
    assert full.data[2] == crtp.E2BIG  # 8 floats do not fit 26 bytes
    [started] = answers(robot, crtp.LOG, crtp.LOG_SETTINGS, struct.pack("<BBH", crtp.LOG_START_V2, 3, 20), t=1.0)
    assert started.data == bytes([crtp.LOG_START_V2, 3, 0])
    robot.boot(truths(exp)[0], random.Random(0))
    robot.control(1.0, 0.002, truths(exp)[0])
    assert robot.log_packets(1.01) == []
    [data] = [crtp.Packet.decode(d) for d in robot.log_packets(1.02)]
    assert data.port == crtp.LOG and data.channel == crtp.LOG_DATA
    block, t0, t1, t2 = data.data[:4]
    assert block == 3 and (t0 | t1 << 8 | t2 << 16) == 1020
    values = struct.unpack("<" + "f" * ((len(data.data) - 4) // 4), data.data[4:])
    assert values[0] == pytest.approx(robot.stabilizer.estimate.position[0], abs=1e-6)
    assert 3.0 < values[1] <= 4.2


# -- setpoints ----------------------------------------------------------------------------------


def test_quaternion_decompression_inverts_cflibs_compression():
    rng = np.random.default_rng(3)
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        back = np.array(crtp.decompress_quaternion(compress_quaternion(q)))
        # q and -q are the same rotation
        assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 3e-3


def test_full_state_setpoint_decodes_as_the_firmware_does(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    yaw = 0.4
    quat = compress_quaternion([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    data = struct.pack("<BhhhhhhhhhIhhh", crtp.SP_FULL_STATE, 100, -200, 1500, 10, 20, 30, 1, 2, 3, quat, 0, 0, 500)
    answers(robot, crtp.GENERIC_COMMANDER, 0, data, t=2.0)
    sp = robot.commander.setpoint
    assert robot.commander.priority == 2 and sp.timestamp == 2.0
    assert (sp.mode_x, sp.mode_y, sp.mode_z, sp.mode_quat) == (ABS, ABS, ABS, ABS)
    assert (sp.mode_roll, sp.mode_pitch, sp.mode_yaw) == (0, 0, 0)
    assert sp.position == pytest.approx((0.1, -0.2, 1.5))
    assert sp.velocity == pytest.approx((0.01, 0.02, 0.03))
    assert sp.acceleration == pytest.approx((0.001, 0.002, 0.003))
    # the yaw only in the quaternion; attitude.yaw stays 0
    assert sp.yaw == 0.0 and yaw_of(sp.quaternion) == pytest.approx(yaw, abs=3e-3)
    assert sp.yaw_rate == pytest.approx(math.degrees(0.5))  # deg/s
    assert robot.commander.planner.state is PlannerState.stopped  # a stream stops the planner


def test_the_legacy_rpyt_decoder_locks_thrust_until_a_zero(exp, table):
    robot = VirtualCrazyflie(exp, 0, table)
    rpyt = lambda thrust, t: answers(robot, crtp.COMMANDER, 0, struct.pack("<fffH", 5.0, -3.0, 10.0, thrust), t)  # noqa: E731
    rpyt(40000, 0.0)  # the first one at priority "disabled": thrust locked
    assert robot.commander.setpoint.thrust == 0.0
    rpyt(0, 0.1)
    rpyt(40000, 0.2)
    sp = robot.commander.setpoint
    assert sp.thrust == 40000 and (sp.roll, sp.pitch, sp.yaw_rate) == (5.0, -3.0, -10.0)
    assert (sp.mode_roll, sp.mode_pitch, sp.mode_yaw, sp.mode_z) == (ABS, ABS, VELOCITY, 0)
    rpyt(65000, 0.3)
    assert robot.commander.setpoint.thrust == 60000  # capped
    rpyt(999, 0.4)
    assert robot.commander.setpoint.thrust == 0.0


def flying(exp, table, controller=1, **kw):
    """A booted robot on a stock controller with a stream of position setpoints where it is,
    until the supervisor says Flying (motors above idle)."""
    robot = booted(exp, table, **kw)
    write(robot, "stabilizer.controller", controller, 0.3)
    here = truths(exp)[0].position
    t = run(robot, 0.3, 0.5, truths(exp)[0], lambda t: position_setpoint(robot, here, t))
    assert robot.supervisor.state is State.flying
    return robot, t


def test_commander_watchdog_levels_out_at_half_a_second_and_locks_at_two(exp, table):
    robot, t = flying(exp, table)
    truth = truths(exp)[0]
    last = t - DT
    states = {}
    t = run(robot, t, t + 2.5, truth, lambda now: states.setdefault(robot.supervisor.state, now))
    # the supervisor (25 Hz) warns after 0.5 s: level out with z kept, motors still on
    assert last + 0.5 < states[State.warning_level_out] <= last + 0.5 + 0.04 + DT
    assert states[State.except_free_fall] == pytest.approx(last + 2.0, abs=0.04 + DT)
    assert robot.supervisor.state is State.locked
    assert robot.stabilizer.forces == (0.0,) * 4
    # locked: a fresh setpoint changes nothing, arming is refused, only a reboot helps
    here = truth.position
    run(robot, t, t + 0.2, truth, lambda now: position_setpoint(robot, here, now))
    assert robot.supervisor.state is State.locked and robot.stabilizer.forces == (0.0,) * 4
    bits = robot.supervisor_bits()
    assert bits & (1 << 6) and not bits & (1 << 3)  # locked, cannot fly
    assert "controller_switch" in kinds(robot)


def test_a_fresh_setpoint_within_two_seconds_resumes_from_level_out(exp, table):
    robot, t = flying(exp, table)
    truth = truths(exp)[0]
    t = run(robot, t, t + 1.0, truth)
    assert robot.supervisor.state is State.warning_level_out
    assert any(robot.stabilizer.forces)  # z kept: still flying
    setpoint = robot.stabilizer.setpoint
    assert (setpoint.mode_x, setpoint.mode_y, setpoint.mode_z) == (0, 0, ABS)
    here = truth.position
    run(robot, t, t + 0.1, truth, lambda now: position_setpoint(robot, here, now))
    assert robot.supervisor.state is State.flying


def test_notify_setpoint_stop_hands_over_to_the_idle_high_level_commander(exp, table):
    robot, t = flying(exp, table)
    truth = truths(exp)[0]
    answers(robot, crtp.GENERIC_COMMANDER, crtp.META_CHANNEL, struct.pack("<BI", 0, 100), t)
    t = run(robot, t, t + 0.02, truth)
    # the planner was stopped by the stream: its null setpoint takes over, zero thrust
    assert robot.commander.priority == 1 and robot.stabilizer.setpoint.mode_z == 0
    assert robot.stabilizer.stock.output.thrust == 0.0
    go_to = struct.pack("<BBBBfffff", crtp.HL_GO_TO_2, 0, 1, 0, 0.0, 0.0, 0.2, 0.0, 1.0)
    answers(robot, crtp.HIGH_LEVEL, 0, go_to, t)
    t = run(robot, t, t + 1.2, truth)
    # planned from the estimate (without positions it drifts with the accelerometer bias: 7 mm by then)
    assert robot.stabilizer.setpoint.position == pytest.approx(v_add(truth.position, (0.0, 0.0, 0.2)), abs=0.01)


def test_a_high_level_landing_ends_idle_with_zero_thrust(exp, table):
    robot, t = flying(exp, table)
    truth = truths(exp)[0]
    answers(robot, crtp.GENERIC_COMMANDER, crtp.META_CHANNEL, struct.pack("<BI", 0, 0), t)
    land = struct.pack("<BBff?f", crtp.HL_LAND_2, 0, truth.position[2] - 0.05, 0.0, True, 1.0)
    [done] = answers(robot, crtp.HIGH_LEVEL, 0, land, t)
    assert done.data[3] == 0
    t = run(robot, t, t + 0.5, truth)
    assert robot.commander.planner.state is PlannerState.landing and robot.stabilizer.stock.output.thrust > 0
    t = run(robot, t, t + 0.6, truth)
    assert robot.commander.planner.state is PlannerState.stopped
    assert robot.stabilizer.stock.output.thrust == 0.0
    # a takeoff is refused while the robot is not idle, and by a locked supervisor
    [refused] = answers(robot, crtp.HIGH_LEVEL, 0, struct.pack("<BBff?f", crtp.HL_TAKEOFF_2, 0, 1.0, 0.0, True, 1.0), t)
    assert refused.data[3] == 0  # idle again: accepted


def test_emergency_stop_locks_the_robot(exp, table):
    robot = booted(exp, table)
    truth = truths(exp)[0]
    answers(robot, crtp.LOCALIZATION, crtp.LOC_GENERIC, bytes([crtp.LOC_EMERGENCY_STOP]), 0.3)
    run(robot, 0.3, 0.5, truth, lambda t: position_setpoint(robot, truth.position, t))
    assert robot.supervisor.state is State.locked and robot.stabilizer.forces == (0.0,) * 4
    [bits] = answers(robot, crtp.SUPERVISOR, crtp.SUPERVISOR_INFO, bytes([crtp.SUP_GET_STATE_BITFIELD]))
    state = struct.unpack("<BH", bits.data)[1]
    assert state & (1 << 6) and not state & (1 << 3)  # locked, cannot fly
    # the emergency-stop watchdog: once pinged, 1 s without a ping locks too
    robot = booted(exp, table)
    answers(robot, crtp.SUPERVISOR, crtp.SUPERVISOR_COMMAND, bytes([crtp.SUP_EMERGENCY_STOP_WATCHDOG]), 0.3)
    run(robot, 0.3, 1.25, truth)
    assert robot.supervisor.state is State.ready_to_fly
    run(robot, 1.25, 1.4, truth)
    assert robot.supervisor.state is State.locked


def test_a_landed_robot_takes_an_emergency_stop_only_after_its_landing_timeout(exp, table):
    robot, t = flying(exp, table)
    truth = truths(exp)[0]
    t = run(robot, t, t + 2.2, truth, lambda now: answers(robot, crtp.GENERIC_COMMANDER, 0, bytes([crtp.SP_STOP]), now))
    assert robot.supervisor.state is State.landed  # 2 s without thrust above idle
    answers(robot, crtp.SUPERVISOR, crtp.SUPERVISOR_COMMAND, bytes([crtp.SUP_EMERGENCY_STOP]), t)
    t = run(robot, t, t + 2.5, truth)
    assert robot.supervisor.state is State.landed  # Landed has no emergency-stop transition
    run(robot, t, t + 0.8, truth)
    assert robot.supervisor.state is State.locked  # landing timeout -> reset -> ... -> locked


def test_the_estimate_follows_the_positions_and_drifts_without_them(exp, table):
    robot = booted(exp, table)
    truth = truths(exp)[0]
    error = lambda: math.dist(robot.stabilizer.estimate.position, truth.position)  # noqa: E731
    t = run(robot, 0.3, 1.3, truth, lambda now: own_position(robot, truth.position, now) if round(now / DT) % 5 == 0 else None)
    assert error() < 0.002  # within the millimetre rounding and the bias's pull
    run(robot, t, t + 2.0, truth)
    # no positions: the accelerometer bias (0.05 m/s^2) integrates, b t^2 / 2 = 0.1 m after 2 s
    assert error() == pytest.approx(0.05 * 2.0**2 / 2, rel=0.3)


def test_planner_pieces_are_smooth_and_end_at_rest():
    planner = Planner()
    planner.tell_state((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0)
    planner.go_to(1.0, (1.0, -2.0, 0.5), 1.0, 2.0, relative=False, linear=False)
    start = planner.current(1.0)
    assert start.position == pytest.approx((0.0, 0.0, 1.0)) and start.velocity == pytest.approx((0, 0, 0))
    mid = planner.current(1.5)
    planner.go_to(1.5, (0.0, 0.0, 0.0), 0.0, 1.0, relative=True, linear=False)  # continue from mid-flight
    assert planner.current(1.5).velocity == pytest.approx(mid.velocity)
    end = planner.current(2.5 - 1e-9)
    assert end.position == pytest.approx(mid.position, abs=1e-6)
    assert end.velocity == pytest.approx((0, 0, 0), abs=1e-6)
    assert planner.current(3.0).finished


def test_packed_external_positions_pick_this_robots_id(exp, table):
    robots = (exp.robots[0], replace(exp.robots[1], packed_id=0x0A))
    robot = VirtualCrazyflie(replace(exp, robots=robots), 1, table)
    items = struct.pack("<Bhhh", 0x09, 1000, 0, 0) + struct.pack("<Bhhh", 0x0A, 100, -200, 300)
    answers(robot, crtp.LOCALIZATION, crtp.LOC_POSITION_PACKED, items)
    assert robot.counters.extpos == 1
    assert robot.localization.ext_pos == pytest.approx((0.1, -0.2, 0.3))
    assert robot.localization.peers[0x09][1] == pytest.approx((1.0, 0.0, 0.0))
    # peer localization keeps the first ten other ids, for ever
    for ident in range(20, 31):
        answers(robot, crtp.LOCALIZATION, crtp.LOC_POSITION_PACKED, struct.pack("<Bhhh", ident, 0, 0, 0))
    assert len(robot.localization.peers) == 10 and 30 not in robot.localization.peers


def test_drop_loses_only_streamed_traffic(exp, table):
    robot = VirtualCrazyflie(exp, 0, table, drop=0.5, rng=random.Random(1))
    for _ in range(200):  # requests always get their answer
        assert len(answers(robot, crtp.PARAM, crtp.TOC_CHANNEL, bytes([crtp.TOC_INFO_V2]))) == 1
    for _ in range(200):
        answers(robot, crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_POSITION, 0, 0, 1, 0))
    assert 60 < robot.counters.setpoints < 140
    assert robot.counters.dropped == 200 - robot.counters.setpoints


def test_sensing_radio_loss_loses_positions_only(exp, table):
    sensing = SensingSettings(radio_loss=0.5)
    robot = VirtualCrazyflie(replace(exp, sensing=sensing), 0, table, rng=random.Random(2))
    own = struct.pack("<Bhhh", robot.localization.address_id, 100, 0, 300)
    for _ in range(200):
        answers(robot, crtp.LOCALIZATION, crtp.LOC_POSITION_PACKED, own)
        answers(robot, crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_POSITION, 0, 0, 1, 0))
    assert robot.counters.setpoints == 200  # setpoints are not positions
    assert 60 < robot.counters.extpos < 140 and robot.counters.dropped == 200 - robot.counters.extpos


def test_the_interface_doc_lists_the_table(table):
    doc = (ROOT / "docs" / "firmware-interface.md").read_text()

    def shown(x: float) -> str:
        return str(int(x)) if x == int(x) and abs(x) < 1e6 else f"{x:.6g}"

    for p in table.params:
        if p.group == "ctrlHyperplanes" or (p.group == "ctrlRigid" and p.name[0] == "r"):
            continue  # documented as the patterns rRhK{x,y,z,a} and rR{x,y,z}
        access = "RO" if p.readonly else "RW"
        row = f"| `{p.full_name}` | {p.type.name.lower()} | {access} | {shown(p.default)} | {shown(p.minimum)} … {shown(p.maximum)} |"
        assert row in doc, row
    for var in table.logs:
        assert f"| `{var.full_name}` | {var.type.name.lower()} |" in doc, var.full_name
    assert "`ctrlHyperplanes.n0` … `ctrlHyperplanes.n9`" in doc and "ctrlHyperplanes.r9h3a" in doc
    assert "`ctrlRigid.rRx`, `rRy`, `rRz` (R 0-9)" in doc
    assert len([p for p in table.params if p.group == "ctrlRigid" and p.name[0] == "r"]) == 10 * 3
    planes = [p for p in table.params if p.group == "ctrlHyperplanes"]
    assert len(planes) == 10 + 10 * 4 * 4


def test_sitl_help_states_the_start_state():
    from typer.testing import CliRunner

    from cabletrans_cli.cli import app

    result = CliRunner().invoke(app, ["sitl", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    assert "held on a stand in the spec's initial configuration with taut cables" in text
    assert "crazyflie-firmware 2026.08" in text


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    port=st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 13, 15]),
    channel=st.integers(0, 3),
    data=st.binary(max_size=30),
)
def test_no_datagram_breaks_a_robot(exp, table, port, channel, data):
    robot = VirtualCrazyflie(exp, 0, table)
    m = truths(exp)[0]
    robot.boot(m, RNG)
    replies = robot.handle(packet(port, channel, data), CLIENT, 0.0)
    assert all(1 <= len(r) <= 31 for r in replies)
    robot.control(0.002, 0.002, m)
    robot.log_packets(0.5)
    assert all(math.isfinite(f) for f in robot.stabilizer.forces)


_F32 = st.floats(width=32)  # NaN, infinities and extremes included
_SHAPED = st.one_of(
    st.tuples(_F32, _F32, _F32, _F32, _F32).map(
        lambda f: packet(crtp.HIGH_LEVEL, 0, struct.pack("<BBBBfffff", crtp.HL_GO_TO_2, 0, 0, 0, *f))),
    st.tuples(_F32, _F32, _F32).map(
        lambda f: packet(crtp.HIGH_LEVEL, 0, struct.pack("<BBff?f", crtp.HL_TAKEOFF_2, 0, f[0], f[1], False, f[2]))),
    st.tuples(_F32, _F32, _F32, _F32).map(
        lambda f: packet(crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_POSITION, *f))),
    st.tuples(_F32, _F32, _F32, _F32).map(
        lambda f: packet(crtp.GENERIC_COMMANDER, 0, struct.pack("<Bffff", crtp.SP_HOVER, *f))),
    st.tuples(st.lists(st.integers(-32768, 32767), min_size=12, max_size=12), st.integers(0, 2**32 - 1)).map(
        lambda a: packet(crtp.GENERIC_COMMANDER, 0,
                         struct.pack("<BhhhhhhhhhIhhh", crtp.SP_FULL_STATE, *a[0][:9], a[1], *a[0][9:]))),
    st.tuples(_F32, _F32, _F32, st.integers(0, 65535)).map(
        lambda f: packet(crtp.COMMANDER, 0, struct.pack("<fffH", *f))),
    st.tuples(st.integers(0, 223), _F32).map(
        lambda f: packet(crtp.PARAM, crtp.PARAM_WRITE, struct.pack("<Hf", *f))),
)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(datagrams=st.lists(_SHAPED, min_size=1, max_size=4))
def test_no_command_breaks_a_robot(exp, table, datagrams):
    robot = VirtualCrazyflie(exp, 0, table)
    m = truths(exp)[0]
    robot.boot(m, RNG)
    for k, datagram in enumerate(datagrams):
        robot.handle(datagram, CLIENT, 0.01 * k)
        robot.control(0.01 * k + 0.005, 0.002, m)
        assert all(math.isfinite(f) for f in robot.stabilizer.forces)
    robot.control(1.0, 0.002, m)
    robot.log_packets(1.0)
    assert all(math.isfinite(f) for f in robot.stabilizer.forces)
