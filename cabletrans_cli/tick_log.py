"""The sampled topics of a simulated run, for `sim` and `sitl` alike: the payload's state and
reference and each robot's state, command and allocation at the log rate, and the Foxglove
scene at SCENE_RATE (never more often than the log rate)."""

from __future__ import annotations

from typing import Callable, Optional, Sequence

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.interface import ControlOutput
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.physics.state import Forces
from cabletrans_cli.scene import SCENE_RATE, SceneBuilder
from cabletrans_cli.state import PayloadState, RobotState


class TickLogger:
    def __init__(self, log, config: TeamConfig):
        self.log = log  # a LogWriter, or anything with its methods
        self.log_every = config.log_every
        self.scene_every = max(1, round(config.controller.rate / min(SCENE_RATE, config.log_rate)))
        self.scene = SceneBuilder.from_config(config)

    def tick(
        self,
        tick: int,
        t: float,
        payload: Optional[PayloadState],
        robots: Sequence[RobotState],
        reference: Optional[Reference],
        outputs: Sequence[ControlOutput],
        forces: Optional[Forces] = None,
        measured: Optional[Callable[[], Optional[list]]] = None,
    ) -> bool:
        """Log what is due at control tick `tick` (time t, s); True when the sample was written.
        The reference is the payload's (None: no robot tracks one); `forces` what the physics'
        last step applied (None before the first); `measured` gives what each controller got
        with sensing, as (Measurement, the capture time of its frame) per robot."""
        sampled = tick % self.log_every == 0
        scene = tick % self.scene_every == 0
        if not (sampled or scene):
            return False
        t_ns = round(t * 1e9)
        if sampled:
            self._sample(t_ns, payload, robots, reference, outputs, forces)
            for i, (measurement, frame_time) in enumerate((measured() if measured is not None else None) or ()):
                self.log.robot_view(t_ns, i, measurement, frame_time)
        if scene:
            taut = [tension > 0.0 for tension in forces.tensions] if forces is not None and forces.tensions else None
            grounded = [b for pair in forces.contacts if "ground" in pair for b in pair if b != "ground"] if forces else []
            self.log.scene(
                t_ns,
                self.scene.update(
                    t_ns,
                    payload.position if payload is not None else None,
                    [r.position for r in robots],
                    [r.attitude for r in robots],
                    [o.command.thrust for o in outputs],
                    reference.position if reference is not None else None,
                    taut,
                    grounded,
                    payload.attitude if payload is not None else None,
                ),
            )
        return sampled

    def _sample(self, t_ns, payload, robots, reference, outputs, forces) -> None:
        log = self.log
        if payload is not None:
            log.payload_state(t_ns, payload.position, payload.velocity, payload.attitude, payload.body_rate)
        if reference is not None:
            log.payload_reference(t_ns, reference.position, reference.velocity, reference.acceleration)
        for i, (robot, (command, allocation)) in enumerate(zip(robots, outputs)):
            log.robot_state(t_ns, i, robot.position, robot.velocity, robot.attitude, robot.body_rate)
            log.robot_command(
                t_ns, i, command.thrust, command.torque, command.motor_forces, command.mu_desired, command.q_desired
            )
            if allocation is not None:
                log.allocation(
                    t_ns, i, allocation.method, allocation.status, allocation.iterations,
                    allocation.solve_time_us, allocation.mu,
                )
            if forces is not None:
                log.robot_actuation(t_ns, i, forces.thrust[i], forces.torque[i], forces.motor_forces[i])
                if forces.tensions:
                    log.cable(t_ns, i, forces.tensions[i], forces.tensions[i] > 0.0)
