"""Steady stretches of a run in one C call (firmware/host/fast_forward.h).

With the firmware's controllers every part of a control tick is C: the team's controllers
(ct_team_update) and the physics' step (the hybrid physics' ct_mujoco_step, the taut model's
ct_taut_step). Between two ticks the simulator must see in Python (a look of the flight
procedure), a `FastForward` hands the ticks to ct_fast_forward, which runs them one after the
other exactly as the tick-by-tick loop does, and stops at the first tick where anything would
happen: robots coming closer than the collision distance or moving apart again, an allocation
that falls back, a cable going slack or taut, a contact starting or ending, a divergence. That
tick is then the loop's again, so events and results are those of the loop. The ticks to log
(samples, scenes) run on in C, which keeps a copy of each one's state and outputs before its
step: the loop logs them from those, as it would have logged them itself. Used only where a
run has no ground monitor (whose checks need every step's state) and no sensing (whose views
are drawn tick by tick).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from cabletrans_cli.config import Implementation, TeamConfig
from cabletrans_cli.control.interface import TeamOutputs
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.physics.state import DIVERGED, Forces, State

_NONE = (math.nan, math.nan, math.nan)  # a tick without a tracked reference
# Ticks per call at most: the log's chunks, the progress bar and Ctrl-C see the run at least
# this often (0.5 s simulated at 500 Hz).
STRETCH = 250
# Ticks asked for at least. Each call computes the references of every tick it asks for, so a
# stretch grows as ticks turn out steady (twice the ticks the last one ran) and shrinks to this
# where they are not, e.g. while an allocation falls back tick after tick.
SHORTEST = 4


class Logged(NamedTuple):
    """A tick to log that ran in C, as the loop would have seen it before its step."""

    tick: int
    t: float  # s
    state: State
    forces: Forces  # the step before it
    outputs: TeamOutputs
    reference: Reference | None  # the payload's (or the robot's)


class FastForward:
    def __init__(self, config: TeamConfig, team, physics, log_every: int, scene_every: int):
        """team: a firmware.team.FirmwareTeam; physics: a backend with its C side (`core`,
        `row`, `read_after`, `decode`): physics.hybrid.HybridTeam or physics.taut_native.NativeTeam;
        log_every, scene_every: control ticks between two samples, two scenes (tick_log)."""
        n = len(config.robots)
        self.team, self.physics = team, physics
        self.n, self.dt, self.substeps = n, config.physics_step, config.control_substeps
        f = ffi.new("ct_ff *")
        f.params, f.states, f.inputs, f.outputs = team.params, team.states, team.inputs, team.outputs
        self._saved = ffi.new("ct_state[]", n)
        self._commands = ffi.new("double[]", 4 * n)
        f.saved, f.out, f.commands = self._saved, team.output_block, self._commands
        f.collision_distance = config.collision_distance
        f.bound = DIVERGED
        f.tracked = 13 * n if config.payload is not None else 0
        f.log_every, f.scene_every = log_every, scene_every
        self._row_size = physics.core.row_size
        self._block = n * (lib.CT_TEAM_OUTPUT + 3 * n)  # the team's output block
        self._captured = ffi.new("int[]", STRETCH)
        self._capture = ffi.new("double[]", STRETCH * (self._row_size + self._block))
        f.capture, f.captured_ticks = self._capture, self._captured
        self.ff = f
        pairs = n * (n - 1) // 2
        self._touching, self._closest = ffi.new("int[]", max(1, pairs)), ffi.new("double[]", max(1, pairs))
        f.touching, f.closest = self._touching, self._closest
        self._stop = ffi.new("int *")
        self._capacity = 0
        self._resume = 0  # the first tick worth trying again after one that was not steady
        self._span = SHORTEST  # ticks the next call asks for at most

    @staticmethod
    def applies(config: TeamConfig, physics, ground_monitor) -> bool:
        return (config.controller.implementation is Implementation.firmware and hasattr(physics, "core")
                and ground_monitor is None and config.sensing is None)

    def run(self, tick: int, state, director, quiet: int, tracking: list[float], collisions):
        """Up to `quiet` ticks from `tick` (time state.t) while nothing happens. tracking:
        [sum of squared errors, samples, last error] of the run, updated; collisions: the run's
        CollisionMonitor (its closest approach updated). Returns (ticks that ran, the state and
        forces now, whether the last one's step changed something the monitors must see, the
        ticks to log among them as `Logged`)."""
        if tick < self._resume:
            return 0, None, None, False, []
        times = []
        t = state.t
        quiet = min(quiet, self._span)
        while len(times) < quiet and not director.done(tick + len(times), t):
            times.append(t)
            for _ in range(self.substeps):
                t += self.dt  # as MuJoCo advances its clock
        if not times:
            return 0, None, None, False, []
        kinds, refs, tracked, payload_references = [], [], [], []
        for now in times:
            references, reference = director.references(now)
            k, r = self.team.commands(references, now)
            kinds += k
            refs += r
            tracked += reference.position if reference is not None else _NONE
            payload_references.append(reference)
        self._reserve(len(times))
        self._kinds[0 : len(kinds)] = kinds
        self._references[0 : len(refs)] = refs
        self._tracked[0 : len(tracked)] = tracked
        f = self.ff
        f.first_tick = tick
        f.sq_error, f.error_samples, f.last_error = tracking
        f.min_distance = collisions.min_distance
        contacts = [collisions.in_contact.get(pair) for pair in collisions.pairs]
        for k, contact in enumerate(contacts):
            self._touching[k] = contact is not None
            self._closest[k] = contact.distance if contact is not None else math.inf
        ran = lib.ct_fast_forward(self.physics.core, f, len(times), self.substeps, self._kinds,
                                  self._references, self._tracked, self.physics.row, self._stop)
        tracking[:] = [f.sq_error, f.error_samples, f.last_error]
        collisions.min_distance = f.min_distance
        for k, contact in enumerate(contacts):
            if contact is not None:
                contact.distance = self._closest[k]
        director.ticks_ran(ran)
        self._span = min(STRETCH, max(SHORTEST, 2 * ran))
        if self._stop[0] == lib.CT_FF_BEFORE:
            self._resume = tick + ran + 1  # the loop runs that one
        if not ran:
            return 0, None, None, False, []
        logged = self._logged(tick, times, kinds, payload_references)
        state, forces = self.physics.read_after(ran * self.substeps)
        return ran, state, forces, self._stop[0] == lib.CT_FF_AFTER, logged

    def _logged(self, tick: int, times: list[float], kinds: list[int], references: list) -> list[Logged]:
        """The ticks the last call captured."""
        n, size, block = self.n, self._row_size, self._block
        out = []
        for c, j in enumerate(self._captured[0 : self.ff.captured]):
            values = ffi.unpack(self._capture + c * (size + block), size + block)
            state, forces = self.physics.decode(values[:size], times[j])
            outputs = self.team.outputs_from(values[size:], kinds[j * n : (j + 1) * n])
            out.append(Logged(tick + j, times[j], state, forces, outputs, references[j]))
        return out

    def _reserve(self, ticks: int) -> None:
        if ticks > self._capacity:
            self._capacity = ticks
            self._kinds = ffi.new("int[]", ticks * self.n)
            self._references = ffi.new("double[]", ticks * self.n * lib.CT_TEAM_REFERENCE)
            self._tracked = ffi.new("double[]", 3 * ticks)

