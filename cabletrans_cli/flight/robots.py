"""The flight's record of each robot and what the flight command returns."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from cabletrans_cli.outcome import Outcome
from cabletrans_cli.procedure import Target


class PreflightFailed(Exception):
    pass


class ConnectFailed(Exception):
    pass


@dataclass
class FlightResult:
    status: Outcome
    summary: str  # the sentence to print: the outcome, and what became of the team
    log_path: Path
    outcomes: dict  # robot -> what became of it


@dataclass
class FlightRobot:
    index: int
    name: str
    uri: str
    ident: int  # packed-position id
    body: str  # mocap rigid body
    scf: object = None  # cflib's SyncCrazyflie
    mode: str = "idle"  # idle | stream (the supervisor streams `target`) | hl | lost | down
    target: Optional[Target] = None
    controller: Optional[int] = None  # last confirmed stabilizer.controller
    payload_controller: Optional[int] = None  # the stabilizer.controller of its payload controller (preflight)
    last_rx: float = math.inf  # monotonic time of the last packet from it
    lost: Optional[str] = None  # why its link is considered gone
    connected: bool = False
    outcome: str = "not flown"
    sent: dict = field(default_factory=lambda: {"setpoints": 0, "position_packets": 0, "pose_packets": 0,
                                                 "reference_packets": 0})

    @property
    def cf(self):
        return self.scf.cf
