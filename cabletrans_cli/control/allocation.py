"""Cable-force allocation: split the payload force F_d into desired cable forces mu_i.

Every allocator answers with all robots' forces; each robot's controller instance runs its
own allocator and applies its own row, so the team needs no coordinator.
"""

from __future__ import annotations

from typing import NamedTuple

from cabletrans_cli import vec3 as v
from cabletrans_cli.vec3 import Vec


class Allocation(NamedTuple):
    mu: tuple[Vec, ...]  # N, desired force of each cable on the payload
    method: str
    status: str  # "solved", or why a fallback was used
    iterations: int = 0
    solve_time_us: float = 0.0


class MinNorm:
    """Minimum-norm solution of sum_i mu_i = F_d (seed Eq. 4 for a point mass): F_d / n each."""

    method = "min_norm"

    def __init__(self, team_size: int):
        self.team_size = team_size

    def allocate(self, force: Vec, robot_positions: tuple[Vec, ...], payload_position: Vec) -> Allocation:
        share = v.scale(1.0 / self.team_size, force)
        return Allocation(tuple(share for _ in range(self.team_size)), self.method, "solved")
