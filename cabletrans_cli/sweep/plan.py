"""A sweep file -> its runs: every combination of its axes as a checked spec, keyed by a hash
of that spec (which includes its implementation and allocation).

Every problem surfaces here as one InputError sentence before anything runs: a field path the
spec does not have, a value the spec refuses (naming the axis and the value), a combination
the checks of `sim` refuse (naming the run's parameters).
"""

from __future__ import annotations

import copy
import os
import hashlib
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from cabletrans_cli.config import TeamConfig, resolve
from cabletrans_cli.errors import InputError
from cabletrans_cli.inputs import Target, check
from cabletrans_cli.report.metrics import DEFAULT_SETTLE
from cabletrans_cli.spec import Experiment, load_spec
from cabletrans_cli.spec.fields import show
from cabletrans_cli.spec.messages import format_error, one_line
from cabletrans_cli.spec.yaml_flavour import Loader
from cabletrans_cli.sweep.file import MAX_RUNS, Range, SweepFile, load_sweep, read_text
from cabletrans_cli.sweep.paths import PathError, parse_path, set_path
from cabletrans_cli.sweep.ring import COUNT_PATH, set_count

SEED_COLUMN = "sensing.seed"
KEY_LENGTH = 16  # hex digits of the spec's sha256: a run's name in the folder


@dataclass(frozen=True)
class PlannedRun:
    key: str  # sha256 of the run's spec, KEY_LENGTH hex digits
    params: dict[str, Any]  # column -> value: the axes, then implementation and allocation
    spec_yaml: str  # the whole spec that runs, every default filled in
    settle: float  # s, the report's settling time for this run


@dataclass
class Plan:
    name: str
    sweep_path: Path
    base_path: Path
    base_hash: str  # sha256 of the base spec as validated: a changed base spec changes it
    sweep: SweepFile
    axes: dict[str, list]  # grid axes: path -> values, in the file's order
    sampled: list[str]  # the sampled fields' paths
    runs: list[PlannedRun] = field(default_factory=list)

    @property
    def columns(self) -> list[str]:
        """The parameter columns of the results table, in order."""
        return list(self.runs[0].params) if self.runs else []


def spec_key(spec_yaml: str) -> str:
    return hashlib.sha256(spec_yaml.encode()).hexdigest()[:KEY_LENGTH]


def _apply(data: dict, path: str, value: Any) -> None:
    if path == COUNT_PATH:
        set_count(data, value)
    else:
        set_path(data, path, value)


def _validate(data: dict, base: Path, what: str, source: str) -> tuple[Experiment, TeamConfig]:
    """The spec data as a checked Experiment and its config; InputError naming `what` (the
    axis and value)."""
    base_source = str(base)
    try:
        exp = Experiment.model_validate(data, context={"base_dir": base.parent})
    except ValidationError as exc:
        raise InputError(one_line(f"{source}: {what}: {format_error(base_source, exc.errors()[0])}")) from None
    try:
        config = resolve(exp, base_source)
        check(config, base_source, Target.sim)
    except InputError as exc:
        raise InputError(one_line(f"{source}: {what}: {exc}")) from None
    return exp, config


def _describe(params: dict) -> str:
    return "the run " + ", ".join(f"{k} = {v if isinstance(v, (int, float)) else show(v)}" for k, v in params.items())


def make_plan(sweep_path: str | Path) -> Plan:
    sweep_path = Path(sweep_path)
    sweep = load_sweep(sweep_path)
    source = str(sweep_path)
    base_path = Path(os.path.normpath(sweep_path.parent / sweep.base))  # an absolute base stays as it is
    base = load_spec(base_path)  # the base spec's own problems, in the spec's words
    base_data = yaml.load(read_text(base_path, "spec file"), Loader=Loader)  # noqa: S506 - the spec's safe loader
    base_hash = hashlib.sha256(base.to_yaml().encode()).hexdigest()

    for section, paths in (("set", sweep.set), ("grid", sweep.grid),
                           ("samples.fields", sweep.samples.fields if sweep.samples else {})):
        for path in paths:
            try:
                parse_path(path)
            except InputError as exc:
                raise InputError(f"{source}: {section}: {exc}") from None
    sampled = list(sweep.samples.fields) if sweep.samples else []
    for path in sampled:
        if path in sweep.grid:
            raise InputError(f"{source}: samples.fields.{path}: also a grid axis; vary a field one way")
    if SEED_COLUMN in sweep.grid or SEED_COLUMN in sampled:
        raise InputError(f"{source}: {SEED_COLUMN}: give noise seeds as `seeds`, not as an axis")

    # the fixed fields: the team size first (it builds the robots the other paths then reach)
    fixed = copy.deepcopy(base_data)
    for path, value in sorted(sweep.set.items(), key=lambda item: item[0] != COUNT_PATH):
        try:
            _apply(fixed, path, value)
        except PathError as exc:
            raise InputError(f"{source}: set {path}: {exc}") from None
    fixed_exp, _ = _validate(copy.deepcopy(fixed), base_path, "set", source)
    implementations = sweep.implementations or [fixed_exp.controller.implementation]
    if sweep.seeds is not None and fixed_exp.sensing is None and not any(p.startswith("sensing") for p in [*sweep.grid, *sampled]):
        raise InputError(f"{source}: seeds: the base spec has no sensing section, so every seed would run the same; "
                         "add the measurement model (docs/spec.md, `sensing`) to the base spec or to `set`")

    axes = {path: values.values() if isinstance(values, Range) else list(values) for path, values in sweep.grid.items()}
    # each axis value alone on the fixed fields: a bad value is named with its axis
    for path, values in axes.items():
        for value in values:
            data = copy.deepcopy(fixed)
            try:
                _apply(data, path, value)
            except PathError as exc:
                raise InputError(f"{source}: grid {path}: {exc}") from None
            _validate(data, base_path, f"grid {path} = {show(value)}", source)

    draws: list[dict] = [{}]
    if sweep.samples is not None:
        rng = np.random.default_rng(sweep.samples.seed)
        draws = [{path: dist.draw(rng) for path, dist in sweep.samples.fields.items()} for _ in range(sweep.samples.count)]
    seeds = sweep.seeds if sweep.seeds is not None else [None]
    total = len(draws) * len(seeds) * len(implementations) * len(sweep.allocations)
    for values in axes.values():
        total *= len(values)
    if total > MAX_RUNS:
        raise InputError(f"{source}: {total} runs; a sweep runs at most {MAX_RUNS}")

    plan = Plan(sweep.name or sweep_path.stem, sweep_path, base_path, base_hash, sweep, axes, sampled)
    seen: set[str] = set()
    for point in itertools.product(*axes.values()):
        for k, draw in enumerate(draws):
            for seed in seeds:
                for implementation in implementations:
                    for allocation in sweep.allocations:
                        params: dict[str, Any] = dict(zip(axes, point))
                        if sweep.samples is not None:
                            params["sample"] = k
                            params.update(draw)
                        if seed is not None:
                            params[SEED_COLUMN] = seed
                        params["implementation"] = implementation
                        params["allocation"] = allocation
                        run = _planned(fixed, params, base_path, source, sweep)
                        if run.key not in seen:  # two ways to the same spec run once
                            seen.add(run.key)
                            plan.runs.append(run)
    return plan


def _planned(fixed: dict, params: dict, base_path: Path, source: str, sweep: SweepFile) -> PlannedRun:
    data = copy.deepcopy(fixed)
    ordered = sorted(params.items(), key=lambda item: item[0] != COUNT_PATH)
    try:
        for path, value in ordered:
            if path == "sample":
                continue
            if path == "implementation":
                set_path(data, "controller.implementation", value)
            elif path == "allocation":
                set_path(data, "controller.allocation", value)
            else:
                _apply(data, path, value)
    except PathError as exc:
        raise InputError(f"{source}: {_describe(params)}: {exc}") from None
    exp, config = _validate(data, base_path, _describe(params), source)
    spec_yaml = config.spec_yaml  # the spec with every default filled in (Experiment.to_yaml)
    settle = sweep.settle if sweep.settle is not None else min(DEFAULT_SETTLE, exp.duration / 2)
    return PlannedRun(spec_key(spec_yaml), params, spec_yaml, settle)
