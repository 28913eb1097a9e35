"""Steady stretches of a run in one C call (firmware/host/fast_forward.h).

With the firmware's controllers every part of a control tick is C: the team's controllers
(ct_team_update) and the physics' step (the hybrid physics' ct_mujoco_step, the taut model's
ct_taut_step). Between two ticks the simulator must see in Python (a look of the flight
procedure, a log sample, a scene), a `FastForward` hands the ticks to ct_fast_forward, which
runs them one after the other exactly as the tick-by-tick loop does, and stops at the first
tick where anything would happen: robots coming closer than the collision distance or moving
apart again, an allocation that falls back, a cable going slack or taut, a contact starting or
ending, a divergence. That tick is then the loop's again, so events, logs and results are those
of the loop. Used only where a run has no ground monitor (whose checks need every step's
state) and no sensing (whose views are drawn tick by tick).
"""

from __future__ import annotations

import math

from cabletrans_cli.config import Implementation, TeamConfig
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.physics.state import DIVERGED

_NONE = (math.nan, math.nan, math.nan)  # a tick without a tracked reference


class FastForward:
    def __init__(self, config: TeamConfig, team, physics):
        """team: a firmware.team.FirmwareTeam; physics: a backend with its C side (`core`,
        `row`, `read_after`): physics.hybrid.HybridTeam or physics.taut_native.NativeTeam."""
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
        self.ff = f
        pairs = n * (n - 1) // 2
        self._touching, self._closest = ffi.new("int[]", max(1, pairs)), ffi.new("double[]", max(1, pairs))
        f.touching, f.closest = self._touching, self._closest
        self._stop = ffi.new("int *")
        self._capacity = 0
        self._resume = 0  # the first tick worth trying again after one that was not steady

    @staticmethod
    def applies(config: TeamConfig, physics, ground_monitor) -> bool:
        return (config.controller.implementation is Implementation.firmware and hasattr(physics, "core")
                and ground_monitor is None and config.sensing is None)

    def run(self, tick: int, state, director, quiet: int, tracking: list[float], collisions):
        """Up to `quiet` ticks from `tick` (time state.t) while nothing happens. tracking:
        [sum of squared errors, samples, last error] of the run, updated; collisions: the run's
        CollisionMonitor (its closest approach updated). Returns (ticks that ran, the state and
        forces now, whether the last one's step changed something the monitors must see)."""
        if tick < self._resume:
            return 0, None, None, False
        times = []
        t = state.t
        while len(times) < quiet and not director.done(tick + len(times), t):
            times.append(t)
            for _ in range(self.substeps):
                t += self.dt  # as MuJoCo advances its clock
        if not times:
            return 0, None, None, False
        kinds, refs, tracked = [], [], []
        for now in times:
            references, reference = director.references(now)
            k, r = self.team.commands(references)
            kinds += k
            refs += r
            tracked += reference.position if reference is not None else _NONE
        self._reserve(len(times))
        self._kinds[0 : len(kinds)] = kinds
        self._references[0 : len(refs)] = refs
        self._tracked[0 : len(tracked)] = tracked
        f = self.ff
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
        if self._stop[0] == lib.CT_FF_BEFORE:
            self._resume = tick + ran + 1  # the loop runs that one
        if not ran:
            return 0, None, None, False
        state, forces = self.physics.read_after(ran * self.substeps)
        return ran, state, forces, self._stop[0] == lib.CT_FF_AFTER

    def _reserve(self, ticks: int) -> None:
        if ticks > self._capacity:
            self._capacity = ticks
            self._kinds = ffi.new("int[]", ticks * self.n)
            self._references = ffi.new("double[]", ticks * self.n * lib.CT_TEAM_REFERENCE)
            self._tracked = ffi.new("double[]", 3 * ticks)

