"""Sweep file: YAML text -> validated `SweepFile`, every problem one `InputError` sentence.

A sweep file names a base spec and what varies (docs/sweep.md): grid axes, random samples,
noise seeds, implementations and allocations, and how runs are judged and kept. The values of
the axes are checked against the spec later (`plan`), where the base spec is known.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import BeforeValidator, Field, ValidationError, field_validator, model_validator

from cabletrans_cli.errors import InputError
from cabletrans_cli.spec.fields import Model, Number, Problem, Text, choice, show, whole_number
from cabletrans_cli.spec.files import MB, Unreadable, read_bounded
from cabletrans_cli.spec.messages import format_error, one_line
from cabletrans_cli.spec.yaml_flavour import Loader

MAX_RUNS = 1_000_000  # a sweep beyond this is a typo, not a study
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")


class Range(Model):
    """Evenly spaced values from start to stop (both included): `num` of them, or every `step`."""

    start: Number()
    stop: Number()
    step: Optional[Number(above=0.0)] = None
    num: Optional[Annotated[int, BeforeValidator(whole_number), Field(ge=1, le=MAX_RUNS)]] = None

    @model_validator(mode="after")
    def _one_spacing(self) -> "Range":
        if (self.step is None) == (self.num is None):
            raise Problem("give either step or num")
        if self.step is not None and (self.stop - self.start) / self.step > MAX_RUNS:
            raise Problem(f"more than {MAX_RUNS} values", "step")
        return self

    def values(self) -> list[float]:
        if self.num is not None:
            if self.num == 1:
                return [self.start]
            return [self.start + (self.stop - self.start) * k / (self.num - 1) for k in range(self.num)]
        span = self.stop - self.start
        step = math.copysign(self.step, span) if span else self.step
        count = int(math.floor(abs(span) / self.step + 1e-9)) + 1
        # k * step, not a running sum: 0.1 steps stay 0.30000000000000004-free where they can
        return [round(self.start + k * step, 12) for k in range(count)]


def _axis_values(value: Any) -> Any:
    if isinstance(value, dict):
        return value  # a range: validated as Range
    if not isinstance(value, list):
        raise Problem(f"expected a list of values or a range {{start, stop, step or num}} (got {show(value)})")
    if not value:
        raise Problem("an axis needs at least one value")
    return value


AxisValues = Annotated[Union[Range, list[Any]], BeforeValidator(_axis_values)]


class Distribution(Model):
    """One spec field's random values: exactly one of the distributions, with its parameters."""

    uniform: Optional[tuple[Number(), Number()]] = None  # [low, high)
    loguniform: Optional[tuple[Number(above=0.0), Number(above=0.0)]] = None  # [low, high), log-uniform
    normal: Optional[tuple[Number(), Number(0.0)]] = None  # [mean, standard deviation]
    integers: Optional[tuple[Annotated[int, BeforeValidator(whole_number)], Annotated[int, BeforeValidator(whole_number)]]] = None  # [low, high], both included
    choice: Optional[list[Any]] = None  # each equally likely

    @model_validator(mode="after")
    def _exactly_one(self) -> "Distribution":
        given = [name for name in DISTRIBUTIONS if getattr(self, name) is not None]
        if len(given) != 1:
            raise Problem(f"give exactly one of: {', '.join(DISTRIBUTIONS)}")
        name = given[0]
        params = getattr(self, name)
        if name in ("uniform", "loguniform", "integers") and not params[0] <= params[1]:
            raise Problem(f"low must not exceed high (got {show(params[0])} and {show(params[1])})", name)
        if name == "choice" and not params:
            raise Problem("at least one value", name)
        return self

    @property
    def kind(self) -> str:
        return next(name for name in DISTRIBUTIONS if getattr(self, name) is not None)

    def draw(self, rng) -> Any:
        """One value; rng is a numpy Generator."""
        kind, p = self.kind, getattr(self, self.kind)
        if kind == "uniform":
            return float(rng.uniform(p[0], p[1]))
        if kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(p[0]), math.log(p[1]))))
        if kind == "normal":
            return float(rng.normal(p[0], p[1]))
        if kind == "integers":
            return int(rng.integers(p[0], p[1], endpoint=True))
        return p[int(rng.integers(0, len(p)))]


class Samples(Model):
    """Monte Carlo: `count` draws of every field in `fields`, from a generator seeded with `seed`."""

    count: Annotated[int, BeforeValidator(whole_number), Field(ge=1, le=MAX_RUNS)]
    seed: Annotated[int, BeforeValidator(whole_number), Field(ge=0, le=2**63 - 1)] = 0
    fields: dict[str, Distribution]

    @field_validator("fields")
    @classmethod
    def _some(cls, fields: dict) -> dict:
        if not fields:
            raise Problem("name at least one spec field and its distribution")
        return fields


Seed = Annotated[int, BeforeValidator(whole_number), Field(ge=0, le=2**63 - 1)]


def _seeds(value: Any) -> Any:
    # a whole number n: the seeds 0 .. n-1
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= MAX_RUNS:
            raise Problem(f"must be from 1 to {MAX_RUNS} (got {show(value)})")
        return list(range(value))
    if isinstance(value, list) and value:
        return value
    raise Problem(f"expected a number of seeds or a list of seeds (got {show(value)})")


class SweepFile(Model):
    base: Text  # the base spec, relative to the sweep file's folder
    name: Optional[Text] = None  # default: the sweep file's name
    set: dict[str, Any] = {}  # spec fields every run gets
    grid: dict[str, AxisValues] = {}  # spec field path -> its values; every combination runs
    samples: Optional[Samples] = None
    seeds: Optional[Annotated[list[Seed], BeforeValidator(_seeds)]] = None  # sensing.seed values
    implementations: Optional[list[Annotated[Literal["python", "firmware"], choice("python", "firmware")]]] = None
    allocations: list[Annotated[Literal["min_norm", "qp"], choice("min_norm", "qp")]] = ["min_norm", "qp"]
    tracked_below: Number(above=0.0) = 5.0  # cm: a run is tracked when its RMS tracking error is below
    settle: Optional[Number(0.0)] = None  # s, the report's settling time; default min(5, duration / 2)
    time_limit: Number(high=1e6, above=0.0) = 600.0  # s of wall time per run
    logs: Annotated[Literal["all", "failures", "none"], choice("all", "failures", "none")] = "failures"

    @field_validator("implementations", "allocations")
    @classmethod
    def _distinct(cls, values):
        if values is not None:
            if not values:
                raise Problem("name at least one")
            if len(set(values)) != len(values):
                raise Problem("each at most once")
        return values

    @field_validator("seeds")
    @classmethod
    def _distinct_seeds(cls, values):
        if values is not None and len(set(values)) != len(values):
            raise Problem("each seed at most once")
        return values


def parse_sweep(text: str, source: str = "<sweep>") -> SweepFile:
    try:
        data = yaml.load(text, Loader=Loader)  # noqa: S506 - the spec's safe loader
    except yaml.YAMLError as exc:
        raise InputError(one_line(f"{source}: YAML syntax error: {exc}")) from None
    if not isinstance(data, dict):
        raise InputError(f"{source}: a sweep file is a mapping of fields (got {show(data)})")
    try:
        return SweepFile.model_validate(data)
    except ValidationError as exc:
        message = format_error(source, exc.errors()[0])
        # a field path as a key reads as itself: grid['payload.mass'] -> grid payload.mass
        message = re.sub(r"\b(grid|set|fields)\['([^']*)'\]", r"\1 \2", message)
        raise InputError(one_line(message)) from None


def read_text(path: str | os.PathLike, what: str) -> str:
    try:
        raw = read_bounded(path, MB, f"{what} is a few kB")
        return raw.decode("utf-8-sig")
    except (OSError, ValueError, Unreadable) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputError(one_line(f"cannot read {what} {str(path)!r}: {reason}")) from None


def load_sweep(path: str | os.PathLike) -> SweepFile:
    return parse_sweep(read_text(path, "sweep file"), str(path))


def is_sweep_file(path: str | os.PathLike) -> bool:
    """Whether a YAML file is a sweep file (it names a `base` spec and has no robots) rather
    than a spec; False for anything unreadable, which the spec loader then reports."""
    try:
        data = yaml.load(Path(path).read_text(encoding="utf-8-sig")[:MB], Loader=Loader)  # noqa: S506
    except (OSError, ValueError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and "base" in data and "robots" not in data
