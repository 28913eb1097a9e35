"""The compiled C firmware (firmware/, built by `pip install` as `_native`) and its constants.

Limits, status codes and fallbacks are the C header's own constants, so the Python side names
them exactly as the firmware does.
"""

from __future__ import annotations

from cabletrans_cli.control.interface import LAST_FEASIBLE, MIN_NORM, SOLVED, fallback_status
from cabletrans_cli.firmware._native import ffi, lib

MAX_ROBOTS = lib.CT_MAX_ROBOTS  # team size
MAX_HYPERPLANES = lib.CT_MAX_HYPERPLANES  # given hyperplanes per robot
RIGID_MAX_ROBOTS = lib.CT_RIGID_MAX_ROBOTS  # team size with a rigid payload

QP_STATUS = {
    lib.CT_QP_SOLVED: SOLVED,
    lib.CT_QP_INFEASIBLE: "primal infeasible",
    lib.CT_QP_MAX_ITER: "maximum iterations reached",  # or its work bound (ctrlQp.work)
    lib.CT_QP_BAD_INPUT: "bad input",
}
FALLBACK = {lib.CT_FALLBACK_LAST_FEASIBLE: LAST_FEASIBLE, lib.CT_FALLBACK_MIN_NORM: MIN_NORM}


def allocation_status(status: int, fallback: int, finite: bool = True) -> str:
    """The allocation's status as the logs write it: "solved", or why and what was used instead
    (the Python allocator's wording, e.g. "primal infeasible; using last feasible"); finite:
    whether every allocated force is a finite number."""
    if not finite:
        return "non-finite solution"
    text = QP_STATUS.get(status, f"status {status}")
    if fallback == lib.CT_FALLBACK_NONE:
        return text
    return fallback_status(text, FALLBACK.get(fallback, f"fallback {fallback}"))



__all__ = ["FALLBACK", "MAX_HYPERPLANES", "MAX_ROBOTS", "QP_STATUS", "RIGID_MAX_ROBOTS", "allocation_status", "ffi", "lib"]
