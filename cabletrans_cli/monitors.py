"""Run monitors shared by `sim` and `sitl`: robot collisions, slack cables, ground contact,
touching bodies and divergence. Each `check` returns the events it saw, as (time s, kind, detail) for the log."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations
from typing import Sequence

from cabletrans_cli import vec3 as v
from cabletrans_cli.control.interface import TeamOutputs
from cabletrans_cli.physics import State, is_finite
from cabletrans_cli.vec3 import Vec

Event = tuple[float, str, dict]


@dataclass
class Collision:
    time: float  # s
    pair: tuple[str, str]
    distance: float  # m, closest approach during the contact


class CollisionMonitor:
    """Robot centres closer than the collision distance: a collision event when a pair comes
    that close, a collision_end event when it separates."""

    def __init__(self, names: Sequence[str], distance: float):
        self.names = list(names)
        self.distance = distance
        self.pairs = list(combinations(range(len(self.names)), 2))
        self.in_contact: dict[tuple[int, int], Collision] = {}
        self.collisions: list[Collision] = []
        self.min_distance = math.inf  # m, closest approach of any pair so far

    def check(self, t: float, positions: Sequence[Vec]) -> list[Event]:
        events = []
        for i, j in self.pairs:
            d = v.norm(v.sub(positions[i], positions[j]))
            if d < self.min_distance:
                self.min_distance = d
            if d >= self.distance and not self.in_contact:
                continue  # apart, as every pair was: the common case
            contact = self.in_contact.get((i, j))
            if d < self.distance:
                if contact is None:
                    contact = Collision(t, (self.names[i], self.names[j]), d)
                    self.in_contact[(i, j)] = contact
                    self.collisions.append(contact)
                    events.append((t, "collision", {"pair": list(contact.pair), "distance": d}))
                contact.distance = min(contact.distance, d)
            elif contact is not None:
                del self.in_contact[(i, j)]
                events.append((t, "collision_end", {"pair": list(contact.pair), "distance": d}))
        return events


class SlackMonitor:
    """Slack cables: no tension (the hybrid physics), or a rod that would push (the taut
    model's negative tension, where a real cable goes slack)."""

    def __init__(self, names: Sequence[str]):
        self.names = list(names)
        self.slack = [False] * len(self.names)
        self.slack_events = 0

    def check(self, t: float, tensions: Sequence[float]) -> list[Event]:
        events = []
        for k, tension in enumerate(tensions):
            if (tension <= 0.0) != self.slack[k]:
                self.slack[k] = tension <= 0.0
                if self.slack[k]:
                    self.slack_events += 1
                kind = "cable_slack" if self.slack[k] else "cable_taut"
                events.append((t, kind, {"robot": self.names[k], "tension": tension}))
        return events


IMPACT_SPEED = 0.5  # m/s downwards: a body that meets the ground faster has hit it (hybrid physics)


class GroundMonitor:
    """The ground reached: a ground_contact event when a body first gets there. The taut model
    has no contact, so a body below the ground plane has reached it; in the hybrid physics a
    body rests on the ground, and one that meets it faster than IMPACT_SPEED has hit it."""

    def __init__(self, names: Sequence[str], height: float):
        self.names = list(names)
        self.height = height
        self.touched: set[str] = set()  # robot names and "payload"
        self.first: float | None = None  # s, the first contact
        self._grounded: set[str] = set()  # hybrid: touching the ground after the last step
        self._velocities: dict[str, tuple] = {}  # hybrid: each body's velocity after the last step

    def check(self, state: State, contacts=None) -> list[Event]:
        """contacts: the hybrid physics' touching pairs (None: the taut model, by height)."""
        bodies = [(name, r.velocity) for name, r in zip(self.names, state.robots)]
        if state.payload is not None:
            bodies.append(("payload", state.payload.velocity))
        if contacts is None:
            below = [(name, vel) for name, vel in bodies if _height(state, name, self.names) < self.height]
        else:
            # met the ground this step, at the speed it came with (the contact has slowed it since)
            grounded = {b for pair in contacts if "ground" in pair for b in pair}
            came = self._velocities
            below = [(name, came[name]) for name, _ in bodies
                     if name in grounded - self._grounded and name in came and came[name][2] < -IMPACT_SPEED]
            self._grounded, self._velocities = grounded, dict(bodies)
        events = []
        for body, velocity in below:
            if body not in self.touched:
                self.touched.add(body)
                events.append((state.t, "ground_contact", {"body": body, "speed": v.norm(velocity), "ground_m": self.height}))
        if events and self.first is None:
            self.first = state.t
        return events


class ContactMonitor:
    """Bodies touching (hybrid physics): a contact event when a pair starts to touch (a robot and
    the ground, two robots, a robot and the payload), a contact_end event when it lets go."""

    def __init__(self):
        self.touching: set[tuple[str, str]] = set()
        self._last = ()  # the contacts of the last check, as given

    def check(self, t: float, contacts) -> list[Event]:
        if contacts is self._last:
            return []  # the physics hands back the same tuple while nothing changes
        self._last = contacts
        now = set(contacts)
        events = [(t, "contact", {"bodies": list(pair)}) for pair in sorted(now - self.touching)]
        events += [(t, "contact_end", {"bodies": list(pair)}) for pair in sorted(self.touching - now)]
        self.touching = now
        return events


def _height(state: State, name: str, names: list[str]) -> float:
    return state.payload.position[2] if name == "payload" else state.robots[names.index(name)].position[2]


def diverged(state: State) -> bool:
    """Non-finite or runaway (see physics.state.is_finite)."""
    return not is_finite(state)


class AllocationMonitor:
    """Allocations that fell back (an infeasible or unconverged QP): a qp_failure event each."""

    def __init__(self, names: Sequence[str]):
        self.names = list(names)
        self.failures = 0

    def check(self, t: float, outputs: TeamOutputs) -> list[Event]:
        events = []
        for robot, status in outputs.failures():
            self.failures += 1
            events.append((t, "qp_failure", {"robot": self.names[robot], "status": status}))
        return events
