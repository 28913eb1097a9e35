"""The simulation loop: measure -> the team's controllers (one instance per robot) -> physics steps -> log.

Controllers run at the config's control rate; their motor commands are held over the physics
steps in between (zero-order hold, as a real motor driver does). Who commands the robots:
- a run that starts in the air: every robot's controller tracks the config's reference from
  the first tick (`ReferenceRun`), for `duration`;
- a payload team that starts on the ground (hybrid physics): the flight procedure flies it as
  `fly` would, from takeoff to landing (`sim_flight.SimulatedFlight`).
"""

from __future__ import annotations

import gc
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import PhysicsModel, TeamConfig
from cabletrans_cli.control.interface import ControllerKind
from cabletrans_cli.control.trajectory import make_trajectory
from cabletrans_cli.controllers import build_team
from cabletrans_cli.fast_forward import FastForward
from cabletrans_cli.log import LogWriter
from cabletrans_cli.monitors import (
    AllocationMonitor,
    Collision,
    CollisionMonitor,
    ContactMonitor,
    GroundMonitor,
    SlackMonitor,
    diverged,
)
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.physics import make_physics
from cabletrans_cli.sensing import Sensing, measured
from cabletrans_cli.stops import Terminated, stops
from cabletrans_cli.tick_log import TickLogger


@dataclass
class RunResult:
    status: Outcome
    sim_time: float  # s simulated
    wall_time: float  # s
    log_path: Path
    final_payload_error: float | None  # m, |p0 - p_ref| (robot 1 for a team without payload)
    rms_error: float  # m, payload (or robot) tracking error over the run
    min_distance: float  # m, closest robot-robot approach (inf for one robot)
    collisions: list[Collision] = field(default_factory=list)
    slack_events: int = 0
    qp_failures: int = 0  # allocations that fell back (infeasible or unconverged QP)
    message: str = ""  # what ended a flight that did not complete

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf

    def as_dict(self) -> dict:
        return {
            "status": self.status.name,
            "message": self.message,
            "sim_time_s": self.sim_time,
            "wall_time_s": self.wall_time,
            "real_time_factor": self.real_time_factor,
            "final_payload_error_m": self.final_payload_error,
            "rms_error_m": self.rms_error,
            "min_robot_distance_m": self.min_distance if math.isfinite(self.min_distance) else None,
            "collisions": len(self.collisions),
            "first_collision_s": self.collisions[0].time if self.collisions else None,
            "cable_slack_events": self.slack_events,
            "qp_failures": self.qp_failures,
            "log": str(self.log_path),
        }


class ReferenceRun:
    """Every robot tracks the config's reference with its controller, for the config's duration."""

    def __init__(self, config: TeamConfig, sensing: Sensing | None = None):
        self.team = build_team(config, ControllerKind.payload if config.has_payload else ControllerKind.single)
        self.sensing = sensing
        self._views = None
        self.n = len(config.robots)
        self.trajectory = make_trajectory(config.reference)
        self.ticks = config.ticks
        self.fault: str | None = None

    def done(self, tick: int, t: float) -> bool:
        return tick >= self.ticks

    def commands(self, t: float, state):
        """(outputs, the payload's reference (or the robot's without one), events)."""
        references, reference = self.references(t)
        views = self._views = self.sensing.views(state) if self.sensing is not None else None
        return self.team.update(t, state, references, views), reference, []

    def references(self, t: float):
        """(what each robot tracks at time t, the payload's reference (or the robot's))."""
        reference = self.trajectory(t)
        return [reference] * self.n, reference

    def quiet_ticks(self, tick: int, t: float) -> int:
        """How many ticks from this one need nothing but their references (fast_forward)."""
        return self.ticks - tick

    def ticks_ran(self, ticks: int) -> None:
        pass  # nothing counts ticks here

    def measured(self):
        """What each controller got at the last tick (sensing.measured); None: the truth."""
        return measured(self.team, self._views)

    def outcome(self) -> tuple[Outcome, str]:
        return Outcome.completed, ""


def run_length(config: TeamConfig) -> float:
    """s the run is expected to simulate: its duration, or a whole flight's phases."""
    if not config.starts_on_ground:
        return config.duration
    from cabletrans_cli.sim_flight import expected_length

    return expected_length(config)


def simulate(
    config: TeamConfig,
    log_path: Path,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run the config, writing the MCAP log; always finalises the log, with how the run ended:
    completed, stopped by a monitor, interrupted (Ctrl-C), terminated (SIGTERM), or failed (an
    exception, raised again once the log is finished)."""
    with stops(), fewer_collections():
        return _simulate(config, log_path, progress)


@contextmanager
def fewer_collections():
    """The garbage collector's youngest generation collected every 20,000 allocations instead
    of 700. A run allocates short-lived tuples by the million, all freed by reference counting;
    at the default the collector ran so often that its passes over the older generations took a
    fifth of a 10-robot run. Cycles are still collected."""
    before = gc.get_threshold()
    gc.set_threshold(20_000, 50, 50)
    try:
        yield
    finally:
        gc.set_threshold(*before)


def _simulate(config: TeamConfig, log_path: Path, progress: Callable[[float], None] | None) -> RunResult:
    physics, state = make_physics(config)
    sensing = Sensing(config, state) if config.sensing is not None else None
    if config.starts_on_ground:
        from cabletrans_cli.sim_flight import SimulatedFlight

        director = SimulatedFlight(config, sensing)
    else:
        director = ReferenceRun(config, sensing)
    names = config.robot_names
    dt = config.physics_step
    substeps = config.control_substeps
    collisions = CollisionMonitor(names, config.collision_distance)
    slack = SlackMonitor(names)
    allocations = AllocationMonitor(names)
    hybrid = config.physics is PhysicsModel.hybrid
    # a run that starts in the air ends where a body reaches the ground (the taut model: gets
    # below it; the hybrid physics: hits it); a flight takes off from it and lands on it
    ground = None
    if config.ground_height is not None and not config.starts_on_ground:
        ground = GroundMonitor(names, config.ground_height)
    contacts = ContactMonitor() if hybrid else None
    tracking = [0.0, 0, math.nan]  # the tracking error: sum of squares (m^2), samples, last (m)
    status, message = Outcome.completed, ""
    forces = None
    wall_start = time.perf_counter()
    with LogWriter(log_path, config=config, mode="sim") as log:

        def record(events) -> None:
            for t, kind, detail in events:  # mostly none: each check returns [] while nothing happens
                log.event(round(t * 1e9), kind, detail)

        def after_step(state, forces) -> Outcome | None:
            """The monitors' look at a step's result: how the run ends now, if it does."""
            record(slack.check(state.t, forces.tensions))
            if contacts is not None:
                record(contacts.check(state.t, forces.contacts))
            if diverged(state):
                return Outcome.diverged
            if ground is not None:
                record(ground.check(state, forces.contacts if hybrid else None))
                if ground.touched:
                    return Outcome.ground_contact
            return None

        ticks = TickLogger(log, config)
        fast = None
        if FastForward.applies(config, physics, ground):
            fast = FastForward(config, director.team, physics, ticks.log_every, ticks.scene_every)

        def log_tick(tick, t, state, reference, outputs, forces) -> None:
            if ticks.tick(tick, t, state.payload, state.robots, reference, outputs, forces, director.measured) \
                    and progress is not None:
                progress(t)

        try:
            tick = 0
            while not director.done(tick, state.t):
                # the ticks until the next one the loop must see, natively while nothing happens
                quiet = director.quiet_ticks(tick, state.t) if fast is not None else 0
                if quiet and tick:
                    ran, now, after, changed, logged = fast.run(tick, state, director, quiet, tracking, collisions)
                    for k in logged:
                        log_tick(k.tick, k.t, k.state, k.reference, k.outputs, k.forces)
                    if ran:
                        tick, state, forces = tick + ran, now, after
                        end = after_step(state, forces) if changed else None
                        if end is not None:
                            status = end
                            break
                        continue
                t = state.t
                outputs, reference, events = director.commands(t, state)
                record(events)
                record(allocations.check(t, outputs))
                positions = tuple([r.position for r in state.robots])
                if reference is not None:
                    tracked = state.payload.position if state.payload is not None else positions[0]
                    error = v.norm(v.sub(tracked, reference.position))
                    tracking[0] += error * error
                    tracking[1] += 1
                    tracking[2] = error

                log_tick(tick, t, state, reference, outputs, forces)
                record(collisions.check(t, positions))
                if collisions.collisions and config.stop_on_collision:
                    status = Outcome.collision
                    break

                state, forces = physics.step(state, outputs.motor_commands(), dt, substeps)
                end = after_step(state, forces)
                if end is not None:
                    status = end
                    break
                tick += 1
            else:
                status, message = director.outcome()
        except KeyboardInterrupt:
            status = Outcome.interrupted
        except Terminated:
            status = Outcome.terminated
        except BaseException as exc:
            status, message = Outcome.failed, f"{type(exc).__name__}: {exc}"
            raise
        finally:
            result = RunResult(
                status,
                state.t,
                time.perf_counter() - wall_start,
                Path(log_path),
                tracking[2] if tracking[1] else None,
                math.sqrt(tracking[0] / tracking[1]) if tracking[1] else math.nan,
                collisions.min_distance,
                collisions.collisions,
                slack.slack_events,
                allocations.failures,
                message,
            )
            end_ns = round(state.t * 1e9)
            log.event(end_ns, "exit", {"status": status.name, "message": message or status.value})
            log.summary(end_ns, result.as_dict())
    return result
