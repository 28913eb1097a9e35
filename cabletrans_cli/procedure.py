"""The flight procedure of the seed's flights as a pure phase machine (docs/flight.md).

    takeoff -> taut -> switch -> track -> switch_back -> land -> done

Driven by time and measurements only: each `update(observation)` returns the actions due now,
and a fault (`abort(observation, reason)`) turns a flight into the landing. There is no cflib,
no clock and no thread in here: `cabletrans fly` drives it over cflib (flight/run.py), and a
simulation can drive it in process. Times are seconds on the driver's clock.

- takeoff: arm every robot and stream it from where it is to its formation point (minimum
  jerk, the single-robot controller);
- taut: every cable (robot to payload, or to a rigid payload's attachment point) within
  `taut_tolerance` of its length for `taut_hold` (else land after `taut_timeout`);
- switch: stabilizer.controller = each robot's payload controller (the value its firmware
  says runs it); a robot's stream turns to the payload's reference the moment the robot shows
  that it runs it (else land after SWITCH_TIMEOUT);
- track: the payload reference: a blend from where the payload is onto the config's reference
  (`transition`), the reference (`duration`), its last point (`hold`); a rigid payload's
  attitude alike;
- switch_back: stabilizer.controller = the single-robot controller; each robot's stream holds
  it where it is as it confirms; SETTLE_BEFORE_LAND of that;
- land: the high-level commander lands every robot it can reach; it counts as landed when, as
  the longest landing ends, its measured height is within LANDED_TOLERANCE of the landing
  height; LAND_MARGIN later its motors are stopped (high-level stop) and it is disarmed.
A fault while flying runs switch_back (not waiting for unconfirmed robots) and land. A robot
that can no longer be commanded safely gets an emergency stop at once: its link is lost, or it
did not confirm the switch back to the single-robot controller (the landing's setpoints would
go to the payload controller). A robot whose own supervisor stopped it (locked, tumbled,
crashed) is a fault too, and is left alone.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Callable, NamedTuple, Optional, Sequence

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.trajectory import (
    AttitudeReference,
    Reference,
    attitude_blend,
    make_trajectory,
    reference_attitude,
)
from cabletrans_cli.vec3 import Quat, Vec

PERIOD = 0.01  # s between a driver's looks at the procedure (fly's main loop, a simulated flight)
SWITCH_TIMEOUT = 1.0  # s for every robot to confirm a controller switch
SETTLE_BEFORE_LAND = 0.3  # s of hold setpoints for the single-robot controller before the land
LAND_MARGIN = 0.5  # s after the longest landing before the flight stops the motors
MIN_LAND_DURATION = 1.0  # s
LANDED_TOLERANCE = 0.1  # m above the landing height when the motors stop: landed

# supervisor.info bits (crazyflie-firmware's supervisorGetInfoBitfield)
BIT_TUMBLED, BIT_LOCKED, BIT_CRASHED = 5, 6, 7
_STOPPED_BY = ((BIT_LOCKED, "locked"), (BIT_CRASHED, "crashed"), (BIT_TUMBLED, "tumbled"))

Target = Callable[[float], Reference]  # the reference of a streamed robot at a time


class Phase(str, Enum):
    idle = "idle"
    takeoff = "takeoff"
    taut = "taut"
    switch = "switch"
    track = "track"
    switch_back = "switch_back"
    land = "land"
    done = "done"


# -- what the driver tells the procedure ------------------------------------------------------


class Observation(NamedTuple):
    t: float  # s
    robots: tuple[Optional[Vec], ...]  # m, each robot's body in the latest complete mocap frame
    payload: Optional[Vec]  # m, the payload in that frame; None before the first one
    frame_age: float  # s since that frame (inf before the first)
    missing: tuple[str, ...]  # bodies absent from the newest frame
    estimates: tuple[Optional[Vec], ...]  # m, each robot's on-board position estimate
    batteries: tuple[Optional[float], ...]  # V
    controllers: tuple[Optional[int], ...]  # each robot's confirmed stabilizer.controller
    lost: tuple[Optional[str], ...]  # why a robot's link is gone, None while it is up
    supervisors: tuple[Optional[int], ...]  # each robot's supervisor.info bits (None: not heard yet)
    payload_attitude: Optional[Quat] = None  # a rigid payload's in that frame (None: not measured)


# -- what the procedure asks the driver to do ------------------------------------------------


class PhaseStarted(NamedTuple):
    name: str
    detail: str = ""


class Note(NamedTuple):
    """An event for the log (and the terminal for faults and aborts)."""

    kind: str
    detail: dict


class Arm(NamedTuple):
    robot: int
    armed: bool


class Stream(NamedTuple):
    """Stream setpoints of `target` to the robot from now on."""

    robot: int
    target: Target


class SetController(NamedTuple):
    """Write stabilizer.controller; once the robot confirms it, stream `then`."""

    robot: int
    value: int
    then: Target


class Land(NamedTuple):
    """Stop streaming and hand the robot to its high-level commander's land."""

    robot: int
    height: float  # m
    duration: float  # s


class MotorsOff(NamedTuple):
    """The high-level stop (motors off), then disarm; `height` is how far above the landing
    height the robot was measured (None: not measured)."""

    robot: int
    landed: bool
    height: Optional[float]


class EmergencyStop(NamedTuple):
    robot: int
    reason: str


class Stopped(NamedTuple):
    """The robot stopped on its own (its supervisor says so): command it no more but an
    emergency stop, so its motors stay off."""

    robot: int
    reason: str


Action = PhaseStarted | Note | Arm | Stream | SetController | Land | MotorsOff | EmergencyStop | Stopped


# -- references ------------------------------------------------------------------------------


def min_jerk(start: Vec, goal: Vec, t_start: float, duration: float, yaw: float = 0.0) -> Target:
    """From start to goal at rest in `duration` s (quintic), then holding goal."""
    delta = v.sub(goal, start)

    def on_the_way(tau: float) -> Reference:
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / duration
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
        return Reference(v.add(start, v.scale(s, delta)), v.scale(ds, delta), v.scale(dds, delta), yaw)

    before, after = on_the_way(0.0), on_the_way(1.0)  # at rest, most of the time

    def at(now: float) -> Reference:
        tau = (now - t_start) / duration
        return before if tau <= 0.0 else after if tau >= 1.0 else on_the_way(tau)

    return at


class PayloadReference:
    """What the payload controller tracks: a blend from the measured payload position onto the
    config's reference (transition s), the reference (duration s), then its last point (hold).
    A rigid payload's attitude alike (`attitude`: its measured attitude, the attitude its
    reference holds at the reference's start and that attitude's steady body rate): blended
    from where the payload lies onto the reference's, which then turns from the reference's
    start."""

    def __init__(self, start: Vec, trajectory, t_start: float, transition: float, duration: float,
                 attitude: tuple[Quat, Quat, Vec] | None = None):
        self.trajectory = trajectory
        self.t_start = t_start
        self.transition = transition
        self.duration = duration
        first = trajectory(0.0)
        self.blend = min_jerk(start, first.position, t_start, transition, first.yaw)
        self.end = trajectory(duration)
        self.turn = None
        if attitude is not None:
            measured, self.held, self.rate = attitude
            self.turn = attitude_blend(measured, self.held, transition)
            self.end_attitude = AttitudeReference(reference_attitude(self.held, self.rate, duration), v.ZERO)

    def __call__(self, now: float) -> Reference:
        t = now - self.t_start
        if t < self.transition:
            reference = self.blend(now)
            return reference if self.turn is None else reference._replace(payload_attitude=self.turn(t))
        if t < self.transition + self.duration:
            reference = self.trajectory(t - self.transition)
            if self.turn is None:
                return reference
            attitude = AttitudeReference(reference_attitude(self.held, self.rate, t - self.transition), self.rate)
            return reference._replace(payload_attitude=attitude)
        return Reference(self.end.position, v.ZERO, v.ZERO, self.end.yaw,
                         None if self.turn is None else self.end_attitude)


def hold(position: Vec) -> Target:
    reference = Reference(position, v.ZERO, v.ZERO, 0.0)
    return lambda now: reference


# -- the machine -----------------------------------------------------------------------------


class Procedure:
    def __init__(self, config: TeamConfig, payload_controllers: Sequence[int]):
        """payload_controllers: each robot's stabilizer.controller value of the payload controller."""
        if config.flight is None or config.payload is None:
            raise ValueError("the flight procedure needs a payload team with a flight section")
        if len(payload_controllers) != len(config.robots):
            raise ValueError("one payload-controller value per robot")
        self.settings = s = config.flight
        self.payload_controllers = tuple(payload_controllers)
        self.names = config.robot_names
        self.formation = [r.formation for r in config.robots]
        self.cables = [r.cable.length for r in config.robots]
        self.attachments = [r.attachment for r in config.robots]  # m, a rigid payload's, body frame
        self.rigid = config.payload.rigid
        self.trajectory = make_trajectory(config.reference)
        self.duration = config.duration
        self.phase = Phase.idle
        self.armed = False  # motors started: a landing is owed
        self.fault: str | None = None  # the first fault; the flight then lands
        self.payload_reference: PayloadReference | None = None  # while the payload controller flies
        self._strict = True  # the normal sequence; a landing after a fault does not wait
        self._start = 0.0  # s, when the current phase (or its wait) started
        self._deadline = math.inf
        self._switching: dict[int, int] = {}  # robot -> the stabilizer.controller it must confirm
        self._switched = False  # the last switch asked any robot to change
        self._back = False  # the switch in progress is the one back to the single-robot controller
        self._asked_payload: set[int] = set()  # robots told to run the payload controller
        self._out: dict[int, str] = {}  # robot -> why the flight no longer commands it
        self._taut_since: float | None = None
        self._settle_until: float | None = None
        self._touchdown = math.inf  # s, when the longest landing ends
        self._heights: dict[int, float | None] | None = None  # m above the landing height then
        self._max_gap = s.mocap.max_gap

    @property
    def landing(self) -> bool:
        """On the way down: the normal landing, or any after a fault."""
        return self.armed and (self.phase is Phase.land or self.fault is not None)

    @property
    def done(self) -> bool:
        return self.phase is Phase.done

    # -- entry points ------------------------------------------------------------------------

    def start(self, obs: Observation) -> list[Action]:
        """Take off from where the robots stand."""
        s = self.settings
        actions: list[Action] = [PhaseStarted(
            Phase.takeoff.value, f"single-robot controller to the start formation in {s.takeoff_duration:g} s")]
        if obs.frame_age > self._max_gap or None in obs.robots:
            return actions + self._give_up("no fresh mocap frame at takeoff")
        self.phase, self._start, self.armed = Phase.takeoff, obs.t, True
        for i, here in enumerate(obs.robots):
            actions.append(Stream(i, min_jerk(here, self.formation[i], obs.t, s.takeoff_duration)))
            actions.append(Arm(i, True))
        return actions + [Note("arming", {"armed": True})]

    def update(self, obs: Observation) -> list[Action]:
        """What is due now; faults seen in the observation (lost links, a mocap gap, a low
        battery) start the landing."""
        actions = self._watch(obs)
        step = {
            Phase.takeoff: self._takeoff,
            Phase.taut: self._taut,
            Phase.switch: self._switch,
            Phase.track: self._track,
            Phase.switch_back: self._switch_back,
            Phase.land: self._land,
        }.get(self.phase)
        if step is not None:
            actions += step(obs)
        return actions

    def abort(self, obs: Observation, reason: str) -> list[Action]:
        """Something went wrong (Ctrl-C, a lost link, a bad state): land what flies. The first
        reason wins; later ones are only noted."""
        if self.fault is not None:
            return [Note("fault", {"reason": reason, "note": "while handling an earlier fault"})]
        self.fault = reason
        actions: list[Action] = [Note("fault", {"reason": reason}), Note("abort", {"reason": reason})]
        if not self.armed:
            self.phase = Phase.done
            return actions
        if self.phase is Phase.land:
            return actions  # already on the way down
        self._strict = False
        actions.append(PhaseStarted("abort_landing", reason))
        return actions + self._begin_switch_back(obs)

    # -- the phases ----------------------------------------------------------------------------

    def _takeoff(self, obs: Observation) -> list[Action]:
        s = self.settings
        if obs.t - self._start < s.takeoff_duration:
            return []
        self.phase, self._start, self._taut_since = Phase.taut, obs.t, None
        return [PhaseStarted(
            Phase.taut.value, f"every cable within {s.taut_tolerance:g} m of its length for {s.taut_hold:g} s")]

    def _taut(self, obs: Observation) -> list[Action]:
        s = self.settings
        slack = []
        frame = obs.payload is not None and None not in obs.robots
        if frame:
            for i, (name, p) in enumerate(zip(self.names, obs.robots)):
                d = v.norm(v.sub(p, self._cable_end(obs, i)))
                if abs(d - self.cables[i]) > s.taut_tolerance:
                    slack.append(f"{name} {d:.3f} m of {self.cables[i]:g} m")
        if frame and not slack:
            self._taut_since = obs.t if self._taut_since is None else self._taut_since
            if obs.t - self._taut_since >= s.taut_hold:
                return [Note("taut", {"after_s": obs.t - self._start})] + self._begin_switch(obs)
        else:
            self._taut_since = None
        if obs.t - self._start > s.taut_timeout:
            why = "; ".join(slack) or "no mocap frame"
            return self.abort(obs, f"the cables were not taut within {s.taut_timeout:g} s ({why})")
        return []

    def _begin_switch(self, obs: Observation) -> list[Action]:
        s = self.settings
        self.phase = Phase.switch
        attitude = None
        if self.rigid is not None:  # the payload's attitude blended from where it lies, as its position
            measured = obs.payload_attitude if obs.payload_attitude is not None else self.rigid.attitude
            attitude = (measured, self.rigid.held_attitude, self.rigid.held_rate)
        self.payload_reference = PayloadReference(obs.payload, self.trajectory, obs.t, s.transition, self.duration,
                                                  attitude)
        actions: list[Action] = [PhaseStarted(Phase.switch.value)]
        self._asked_payload = set(self._alive(obs))
        self._back = False
        return actions + self._request(obs, lambda i: self.payload_controllers[i], lambda i: self.payload_reference,
                                       self._alive(obs))

    def _switch(self, obs: Observation) -> list[Action]:
        actions, settled = self._confirmations(obs)
        if not settled:
            return actions
        s = self.settings
        self.phase, self._start = Phase.track, obs.t
        detail = f"{s.transition:g} s onto the reference, {self.duration:g} s of it, {s.hold:g} s hold"
        return actions + [PhaseStarted(Phase.track.value, detail)]

    def _track(self, obs: Observation) -> list[Action]:
        s = self.settings
        if obs.t - self._start < s.transition + self.duration + s.hold:
            return []
        return [PhaseStarted(Phase.switch_back.value)] + self._begin_switch_back(obs)

    def _begin_switch_back(self, obs: Observation) -> list[Action]:
        s = self.settings
        self.phase = Phase.switch_back
        self._settle_until = None
        # a robot told to switch may still do so: it is told to switch back as well
        on_payload = [i for i in self._alive(obs)
                      if obs.controllers[i] != s.single_controller or i in self._asked_payload]
        self._back = True
        return self._request(obs, lambda i: s.single_controller, lambda i: hold(self._where(obs, i)), on_payload)

    def _switch_back(self, obs: Observation) -> list[Action]:
        actions, settled = self._confirmations(obs)
        if not settled:
            return actions
        if self._settle_until is None:
            self.payload_reference = None
            # the single-robot controller takes over on a stream of hold setpoints first
            self._settle_until = obs.t + (SETTLE_BEFORE_LAND if self._switched else 0.0)
        if obs.t < self._settle_until:
            return actions
        return actions + self._begin_land(obs)

    def _begin_land(self, obs: Observation) -> list[Action]:
        s = self.settings
        self.phase = Phase.land
        durations = {}
        actions: list[Action] = []
        if self._strict:
            actions.append(PhaseStarted(Phase.land.value, f"high-level land to z = {s.land_height:g} m"))
        for i in self._alive(obs):
            here = obs.estimates[i] or obs.robots[i] or self.formation[i]
            durations[self.names[i]] = max(MIN_LAND_DURATION, (here[2] - s.land_height) / s.land_speed)
            actions.append(Land(i, s.land_height, durations[self.names[i]]))
        self._touchdown = obs.t + max(durations.values(), default=0.0)
        self._heights = None
        return actions + [Note("land", {"height": s.land_height, "durations": durations})]

    def _land(self, obs: Observation) -> list[Action]:
        if obs.t < self._touchdown:
            return []
        if self._heights is None:
            # measured when the landings end: on board the high-level commander then goes idle
            # and stops the motors by itself
            self._heights = {}
            for i in self._alive(obs):
                here = self._where(obs, i, fallback=False)
                self._heights[i] = None if here is None else here[2] - self.settings.land_height
        if obs.t < self._touchdown + LAND_MARGIN:
            return []
        self.phase, self.armed = Phase.done, False
        actions: list[Action] = []
        for i in self._alive(obs):
            height = self._heights.get(i)
            actions.append(MotorsOff(i, height is not None and height <= LANDED_TOLERANCE, height))
        return actions + [Note("arming", {"armed": False})]

    # -- shared steps ---------------------------------------------------------------------------

    def _request(self, obs: Observation, value: Callable[[int], int], then: Callable[[int], Target],
                 robots: Sequence[int]):
        """Ask robots for stabilizer.controller = value(i); each streams then(i) once it confirms."""
        self._switching = {i: value(i) for i in robots}
        self._switched = bool(robots)
        self._deadline = obs.t + SWITCH_TIMEOUT
        return [SetController(i, self._switching[i], then(i)) for i in robots]

    def _confirmations(self, obs: Observation) -> tuple[list[Action], bool]:
        """(actions, whether the switch in progress is over): every robot confirmed, or the
        deadline passed. Then, in the normal sequence, a robot left unconfirmed is a fault; a
        robot that did not confirm the switch back cannot be landed (the landing's setpoints
        would reach the payload controller) and gets an emergency stop."""
        switching = self._switching
        pending = [i for i, value in switching.items() if obs.controllers[i] != value and i in self._alive(obs)]
        if pending and obs.t <= self._deadline:
            return [], False
        self._switching = {}
        if not switching:
            return [], True
        what = "the single-robot controller" if self._back else "the payload controller"
        unconfirmed = ", ".join(f"{self.names[i]} (stabilizer.controller = {switching[i]})" for i in pending)
        reason = f"{unconfirmed} did not show that it runs {what} within {SWITCH_TIMEOUT:g} s"
        actions: list[Action] = [Note("controller_switch", {
            "to": what, "values": {self.names[i]: value for i, value in switching.items()},
            "confirmed": [self.names[i] for i in switching if i not in pending],
            "unconfirmed": [self.names[i] for i in pending]})]
        if pending and self._back:
            for i in pending:
                self._out[i] = "did not confirm the switch back to the single-robot controller"
                actions.append(EmergencyStop(i, self._out[i]))
        if pending and self._strict:
            return actions + self.abort(obs, reason), False
        return actions, True

    def _watch(self, obs: Observation) -> list[Action]:
        if not self.armed:
            return []
        actions: list[Action] = []
        faults = []
        for i, (name, why) in enumerate(zip(self.names, obs.lost)):
            if why is not None and i not in self._out:
                self._out[i] = f"link lost ({why})"
                actions.append(EmergencyStop(i, self._out[i]))  # it may still arrive; nothing else can
                faults.append(f"{name}: link lost ({why})")
        for i in self._alive(obs):
            bits = obs.supervisors[i]
            stopped = [what for bit, what in _STOPPED_BY if bits is not None and bits & (1 << bit)]
            if stopped:
                self._out[i] = f"stopped in flight by its own supervisor ({', '.join(stopped)})"
                actions.append(Stopped(i, self._out[i]))
                faults.append(f"{self.names[i]}: {self._out[i]}")
        if self.landing:
            return actions
        if not faults and obs.frame_age > self._max_gap:
            missing = f" (missing {', '.join(obs.missing)})" if obs.missing else ""
            faults.append(f"mocap: no complete frame for {obs.frame_age:.2f} s{missing}")
        if not faults:
            floor = self.settings.battery_land
            for i in self._alive(obs):
                volts = obs.batteries[i]
                if volts is not None and volts < floor:
                    faults.append(f"{self.names[i]}: battery at {volts:.2f} V, below flight.battery_land {floor:g} V")
                    break
        for reason in faults[:1]:
            actions += self.abort(obs, reason)
        return actions

    def _cable_end(self, obs: Observation, i: int) -> Vec:
        """Where robot i's cable meets the payload in the frame: a rigid payload's attachment
        point (its centre while its attitude is not measured), else the payload."""
        if obs.payload_attitude is None:
            return obs.payload
        return v.add(obs.payload, v.mat_vec(v.quat_to_matrix(obs.payload_attitude), self.attachments[i]))

    def _where(self, obs: Observation, i: int, fallback: bool = True) -> Vec | None:
        """Where a robot is: mocap if fresh, else its own estimate, else (fallback) its formation
        point."""
        here = obs.robots[i] if obs.frame_age < self._max_gap else None
        return here or obs.estimates[i] or (self.formation[i] if fallback else None)

    def _alive(self, obs: Observation) -> list[int]:
        """The robots the flight still commands: link up, not stopped by anyone."""
        return [i for i, why in enumerate(obs.lost) if why is None and i not in self._out]

    def _give_up(self, reason: str) -> list[Action]:
        """A fault before anything was armed: nothing to land."""
        self.fault = reason
        self.phase = Phase.done
        return [Note("fault", {"reason": reason}), Note("abort", {"reason": reason})]
