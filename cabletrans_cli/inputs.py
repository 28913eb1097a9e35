"""From a spec file and the command line to a checked `TeamConfig`.

Every problem with the input surfaces here, before anything runs, as one InputError sentence
naming the file and the spec field (exit code 2): the spec's own validation, the command-line
overrides, a QP that cannot hold the payload at hover, and, wherever the C firmware will run,
its limits (team size, hyperplanes per robot, the range of every parameter it is uploaded).
"""

from __future__ import annotations

import importlib.util
import os
from enum import Enum

from cabletrans_cli.config import AllocationMethod, Implementation, PhysicsModel, TeamConfig, resolve
from cabletrans_cli.control.allocation import hover_problem
from cabletrans_cli.errors import InputError
from cabletrans_cli.spec import load_spec, with_overrides


class Target(str, Enum):
    """What the config is for: it decides which limits apply."""

    validate = "validate"  # firmware limits when the spec runs the firmware or has a flight section
    sim = "sim"  # firmware limits with controller.implementation firmware
    sitl = "sitl"  # the C firmware always runs
    fly = "fly"


def load_config(
    path: str | os.PathLike,
    target: Target = Target.sim,
    *,
    duration: float | None = None,
    allocation: AllocationMethod | None = None,
    implementation: Implementation | None = None,
) -> TeamConfig:
    source = str(path)
    exp = load_spec(path)
    if target in (Target.sitl, Target.fly):
        implementation = Implementation.firmware
    if duration is not None or allocation is not None or implementation is not None:
        exp = with_overrides(
            exp,
            duration=duration,
            allocation=allocation.value if allocation is not None else None,
            implementation=implementation.value if implementation is not None else None,
        )
    config = resolve(exp, source)
    check(config, source, target)
    return config


def check(config: TeamConfig, source: str, target: Target = Target.sim) -> None:
    """The checks of load_config on a config made otherwise (tests, sweeps)."""
    rigid_problem = _rigid_payload_problem(config, target)
    if rigid_problem is not None:
        raise InputError(f"{source}: {rigid_problem}")
    runs_firmware = config.controller.implementation is Implementation.firmware or (
        target is Target.validate and config.flight is not None
    )
    if runs_firmware:
        from cabletrans_cli.firmware.params import check_limits

        check_limits(config, source)
    if config.physics is PhysicsModel.hybrid and importlib.util.find_spec("mujoco") is None:
        raise InputError(f"{source}: physics: hybrid runs on MuJoCo, which is not installed "
                         "(pip install 'cabletrans[hybrid]').")
    problem = hover_problem(config)
    if problem is not None:
        raise InputError(f"{source}: {problem}")


def _rigid_payload_problem(config: TeamConfig, target: Target) -> str | None:
    """What cannot run a rigid payload yet: it flies in `sim` with the Python controllers, on
    either physics, from the air or (hybrid) from the ground."""
    if not config.has_rigid_payload:
        return None
    if target in (Target.sitl, Target.fly):
        return f"payload.type: rigid: `cabletrans {target.value}` does not carry a rigid payload yet (sim does)"
    if config.controller.implementation is Implementation.firmware:
        return "controller.implementation: a rigid payload runs with the Python controllers only (the firmware's is to come)"
    return None
