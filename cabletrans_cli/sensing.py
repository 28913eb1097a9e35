"""What each robot knows, when the spec has `sensing` (docs/spec.md, docs/physics.md): motion-
capture frames relayed over the radio, and its own estimate of its own state.

- Motion capture: a frame every `mocap_every` control ticks of every body's true position plus
  Gaussian noise (per axis), rounded to `mocap_resolution` as the packed external positions
  are, and a rigid payload's attitude turned by a small rotation whose axis-angle components
  are Gaussian (`mocap_attitude_noise`); a frame is lost with probability `mocap_drop`, and sent
  `mocap_latency` s after capture.
- Radio: each robot gets each sent frame `radio_delay` s later, or not at all (`radio_loss`,
  drawn for every robot and frame). A frame counts from the first control tick at or after its
  arrival; a robot keeps its last frame until a newer one arrives (a dropout holds the last
  value, as the firmware's peer positions do). Every robot starts with a frame of the start.
- Its own state: the truth behind a first-order lag of time constant `estimate_lag` (position
  and velocity) plus Gaussian noise; the attitude turned by a small rotation whose axis-angle
  components are Gaussian; the body rate plus Gaussian noise. A stated simplification of
  crazyflie-firmware's Kalman filter (docs/physics.md says what it leaves out).
One generator seeded with `seed` draws every number, in a fixed order: a run is reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import SensingSettings, TeamConfig
from cabletrans_cli.state import RobotState
from cabletrans_cli.vec3 import Quat, Vec


class Frame(NamedTuple):
    """One motion-capture frame as a robot receives it."""

    captured: float  # s
    arrived: float  # s, at the robot
    payload: Vec | None  # m (None: no payload)
    robots: tuple[Vec, ...]  # m, every robot's position
    payload_attitude: Quat | None = None  # a rigid payload's, body to world


class View(NamedTuple):
    """What one robot knows at a control tick."""

    robot: RobotState  # its estimate of its own state
    frame: Frame  # the newest motion-capture frame it has received
    team: tuple[Vec, ...]  # m, every robot's position: the frame's, its own from its estimate


class MocapModel:
    """Bodies' positions as the motion-capture host sends them: noise, rounding, lost frames
    (`sim` through Sensing, the SITL's stream directly)."""

    def __init__(self, settings: SensingSettings, rng: np.random.Generator):
        self.settings = settings
        self.rng = rng
        self.delay = settings.mocap_latency + settings.radio_delay  # s, capture to a robot

    def capture(self, bodies: list[Vec], noisy: bool = True) -> list[Vec]:
        s = self.settings
        if noisy:
            noise = self.rng.standard_normal((len(bodies), 3)) * np.asarray(s.mocap_noise)
            bodies = [tuple(b[k] + noise[j, k] for k in range(3)) for j, b in enumerate(bodies)]
        if s.mocap_resolution > 0.0:
            res = s.mocap_resolution
            bodies = [tuple(round(x / res) * res for x in b) for b in bodies]
        return bodies

    def capture_attitude(self, attitude: Quat, noisy: bool = True) -> Quat:
        """A rigid body's attitude as captured: turned by a small Gaussian rotation."""
        sigma = self.settings.mocap_attitude_noise
        if not noisy or sigma == 0.0:
            return attitude
        turn = self.rng.standard_normal(3) * sigma
        return v.quat_integrate(attitude, tuple(turn.tolist()), 1.0)

    def dropped(self) -> bool:
        """Whether the frame just captured is lost."""
        return bool(self.rng.random() < self.settings.mocap_drop)


class Sensing:
    def __init__(self, config: TeamConfig, state):
        """state: the run's first state (the frame every robot starts with)."""
        s: SensingSettings = config.sensing
        self.settings = s
        self.n = len(config.robots)
        self.dt = config.controller.period
        self.rng = np.random.default_rng(s.seed)
        self.mocap = MocapModel(s, self.rng)
        self._lag = 1.0 - math.exp(-self.dt / s.estimate_lag) if s.estimate_lag > 0.0 else 1.0  # per tick
        first = self._capture(state, state.t, noisy=False)
        self.last = [first] * self.n  # each robot's newest frame
        self._coming: list[deque[Frame]] = [deque() for _ in range(self.n)]  # sent, not yet arrived
        self._estimates = [(r.position, r.velocity) for r in state.robots]  # the lagged truth
        self._tick = 0  # control ticks seen

    def views(self, state) -> list[View]:
        """Every robot's view at the next control tick (time state.t): called once a tick."""
        t, s = state.t, self.settings
        if self._tick > 0 and self._tick % s.mocap_every == 0:
            self._send(self._capture(state, t, noisy=True))
        self._tick += 1
        for i, coming in enumerate(self._coming):
            while coming and coming[0].arrived <= t + 1e-12:
                self.last[i] = coming.popleft()
        out = []
        for i, robot in enumerate(state.robots):
            own = self._estimate(i, robot)
            team = list(self.last[i].robots)
            team[i] = own.position
            out.append(View(own, self.last[i], tuple(team)))
        return out

    # -- motion capture and radio ---------------------------------------------------------

    def _capture(self, state, t: float, noisy: bool) -> Frame:
        bodies = [r.position for r in state.robots] + ([state.payload.position] if state.payload is not None else [])
        bodies = self.mocap.capture(bodies, noisy)
        payload = bodies[self.n] if state.payload is not None else None
        attitude = None
        if state.payload is not None and state.payload.attitude is not None:
            attitude = self.mocap.capture_attitude(state.payload.attitude, noisy)
        return Frame(t, t, payload, tuple(bodies[: self.n]), attitude)

    def _send(self, frame: Frame) -> None:
        if self.mocap.dropped():
            return
        arrived = frame.captured + self.mocap.delay
        lost = self.rng.random(self.n) < self.settings.radio_loss
        for coming, gone in zip(self._coming, lost):
            if not gone:
                coming.append(frame._replace(arrived=arrived))

    # -- each robot's own estimate --------------------------------------------------------

    def _estimate(self, i: int, truth: RobotState) -> RobotState:
        s, k = self.settings, self._lag
        p, vel = truth.position, truth.velocity
        if s.estimate_lag > 0.0:
            p, vel = self._estimates[i]
            p = v.add(p, v.scale(k, v.sub(truth.position, p)))
            vel = v.add(vel, v.scale(k, v.sub(truth.velocity, vel)))
            self._estimates[i] = (p, vel)
        e = self.rng.standard_normal(12)
        position = (p[0] + s.position_noise * e[0], p[1] + s.position_noise * e[1], p[2] + s.position_noise * e[2])
        velocity = (vel[0] + s.velocity_noise * e[3], vel[1] + s.velocity_noise * e[4], vel[2] + s.velocity_noise * e[5])
        turn = (s.attitude_noise * e[6], s.attitude_noise * e[7], s.attitude_noise * e[8])
        attitude = v.quat_integrate(truth.attitude, turn, 1.0) if s.attitude_noise > 0.0 else truth.attitude
        w = truth.body_rate
        rate = (w[0] + s.rate_noise * e[9], w[1] + s.rate_noise * e[10], w[2] + s.rate_noise * e[11])
        return RobotState(position, velocity, attitude, rate)


def measured(team, views: list[View] | None):
    """(what each robot's controller got, the capture time of the frame behind it) at the last
    tick, from the team that got `views`; None without sensing."""
    if views is None:
        return None
    return [(m, view.frame.captured) for m, view in zip(team.measured, views)]
