"""Spec section `reference`: hover, waypoints, figure-8 and CSV trajectories."""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BeforeValidator, Field, ValidationInfo, field_validator

from cabletrans_cli.errors import InputError
from cabletrans_cli.spec.fields import (
    MAX_DISTANCE,
    MAX_SPEED,
    MAX_TIME,
    Angle,
    Model,
    Number,
    number_pair,
    Position3,
    Problem,
    Seconds,
    Triple,
    show,
    nonempty_text,
    ZERO,
)
from cabletrans_cli.spec.files import MB, Unreadable, read_bounded
from cabletrans_cli.spec.messages import one_line

MAX_CSV_BYTES = 64 * MB
MAX_CSV_ROWS = 200_000  # 400 s at 500 Hz: beyond that, a trajectory is data, not a reference

CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
MAX_ACCELERATION = 1e4  # m/s^2
# each column's plausible magnitude (docs/spec.md, "Bounds")
_CSV_BOUNDS = (MAX_TIME,) + (MAX_DISTANCE,) * 3 + (MAX_SPEED,) * 3 + (MAX_ACCELERATION,) * 3


# ---------------------------------------------------------------------------------------------
# references


class HoverReference(Model):
    type: Literal["hover"]
    position: Position3 = ZERO  # m
    yaw: Angle = 0.0  # rad
    # deg, roll, pitch, yaw (z-y-x): the attitude a rigid payload holds (payload.type: rigid)
    payload_attitude: Triple(-360.0, 360.0) = ZERO
    # deg/s about the world x, y, z axes: that attitude turning steadily from t = 0 (rigid)
    payload_rotation: Triple(-360.0, 360.0) = ZERO


class Waypoint(Model):
    time: Seconds  # s
    position: Position3  # m


class WaypointsReference(Model):
    type: Literal["waypoints"]
    waypoints: tuple[Waypoint, ...]
    yaw: Angle = 0.0  # rad
    # deg, roll, pitch, yaw (z-y-x): the attitude a rigid payload holds (payload.type: rigid)
    payload_attitude: Triple(-360.0, 360.0) = ZERO
    # deg/s about the world x, y, z axes: that attitude turning steadily from t = 0 (rigid)
    payload_rotation: Triple(-360.0, 360.0) = ZERO

    @field_validator("waypoints")
    @classmethod
    def _times(cls, points: tuple[Waypoint, ...]) -> tuple[Waypoint, ...]:
        if len(points) < 2:
            raise Problem(f"at least 2 waypoints are required (got {len(points)})")
        if points[0].time != 0.0:
            got = show(points[0].time)
            raise Problem(f"the first waypoint must be at time 0 (got {got})", "[0].time")
        for k in range(1, len(points)):
            if not points[k].time > points[k - 1].time:
                raise Problem(
                    f"must be greater than the previous waypoint's time "
                    f"{show(points[k - 1].time)} (got {show(points[k].time)})",
                    f"[{k}].time",
                )
        return points


class Figure8Reference(Model):
    type: Literal["figure8"]
    center: Position3 = ZERO  # m
    # m, half-widths along x and y
    amplitude: Annotated[tuple[Number(0.0, MAX_DISTANCE), Number(0.0, MAX_DISTANCE)], BeforeValidator(number_pair)] = (1.0, 0.5)
    period: Number(0.01, MAX_TIME, above=0.0) = 8.0  # s
    ramp: Seconds = 2.0  # s, smooth start
    yaw: Angle = 0.0  # rad
    # deg, roll, pitch, yaw (z-y-x): the attitude a rigid payload holds (payload.type: rigid)
    payload_attitude: Triple(-360.0, 360.0) = ZERO
    # deg/s about the world x, y, z axes: that attitude turning steadily from t = 0 (rigid)
    payload_rotation: Triple(-360.0, 360.0) = ZERO


def _read_csv(path: Path) -> list[tuple[float, ...]]:
    """Rows of CSV_COLUMNS (in that order); raises _Problem naming the defect."""
    try:
        text = read_bounded(path, MAX_CSV_BYTES).decode("utf-8-sig")
        lines = list(csv.reader(io.StringIO(text, newline="")))
    except Unreadable as exc:
        raise Problem(f"cannot read {str(path)!r}: {exc}") from None
    except (OSError, ValueError) as exc:  # ValueError: undecodable text, NUL in the path
        reason = getattr(exc, "strerror", None) or "not a readable text file"
        raise Problem(f"cannot read {str(path)!r}: {reason}") from None
    except csv.Error as exc:
        raise Problem(f"{path.name}: malformed CSV ({exc})") from None
    numbered = [(i + 1, row) for i, row in enumerate(lines) if any(cell.strip() for cell in row)]
    if not numbered:
        raise Problem(f"{path.name} is empty")
    if len(numbered) - 1 > MAX_CSV_ROWS:
        raise Problem(f"{path.name}: more than {MAX_CSV_ROWS} data rows")
    _, header = numbered[0]
    names = [cell.strip() for cell in header]
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise Problem(f"{path.name}: header lacks column(s) {', '.join(missing)}")
    index = [names.index(c) for c in CSV_COLUMNS]
    rows: list[tuple[float, ...]] = []
    for line, row in numbered[1:]:
        if len(row) != len(names):
            raise Problem(f"{path.name} line {line}: expected {len(names)} values (got {len(row)})")
        values = []
        for column, i, bound in zip(CSV_COLUMNS, index, _CSV_BOUNDS):
            try:
                v = float(row[i])
            except ValueError:
                raise Problem(
                    f"{path.name} line {line}: {column} is not a number (got {show(row[i].strip())})"
                ) from None
            if not math.isfinite(v):
                raise Problem(f"{path.name} line {line}: {column} is not finite")
            if abs(v) > bound:
                raise Problem(f"{path.name} line {line}: {column} must be within +-{show(bound)} (got {show(v)})")
            values.append(v)
        if rows and not values[0] > rows[-1][0]:
            raise Problem(
                f"{path.name} line {line}: t must be strictly increasing "
                f"({show(values[0])} after {show(rows[-1][0])})"
            )
        rows.append(tuple(values))
    if len(rows) < 2:
        raise Problem(f"{path.name}: at least 2 data rows are required (got {len(rows)})")
    return rows


def load_csv_trajectory(path: str | os.PathLike):
    """The CSV trajectory as a float array of shape (N, 10), columns CSV_COLUMNS."""
    import numpy as np

    try:
        return np.array(_read_csv(Path(path)), dtype=float)
    except Problem as exc:
        raise InputError(one_line(exc.message)) from None


class CsvReference(Model):
    type: Literal["csv"]
    # absolute after validation; relative paths are taken from the spec file's folder
    file: Annotated[Path, BeforeValidator(nonempty_text)]
    yaw: Angle = 0.0  # rad
    # deg, roll, pitch, yaw (z-y-x): the attitude a rigid payload holds (payload.type: rigid)
    payload_attitude: Triple(-360.0, 360.0) = ZERO
    # deg/s about the world x, y, z axes: that attitude turning steadily from t = 0 (rigid)
    payload_rotation: Triple(-360.0, 360.0) = ZERO

    @field_validator("file")
    @classmethod
    def _readable(cls, value: Path, info: ValidationInfo) -> Path:
        base = (info.context or {}).get("base_dir") or Path.cwd()
        try:
            resolved = Path(os.path.abspath(Path(base) / value))
        except ValueError:  # e.g. an embedded NUL
            raise Problem(f"cannot read {str(value)!r}: not a valid path") from None
        _read_csv(resolved)
        return resolved

    def table(self):
        """The trajectory rows as an (N, 10) array, columns CSV_COLUMNS."""
        return load_csv_trajectory(self.file)


Reference = Annotated[
    Union[HoverReference, WaypointsReference, Figure8Reference, CsvReference],
    Field(discriminator="type"),
]
