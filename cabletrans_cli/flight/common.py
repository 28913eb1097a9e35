"""What the parts of the flight share: its outcome, the safety exceptions and the per-robot state."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Callable

from cabletrans_cli.control.trajectory import Reference


class Status(str, Enum):
    completed = "completed: the team flew the reference and landed"
    dry_run = "dry run passed: connect, preflight and mocap checks; no takeoff, setpoint or arming command was sent"
    aborted = "aborted: the team was landed"
    interrupted = "interrupted (Ctrl-C): the team was landed"
    preflight_failed = "preflight failed: nothing was armed"
    connect_failed = "connection failed: nothing was armed"
    failed = "failed (internal error): the team was landed"

    @property
    def exit_code(self) -> int:
        return {Status.completed: 0, Status.dry_run: 0, Status.interrupted: 130}.get(self, 1)


class Abort(Exception):
    """A safety condition: the flight lands the team."""


class PreflightFailed(Exception):
    pass


class ConnectFailed(Exception):
    pass


@dataclass
class FlightResult:
    status: Status
    message: str
    log_path: Path
    outcomes: dict  # robot -> what became of it


@dataclass
class Robot:
    index: int
    name: str
    uri: str
    ident: int
    body: str
    scf: object = None
    mode: str = "idle"  # idle | stream | hl | lost | down
    target: Callable[[float], Reference] | None = None
    controller: int | None = None  # last confirmed stabilizer.controller
    last_rx: float = math.inf  # monotonic time of the last packet from it
    lost: str | None = None  # why its link is considered gone
    connected: bool = False
    outcome: str = "not flown"
    sent: dict = field(default_factory=lambda: {"setpoints": 0, "position_packets": 0})

    @property
    def cf(self):
        return self.scf.cf
