"""The physics backends (docs/physics.md), one interface:

    physics, state = make_physics(config)
    state, forces = physics.step(state, motor_commands, dt, substeps)

- `taut`: the exact reduced model of taut cables (the seed's; rigid rods, no contact), stepped
  in C (`taut_native`) with the equations of `taut.py`, the readable reference;
- `hybrid`: MuJoCo: free bodies, cables that go slack, ground contact, collisions.
Both take the motors' commands through `motors` (limits and lag) and hand back a `State` and
the `Forces` one step applied.
"""

from __future__ import annotations

from cabletrans_cli.config import PhysicsModel, TeamConfig
from cabletrans_cli.physics.state import Forces, State, is_finite
from cabletrans_cli.physics.taut import Team


def make_physics(config: TeamConfig):
    """The config's physics and its initial state."""
    if config.physics is PhysicsModel.hybrid:
        from cabletrans_cli.physics.hybrid import HybridTeam

        return HybridTeam.from_config(config)
    from cabletrans_cli.physics.taut_native import NativeTeam

    return NativeTeam.from_config(config)


__all__ = ["Forces", "State", "Team", "is_finite", "make_physics"]
