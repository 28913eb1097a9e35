"""Field types of the spec: number, vector and gain types, their validators and the _Problem error."""

from __future__ import annotations

import math
import re
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

Vec = tuple[float, float, float]


class _Problem(ValueError):
    """A validation problem whose field path is relative to where it was raised."""

    def __init__(self, message: str, path: str = ""):
        super().__init__(message)
        self.message = message
        self.path = path


# ---------------------------------------------------------------------------------------------
# value formatting and scalar validators


def _show(value: Any) -> str:
    """Short YAML-flavoured rendering of a user value for error messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isfinite(value) and value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    if isinstance(value, int):
        return str(value) if abs(value) < 10**30 else "a huge integer"
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:37] + "...")
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


def _number(value: Any) -> float:
    # bools are ints in Python, but `duration: true` is certainly a mistake
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Problem(f"expected a number (got {_show(value)})")
    try:
        result = float(value)
    except OverflowError:
        raise _Problem("must be a finite number (got a huge integer)") from None
    if not math.isfinite(result):
        raise _Problem(f"must be a finite number (got {_show(value)})")
    return result


def _whole(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Problem(f"expected a whole number (got {_show(value)})")
    return value


def _triple(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return tuple(value)
    raise _Problem(f"expected a list of 3 numbers (got {_show(value)})")


def _gain(value: Any) -> Any:
    # a scalar gain applies to x, y and z alike
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return tuple(value)
    raise _Problem(f"expected a number or a list of 3 numbers (got {_show(value)})")


def _pair(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return tuple(value)
    raise _Problem(f"expected a list of 2 numbers (got {_show(value)})")


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise _Problem(f"expected a string (got {_show(value)})")
    if not value.strip():
        raise _Problem("must not be empty")
    return value


_ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]+")


def _robot_name(value: Any) -> str:
    value = _text(value)
    if not _ROBOT_NAME.fullmatch(value):
        raise _Problem(f"must contain only letters, digits, '_' and '-' (got {_show(value)})")
    return value


def _choice(*options: str):
    def check(value: Any) -> str:
        # "min-norm" and "min_norm" both read naturally; store the underscore form
        if isinstance(value, str) and value.replace("-", "_") in options:
            return value.replace("-", "_")
        raise _Problem(f"expected one of: {', '.join(options)} (got {_show(value)})")

    return BeforeValidator(check)


Num = Annotated[float, BeforeValidator(_number)]
Positive = Annotated[float, BeforeValidator(_number), Field(gt=0)]
NonNegative = Annotated[float, BeforeValidator(_number), Field(ge=0)]
Vec3 = Annotated[tuple[Num, Num, Num], BeforeValidator(_triple)]
PositiveVec3 = Annotated[tuple[Positive, Positive, Positive], BeforeValidator(_triple)]
Gain3 = Annotated[tuple[NonNegative, NonNegative, NonNegative], BeforeValidator(_gain)]
Text = Annotated[str, BeforeValidator(_text)]

_ZERO: Vec = (0.0, 0.0, 0.0)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
