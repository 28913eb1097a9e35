"""Controller switching and the control tick of one virtual Crazyflie: the commander's
setpoint and the measured states through the C firmware (ct_single_update, ct_payload_update
or ct_force_update) into motor forces."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

from cabletrans_cli import vec3 as v
from cabletrans_cli._firmware import ffi, lib
from cabletrans_cli.sitl.commander import PRIORITY_HIGH_LEVEL, Setpoint
from cabletrans_cli.sitl.common import _ZERO, _yaw_of
from cabletrans_cli.sitl.planner import PlannerState

# stabilizer.controller values (the firmware's ControllerType with an out-of-tree controller)
CONTROLLER_AUTO, CONTROLLER_OOT, CONTROLLER_LEE = 0, 5, 6
PAYLOAD_CONTROLLER = CONTROLLER_OOT

# ctOut.mode
MODE_OFF, MODE_SINGLE, MODE_PAYLOAD, MODE_LEVEL, MODE_ATTITUDE = 0, 1, 2, 3, 4
MODE_NAMES = {
    MODE_OFF: "motors off",
    MODE_SINGLE: "single-robot controller",
    MODE_PAYLOAD: "payload controller",
    MODE_LEVEL: "watchdog level hover",
    MODE_ATTITUDE: "attitude setpoint",
}

_QP_STATUS = {0: "solved", 1: "primal infeasible", 2: "maximum iterations reached", 3: "bad input"}
_FALLBACK = {1: "last feasible", 2: "min_norm"}


class Measurement(NamedTuple):
    """What the robot's controller is fed each tick (the simulated truth, see docs/sitl.md)."""

    robot: object  # dynamics.RobotState of this robot
    payload: object | None  # dynamics.PayloadState
    team: tuple  # positions of every robot, spec order


class Controller:
    """Controller selection and the control tick (a part of VirtualCrazyflie)."""

    def _controller_for(self, value: int) -> str:
        return "payload" if value == PAYLOAD_CONTROLLER else "single"

    def tracked(self, m: Measurement) -> tuple:
        """(position, velocity) of the body the active controller tracks."""
        if self.controller == "payload" and m.payload is not None:
            return m.payload.position, m.payload.velocity
        return m.robot.position, m.robot.velocity

    def hover_thrust(self) -> float:
        p = self.params
        share = p.payload_mass / max(1, p.team_size) if self.has_payload else 0.0
        return (p.mass + share) * p.gravity

    def _select_controller(self, value: int, now: float) -> None:
        wanted = self._controller_for(value)
        if wanted == "payload" and not self.has_payload:
            self.event(now, "controller_refused", value=value, reason="the experiment has no payload")
            return
        if wanted == self.controller:
            return
        self.event(now, "controller_switch", value=value, previous=self.controller, controller=wanted)
        self.controller = wanted
        lib.ct_reset(self.cstate)  # as controllerInit on board
        self._anchor_to_tracked(now)

    def _anchor_to_tracked(self, now: float) -> None:
        """At a controller switch the high-level commander restarts at the body the new
        controller tracks, at once: a high-level command that follows the switch before the
        next tick then starts from there too."""
        m = self._last_measurement
        if m is None:
            self._reanchor = True
            return
        position, velocity = self.tracked(m)
        yaw = _yaw_of(m.robot.attitude)
        self._last_tracked = (position, velocity, yaw)
        if self.planner.state is PlannerState.flying:
            self.planner.hold(now, position, self.yaw_target)
        else:
            self.planner.tell_state(position, velocity, yaw)

    # -- control tick -----------------------------------------------------------------

    def boot_hover(self, t: float, m: Measurement) -> None:
        """Start in the air: the high-level commander holds the start position."""
        position, velocity = self.tracked(m)
        yaw = _yaw_of(m.robot.attitude)
        self._last_tracked = (position, velocity, yaw)
        self.yaw_target = yaw
        self.planner.hold(t, position, yaw)
        self.priority = PRIORITY_HIGH_LEVEL

    def control(self, t: float, dt: float, m: Measurement) -> tuple[float, float, float, float]:
        """One control tick: the active setpoint through the C controller -> motor forces (N)."""
        self._fill_input(m)
        self._last_measurement = m
        position, velocity = self.tracked(m)
        yaw_now = _yaw_of(m.robot.attitude)
        self.now = t
        if self._reanchor:
            self._reanchor = False
            if self.planner.state is PlannerState.flying:
                self.planner.hold(t, position, self.yaw_target)
        self._last_tracked = (position, velocity, yaw_now)
        if self.planner.state is not PlannerState.flying:
            self.planner.tell_state(position, velocity, yaw_now)
        self._high_level_tick(t)
        sp, stage = self._watchdog(t)

        off_reason = None
        if self.locked:
            off_reason = "emergency stop"
        elif self.stock_params["stabilizer.stop"]:
            off_reason = "stabilizer.stop"
        elif not self.armed:
            off_reason = "disarmed"
        elif t > self.estop_deadline:
            off_reason = "emergency-stop watchdog"
            self._emergency_stop(t, "watchdog")
        elif stage == 2 or sp.kind == "stop":
            off_reason = "no setpoint" if stage == 2 else "stop setpoint"

        start = time.perf_counter_ns()
        if off_reason is not None:
            mode = MODE_OFF
            ffi.memmove(self.output, bytes(ffi.sizeof("ct_output")), ffi.sizeof("ct_output"))
        elif stage == 1:
            mode = MODE_LEVEL  # keep the heading it had
            self.input.ref_yaw = self.yaw_target
            lib.ct_force_update(self.params, self.input, _cvec((0.0, 0.0, self.hover_thrust())), self.output)
        elif sp.kind == "attitude":
            mode = MODE_ATTITUDE
            self.yaw_target += sp.yaw_rate * dt
            self.input.ref_yaw = self.yaw_target
            axis = _tilted_z(sp.roll, sp.pitch, self.yaw_target)
            lib.ct_force_update(self.params, self.input, _cvec(v.scale(sp.thrust, axis)), self.output)
        else:
            self._fill_reference(sp, position, yaw_now, dt)
            if self.controller == "payload":
                mode = MODE_PAYLOAD
                lib.ct_payload_update(self.params, self.cstate, self.input, self.output)
            else:
                mode = MODE_SINGLE
                lib.ct_single_update(self.params, self.cstate, self.input, self.output)
        self.last_tick_us = (time.perf_counter_ns() - start) / 1000.0

        if mode != self.mode:
            self.event(t, "mode", mode=MODE_NAMES[mode], previous=MODE_NAMES[self.mode],
                       **({"reason": off_reason} if off_reason else {}))
            self.mode = mode
        if mode != MODE_OFF:
            self.motors_on_time += dt
        R = v.quat_to_matrix(m.robot.attitude)
        self.tilted = R[8] < 0.0
        f = self.output.motor_forces
        return (f[0], f[1], f[2], f[3])

    def _fill_input(self, m: Measurement) -> None:
        i = self.input
        r = m.robot
        i.position.x, i.position.y, i.position.z = r.position
        i.velocity.x, i.velocity.y, i.velocity.z = r.velocity
        i.attitude.x, i.attitude.y, i.attitude.z, i.attitude.w = r.attitude
        i.body_rate.x, i.body_rate.y, i.body_rate.z = r.body_rate
        if m.payload is not None:
            i.payload_position.x, i.payload_position.y, i.payload_position.z = m.payload.position
            i.payload_velocity.x, i.payload_velocity.y, i.payload_velocity.z = m.payload.velocity
        team = i.team_positions
        for k, p in enumerate(m.team):
            team[k].x, team[k].y, team[k].z = p

    def _fill_reference(self, sp: Setpoint, position, yaw_now: float, dt: float) -> None:
        i = self.input
        if sp.kind == "position":
            ref_p, ref_v, ref_a = sp.position, sp.velocity, sp.acceleration
            if sp.yaw is not None:
                self.yaw_target = sp.yaw
        else:
            # velocity modes: no position error, except z for hover setpoints
            self.yaw_target += sp.yaw_rate * dt
            vel = sp.velocity
            if sp.kind == "hover":  # body-frame x, y velocity
                c, s = math.cos(yaw_now), math.sin(yaw_now)
                vel = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], 0.0)
                ref_p = (position[0], position[1], sp.position[2])
            else:
                ref_p = position
            ref_v, ref_a = vel, _ZERO
        i.ref_position.x, i.ref_position.y, i.ref_position.z = ref_p
        i.ref_velocity.x, i.ref_velocity.y, i.ref_velocity.z = ref_v
        i.ref_acceleration.x, i.ref_acceleration.y, i.ref_acceleration.z = ref_a
        i.ref_yaw = self.yaw_target

    def reference(self):
        """(position, velocity, acceleration, yaw) of the reference fed to the controller."""
        i = self.input
        return (
            (i.ref_position.x, i.ref_position.y, i.ref_position.z),
            (i.ref_velocity.x, i.ref_velocity.y, i.ref_velocity.z),
            (i.ref_acceleration.x, i.ref_acceleration.y, i.ref_acceleration.z),
            i.ref_yaw,
        )

    def allocation(self) -> tuple[str, str, int, float, tuple]:
        """(method, status, iterations, solve time us, mu of the team) of the last payload tick."""
        o = self.output
        status = _QP_STATUS.get(o.qp_status, f"status {o.qp_status}")
        if o.qp_fallback:
            status = f"{status}; using {_FALLBACK.get(o.qp_fallback, 'fallback')}"
        mu = tuple((o.mu[k].x, o.mu[k].y, o.mu[k].z) for k in range(self.team_size))
        if not all(math.isfinite(c) for m in mu for c in m):
            status = "non-finite solution"
        method = "qp" if self.params.allocation == lib.CT_ALLOC_QP else "min_norm"
        return method, status, o.qp_iterations, self.last_tick_us, mu

    def battery(self) -> float:
        """V: a full battery that sags 0.5 mV per second of flight, never below 3.0 V."""
        return max(3.0, 4.15 - 0.0005 * self.motors_on_time)


def _cvec(values):
    c = ffi.new("ct_vec3 *")
    c.x, c.y, c.z = values
    return c[0]


def _tilted_z(roll: float, pitch: float, yaw: float):
    """Body z axis (world) of the attitude Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
