"""The taut-cable model stepped in C (firmware/host/taut_step.c): the equations of
physics/taut.py, which stays the readable reference and the test oracle, term by term in the
same order, so both give the same numbers (tests/test_taut_native.py); and those of
physics/rigid.py for a rigid payload (its 6 x 6 solve by Cholesky: the same to rounding). The
state lives in one row of doubles between steps; the State tuples are built from it after each
step.
"""

from __future__ import annotations

import math
from typing import Sequence

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.model import MotorForces
from cabletrans_cli.physics.state import Forces, State
from cabletrans_cli.physics.rigid import RigidTeam
from cabletrans_cli.physics.taut import Team
from cabletrans_cli.state import payload_from_values, payload_values, robot_values, robots_from_values


class NativeTeam:
    def __init__(self, team: Team, dt: float):
        """team: the Python model whose parameters it takes (a Team, or a RigidTeam); dt: s,
        one physics step."""
        n = len(team.robots)
        self.team, self.n, self.dt = team, n, dt
        self.has_payload = team.has_payload
        self.rigid = isinstance(team, RigidTeam)
        motors = team.motors
        self._lag = not motors.ideal
        self._keep = {
            "mass": ffi.new("double[]", [m.mass for m in team.robots]),
            "inertia": ffi.new("double[]", [j for m in team.robots for j in m.inertia]),
            "length": ffi.new("double[]", list(team.cable_lengths or [0.0] * n)),
            "arm_length": ffi.new("double[]", [m.arm_length for m in team.robots]),
            "torque_ratio": ffi.new("double[]", [m.torque_thrust_ratio for m in team.robots]),
            "max_force": ffi.new("double[]", [m.max_motor_force for m in team.robots]),
        }
        if self.rigid:
            self._keep["payload_inertia"] = ffi.new("double[]", [float(j) for j in team.inertia.ravel()])
            self._keep["attachment"] = ffi.new("double[]", [c for r in team.attachments for c in r])
        s = ffi.new("ct_taut *")
        s.n, s.payload, s.gravity, s.dt = n, 2 if self.rigid else int(self.has_payload), team.gravity, dt
        s.payload_mass = team.payload_mass if self.has_payload else 0.0
        s.lag = 1.0 - math.exp(-dt / motors.time_constant) if self._lag else 0.0  # as Motors.produce
        for name, buffer in self._keep.items():
            setattr(s, name, buffer)
        self.native = s
        self._payload_size = 13 if self.rigid else 6  # CT_TAUT_PAYLOAD
        self._state_size = 13 * n + (self._payload_size + 6 * n if self.has_payload else 0) + 4 * n  # CT_TAUT_STATE
        self._row_length = self._state_size + 8 * n + (n + 3 if self.has_payload else 0)  # CT_TAUT_ROW
        self.row = ffi.new("double[]", self._row_length)
        self.core = ffi.new("ct_physics *", {  # the fast path's view of it (fast_forward)
            "n": n, "state_size": self._state_size, "cables": n if self.has_payload else 0, "pairs": 0,
            "row_size": self._row_length, "step": ffi.addressof(lib, "ct_taut_physics_step"), "model": s})
        self._commands = ffi.new("double[]", 4 * n)
        self._last: State | None = None

    @classmethod
    def from_config(cls, config: TeamConfig) -> tuple["NativeTeam", State]:
        team, state = (RigidTeam if config.has_rigid_payload else Team).from_config(config)
        native = cls(team, config.physics_step)
        native._load(state)
        return native, state

    def step(self, state: State, motor_commands: Sequence[MotorForces], dt: float, substeps: int = 1
             ) -> tuple[State, Forces]:
        """Advance by substeps * dt with the motor commands held (Team.step)."""
        if dt != self.dt:
            raise ValueError(f"the taut model in C steps {self.dt} s at a time")
        if state is not self._last:
            self._load(state)
        self._commands[0 : 4 * self.n] = [f for forces in motor_commands for f in forces]
        lib.ct_taut_step(self.native, self._commands, substeps, self.row)
        t = state.t
        for _ in range(substeps):
            t += dt  # as Team.step advances its clock
        return self.read(t)

    def hold(self, state: State, dt: float) -> State:
        """dt passes and nothing moves (the SITL's stand, a frozen team)."""
        self._last = state._replace(t=state.t + dt)
        return self._last

    def read_after(self, steps: int) -> tuple[State, Forces]:
        """The state and forces after `steps` physics steps taken in C from outside
        (fast_forward) since the last state."""
        t = self._last.t
        for _ in range(steps):
            t += self.dt  # as Team.step advances its clock
        return self.read(t)

    def read(self, t: float) -> tuple[State, Forces]:
        """The state at time t (s) and the last step's forces, from the row."""
        self._last, forces = self.decode(ffi.unpack(self.row, self._row_length), t)
        return self._last, forces

    def decode(self, x: list[float], t: float) -> tuple[State, Forces]:
        """The state at time t (s) and the last step's forces from a row's values."""
        n = self.n
        robots = robots_from_values(x, n)
        k = 13 * n
        payload = directions = rates = None
        tensions, a0 = (), None
        f = self._state_size
        if self.has_payload:
            payload = payload_from_values(x, k, self.rigid)
            start = k + self._payload_size
            cables = range(start, start + 6 * n, 6)
            directions = tuple([(x[j], x[j + 1], x[j + 2]) for j in cables])
            rates = tuple([(x[j + 3], x[j + 4], x[j + 5]) for j in cables])
            tensions = tuple(x[f + 8 * n : f + 9 * n])
            a0 = (x[f + 9 * n], x[f + 9 * n + 1], x[f + 9 * n + 2])
        forces = range(f, f + 8 * n, 8)
        produced = tuple([(x[j + 4], x[j + 5], x[j + 6], x[j + 7]) for j in forces])
        state = State(t, robots, payload, directions, rates, produced if self._lag else None)
        return state, Forces(
            tuple([x[j] for j in forces]),
            tuple([(x[j + 1], x[j + 2], x[j + 3]) for j in forces]),
            tensions,
            a0,
            produced,
        )

    def _load(self, state: State) -> None:
        """Write a state into the row (a run's first, or one the caller made)."""
        n = self.n
        values = robot_values(state.robots)
        if self.has_payload:
            values += payload_values(state.payload)
            values += [c for q, w in zip(state.cable_directions, state.cable_rates) for c in (*q, *w)]
        values += [c for f in (state.motors or [(0.0,) * 4] * n) for c in f]
        self.row[0 : len(values)] = values
        self._last = state
