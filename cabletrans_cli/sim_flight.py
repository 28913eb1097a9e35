"""The flight procedure (procedure.py) flown in a simulation: what `fly` does over cflib, done in
process on the simulated team, for a payload team that starts on the ground.

The procedure's actions become what the robots' firmware would do with them:
- `Arm`, `Stream`: the robot's running controller tracks the streamed target;
- `SetController`: the robot runs a fresh single-robot controller, or a fresh payload cascade
  (PAYLOAD_CONTROLLER), from this tick on, confirmed at once (a controller switch on board
  takes a millisecond), and tracks its new target;
- `Land`: the high-level commander's landing: a minimum-jerk descent to the landing height in
  the given time, after which it goes idle and the motors stop, as on board;
- `MotorsOff`, `EmergencyStop`, `Stopped`: the motors stop.
The procedure observes the simulated truth (the mocap frame is the bodies' true positions; no
estimator, no radio) every procedure.PERIOD, as `fly` looks at it; phases and notes become log
events. With the spec's sensing, the robots' controllers get their own views (sensing.py); the
procedure still looks at the truth.
"""

from __future__ import annotations

import math

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.interface import ControllerKind
from cabletrans_cli.controllers import build_team
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.sensing import Sensing, measured
from cabletrans_cli.control.trajectory import make_trajectory
from cabletrans_cli.procedure import (
    LAND_MARGIN,
    MIN_LAND_DURATION,
    PERIOD,
    SETTLE_BEFORE_LAND,
    SWITCH_TIMEOUT,
    Arm,
    EmergencyStop,
    Land,
    MotorsOff,
    Note,
    Observation,
    PhaseStarted,
    Procedure,
    SetController,
    Stopped,
    Stream,
    min_jerk,
)

PAYLOAD_CONTROLLER = 6  # the stabilizer.controller value of the payload cascade (2026.08's out-of-tree entry)
SPARE = 10.0  # s beyond the longest the phases can take before the run is cut off


def expected_length(config: TeamConfig) -> float:
    """s a flight takes when all goes well: takeoff, the taut hold, the track phase, the settle
    before landing and a landing from the hover's height."""
    s = config.flight
    hover = max(r.formation[2] for r in config.robots) + max(0.0, _top(config) - config.payload.position[2])
    land = max(MIN_LAND_DURATION, (hover - s.land_height) / s.land_speed) + LAND_MARGIN
    return s.takeoff_duration + s.taut_hold + s.transition + config.duration + s.hold + SETTLE_BEFORE_LAND + land


def _top(config: TeamConfig) -> float:
    """m: the highest the payload's reference goes (its start and end points)."""
    trajectory = make_trajectory(config.reference)
    return max(trajectory(0.0).position[2], trajectory(config.duration).position[2])


class SimulatedFlight:
    def __init__(self, config: TeamConfig, sensing: Sensing | None = None):
        self.config = config
        self.sensing = sensing  # what each robot's controller knows (None: the truth)
        self._views = None
        n = len(config.robots)
        self.procedure = Procedure(config, [PAYLOAD_CONTROLLER] * n)
        s = config.flight
        self.team = build_team(config, ControllerKind.single)
        self.running = [s.single_controller] * n  # stabilizer.controller of each robot
        self.targets = [None] * n
        self.motors_on = [False] * n
        self.idle_at = [math.inf] * n  # s: the high-level landing ends, its motors stop
        self.outcomes = ["not flown"] * n
        self.looks = 0  # control ticks, to look at the procedure every PERIOD
        self.look_every = max(1, round(PERIOD * config.controller.rate))
        self.limit = expected_length(config) + s.taut_timeout + 2 * SWITCH_TIMEOUT + SPARE

    # -- the sim loop's side (sim.ReferenceRun's interface) --------------------------------

    def done(self, tick: int, t: float) -> bool:
        return self.procedure.done or t >= self.limit

    def commands(self, t: float, state):
        """(outputs, the payload's reference while the payload controller tracks it, events)."""
        events = []
        if self.looks % self.look_every == 0:
            # a landing that has ended stays ended, whatever the procedure does next
            self.motors_on = [on and t < idle for on, idle in zip(self.motors_on, self.idle_at)]
            obs = self._observe(t, state)
            actions = self.procedure.update(obs) if self.looks else self.procedure.start(obs)
            events = self._carry_out(t, state, actions)
        self.looks += 1
        references, reference = self.references(t)
        views = self._views = self.sensing.views(state) if self.sensing is not None else None
        return self.team.update(t, state, references, views), reference, events

    def references(self, t: float):
        """(what each robot tracks at time t, None: its motors are stopped; the payload's
        reference, None while the payload controller does not track one). No side effects."""
        # after a landing's end the idle high-level commander sends its null setpoint
        references = [target(t) if on and target is not None and t < idle else None
                      for target, on, idle in zip(self.targets, self.motors_on, self.idle_at)]
        reference = self.procedure.payload_reference
        return references, (reference(t) if reference is not None else None)

    def quiet_ticks(self, tick: int, t: float) -> int:
        """How many ticks from this one need nothing of the procedure (see fast_forward)."""
        return (-self.looks) % self.look_every

    def ticks_ran(self, ticks: int) -> None:
        """`ticks` quiet ticks ran elsewhere (fast_forward)."""
        self.looks += ticks

    def measured(self):
        """What each controller got at the last tick (sensing.measured); None: the truth."""
        return measured(self.team, self._views)

    def outcome(self) -> tuple[Outcome, str]:
        if self.procedure.fault is not None:
            return Outcome.aborted, self.procedure.fault
        if not self.procedure.done:
            return Outcome.aborted, f"the flight did not end within {self.limit:.0f} s"
        down = [f"{name} {what}" for name, what in zip(self.config.robot_names, self.outcomes) if what != "landed"]
        if down:
            return Outcome.aborted, "not every robot landed: " + "; ".join(down)
        return Outcome.completed, ""

    # -- the procedure's side --------------------------------------------------------------

    def _observe(self, t: float, state) -> Observation:
        n = len(state.robots)
        robots = tuple(r.position for r in state.robots)
        return Observation(
            t=t,
            robots=robots,
            payload=state.payload.position,
            frame_age=0.0,
            missing=(),
            estimates=robots,
            batteries=(None,) * n,
            controllers=tuple(self.running),
            lost=(None,) * n,
            supervisors=(None,) * n,
            payload_attitude=state.payload.attitude,
        )

    def _carry_out(self, t: float, state, actions) -> list:
        events = []
        for a in actions:
            if isinstance(a, PhaseStarted):
                events.append((t, "phase", {"phase": a.name, **({"detail": a.detail} if a.detail else {})}))
            elif isinstance(a, Note):
                events.append((t, a.kind, a.detail))
            elif isinstance(a, Arm):
                self.motors_on[a.robot] = a.armed
                if a.armed:
                    self.outcomes[a.robot] = "flying"
            elif isinstance(a, Stream):
                self.targets[a.robot] = a.target
            elif isinstance(a, SetController):
                i = a.robot
                kind = ControllerKind.payload if a.value == PAYLOAD_CONTROLLER else ControllerKind.single
                self.team.run(i, kind)  # controllerInit: no memory
                self.running[i] = a.value
                self.targets[i] = a.then
            elif isinstance(a, Land):
                here = state.robots[a.robot].position
                self.targets[a.robot] = min_jerk(here, (here[0], here[1], a.height), t, a.duration)
                self.idle_at[a.robot] = t + a.duration
            elif isinstance(a, MotorsOff):
                self.motors_on[a.robot] = False
                self.outcomes[a.robot] = "landed" if a.landed else f"not landed ({a.height} m above the landing height)"
            elif isinstance(a, (EmergencyStop, Stopped)):
                self.motors_on[a.robot] = False
                self.outcomes[a.robot] = a.reason
                events.append((t, "emergency_stop", {"robot": self.config.robot_names[a.robot], "reason": a.reason}))
        return events
