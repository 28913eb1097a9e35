"""The simulation loop: measure -> one controller instance per robot -> physics steps -> log.

Controllers run at the spec's control rate; their motor commands are held over the physics
steps in between (zero-order hold, as a real motor driver does).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum
from itertools import combinations
from pathlib import Path
from typing import Callable

from cabletrans_cli import vec3 as v
from cabletrans_cli.build import build_controllers, build_team
from cabletrans_cli.control.trajectory import make_trajectory
from cabletrans_cli.dynamics import State, is_finite
from cabletrans_cli.log import LogWriter
from cabletrans_cli.scene import SCENE_RATE, SceneBuilder


class Status(str, Enum):
    """How a run ended; the value is what the summary prints."""

    completed = "completed"
    collision = "stopped: robots collided"
    ground_contact = "stopped: ground contact"
    diverged = "stopped: state diverged (non-finite or runaway)"
    interrupted = "interrupted"

    @property
    def exit_code(self) -> int:
        return {Status.completed: 0, Status.interrupted: 130}.get(self, 1)


@dataclass
class Collision:
    time: float  # s
    pair: tuple[str, str]
    distance: float  # m, closest approach during the contact


@dataclass
class RunResult:
    status: Status
    sim_time: float  # s simulated
    wall_time: float  # s
    log_path: Path
    final_payload_error: float | None  # m, |p0 - p_ref| (robot 1 for a team without payload)
    rms_error: float  # m, payload (or robot) tracking error over the run
    min_distance: float  # m, closest robot-robot approach (inf for one robot)
    collisions: list[Collision] = field(default_factory=list)
    slack_events: int = 0
    qp_failures: int = 0  # allocations that fell back (infeasible or unconverged QP)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf

    def as_dict(self) -> dict:
        return {
            "status": self.status.name,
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


def simulate(
    exp,
    log_path: Path,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run the experiment, writing the MCAP log; always finalises the log, even on Ctrl-C."""
    team, state = build_team(exp)
    controllers = build_controllers(exp, team)
    trajectory = make_trajectory(exp.reference)
    names = [r.name for r in exp.robots]

    dt = exp.physics_step
    substeps = max(1, round(1.0 / (exp.control_rate * dt)))
    log_every = max(1, round(exp.control_rate / exp.log_rate))
    # the Foxglove scene: at most SCENE_RATE, never more often than the other topics
    scene_every = max(1, round(exp.control_rate / min(SCENE_RATE, exp.log_rate)))
    scene = SceneBuilder.from_experiment(exp)
    ticks = round(exp.duration * exp.control_rate)
    ground = exp.ground.height if exp.ground is not None else None
    pairs = list(combinations(range(len(names)), 2))
    in_contact: dict[tuple[int, int], Collision] = {}
    collisions: list[Collision] = []
    slack = [False] * len(names)
    slack_events = 0
    qp_failures = 0
    min_distance = math.inf
    sq_error, error_samples = 0.0, 0
    final_error = None
    status = Status.completed

    wall_start = time.perf_counter()
    with LogWriter(
        log_path,
        robots=names,
        spec_yaml=exp.to_yaml(),
        mode="sim",
        allocation=exp.controller.allocation,
        implementation=exp.controller.implementation,
    ) as log:
        try:
            for tick in range(ticks):
                t = state.t
                t_ns = round(t * 1e9)
                reference = trajectory(t)
                if team.has_payload:
                    outputs = [c.update(state.payload, state.robots, reference) for c in controllers]
                    commands = [o[0] for o in outputs]
                    tracked = state.payload.position
                    for name, (_, allocation) in zip(names, outputs):
                        if allocation.status != "solved":
                            qp_failures += 1
                            log.event(t_ns, "qp_failure", {"robot": name, "status": allocation.status})
                else:
                    commands = [c.update(r, reference) for c, r in zip(controllers, state.robots)]
                    outputs = None
                    tracked = state.robots[0].position
                final_error = v.norm(v.sub(tracked, reference.position))
                sq_error += final_error * final_error
                error_samples += 1

                if tick % log_every == 0:
                    _log_tick(log, t_ns, state, reference, commands, outputs)
                    if progress is not None:
                        progress(t)
                if tick % scene_every == 0:
                    _log_scene(log, scene, t_ns, state, reference, commands)

                # Collisions: robot centres closer than the collision distance.
                for i, j in pairs:
                    d = v.norm(v.sub(state.robots[i].position, state.robots[j].position))
                    min_distance = min(min_distance, d)
                    contact = in_contact.get((i, j))
                    if d < exp.collision_distance:
                        if contact is None:
                            contact = Collision(t, (names[i], names[j]), d)
                            in_contact[(i, j)] = contact
                            collisions.append(contact)
                            log.event(t_ns, "collision", {"pair": [names[i], names[j]], "distance": d})
                        contact.distance = min(contact.distance, d)
                    elif contact is not None:
                        del in_contact[(i, j)]
                        log.event(t_ns, "collision_end", {"pair": [names[i], names[j]], "distance": d})
                if collisions and exp.on_collision == "stop":
                    status = Status.collision
                    break

                motors = [c.motor_forces for c in commands]
                state, forces = team.step(state, motors, dt, substeps)
                for k, tension in enumerate(forces.tensions):
                    if (tension < 0.0) != slack[k]:
                        slack[k] = tension < 0.0
                        if slack[k]:
                            slack_events += 1
                        kind = "cable_slack" if slack[k] else "cable_taut"
                        log.event(round(state.t * 1e9), kind, {"robot": names[k], "tension": tension})

                if not is_finite(state):
                    status = Status.diverged
                    break
                if ground is not None and _below(state, ground):
                    status = Status.ground_contact
                    break
        except KeyboardInterrupt:
            status = Status.interrupted
        finally:
            result = RunResult(
                status,
                state.t,
                time.perf_counter() - wall_start,
                Path(log_path),
                final_error,
                math.sqrt(sq_error / error_samples) if error_samples else math.nan,
                min_distance,
                collisions,
                slack_events,
                qp_failures,
            )
            end_ns = round(state.t * 1e9)
            log.event(end_ns, "exit", {"status": status.name, "message": status.value})
            log.summary(end_ns, result.as_dict())
    return result


def _below(state: State, height: float) -> bool:
    if state.payload is not None and state.payload.position[2] < height:
        return True
    return any(r.position[2] < height for r in state.robots)


def _log_scene(log: LogWriter, scene: SceneBuilder, t_ns: int, state: State, reference, commands) -> None:
    robots = state.robots
    log.scene(
        t_ns,
        scene.update(
            t_ns,
            state.payload.position if state.payload is not None else None,
            [r.position for r in robots],
            [r.attitude for r in robots],
            [c.thrust for c in commands],
            reference.position,
        ),
    )


def _log_tick(log: LogWriter, t_ns: int, state: State, reference, commands, outputs) -> None:
    if state.payload is not None:
        log.payload_state(t_ns, state.payload.position, state.payload.velocity)
    log.payload_reference(t_ns, reference.position, reference.velocity, reference.acceleration)
    for i, (robot, command) in enumerate(zip(state.robots, commands)):
        log.robot_state(t_ns, i, robot.position, robot.velocity, robot.attitude, robot.body_rate)
        log.robot_command(
            t_ns, i, command.thrust, command.torque, command.motor_forces, command.mu_desired, command.q_desired
        )
        if outputs is not None:
            a = outputs[i][1]
            log.allocation(t_ns, i, a.method, a.status, a.iterations, a.solve_time_us, a.mu)
