"""The ``[sweep]`` table of a scenario: what a sweep is called, which outputs it tabulates, default cases.

Shape (every key optional)::

    [sweep]
    name = "tether-mass"                       # names the output folder logs/<name>/ (default: simulation.name)
    outputs = ["tether.max_tension_N", ...]    # columns of the results table (default: every output)
    cases = "cases.csv"                        # default CSV of cases, relative to the scenario file

    [sweep.grid]                               # default grid (Cartesian product), like --grid
    "tether.scheme" = ["EA", "EAED"]

    [sweep.random]                             # ranges drawn by --random N --seed S
    "tether.payload_mass_kg" = { min = 1000, max = 4000 }        # uniform (whole numbers for an Integer)
    "tether.start_eccentricity" = { mean = 0.03, std = 0.005, min = 0.0, max = 0.99 }   # normal, clipped
    "tether.scheme" = { choices = ["EA", "EAED"] }               # one of, equally likely

Problems are collected (``Problem`` with the scenario file and the dotted key), never raised one by one.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import Problem, show
from ..model import Scenario, Value

SWEEP_KEYS = {"name", "outputs", "cases", "grid", "random"}
RANDOM_KEYS = {"min", "max", "mean", "std", "choices"}
NAME = re.compile(r"[A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class RandomRange:
    """How one parameter is drawn: uniform on [min, max], normal (mean, std) clipped to [min, max], or choices."""

    key: str
    kind: str  # "uniform" | "normal" | "choices"
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    choices: tuple[Value, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """The validated ``[sweep]`` table."""

    name: str
    outputs: tuple[str, ...]
    cases_file: Path | None = None
    grid: Mapping[str, tuple[Value, ...]] = field(default_factory=dict)
    random: Mapping[str, RandomRange] = field(default_factory=dict)


def all_outputs(scenario: Scenario) -> list[str]:
    """Every output of every FMU, as ``<fmu>.<variable>``, in model-description order."""
    return [f"{name}.{v.name}" for name, inst in scenario.fmus.items() for v in inst.model.variables.values()
            if v.causality == "output"]


def _number(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    return abs(value) <= sys.float_info.max if isinstance(value, int) else math.isfinite(value)


def parse_spec(scenario: Scenario, problems: list[Problem]) -> SweepSpec:
    """Read ``scenario.sweep``; append a ``Problem`` per bad key to ``problems``, placed in the file that holds
    the value (``Scenario.place``)."""
    table = scenario.sweep or {}

    def problem(key: str, message: str) -> None:
        problems.append(Problem(*scenario.place(key), message))

    for key in sorted(set(table) - SWEEP_KEYS):
        problem(f"sweep.{key}", f"unknown key (allowed: {', '.join(sorted(SWEEP_KEYS))})")
    name = table.get("name", scenario.simulation.name)
    if not isinstance(name, str) or not NAME.fullmatch(name):
        problem("sweep.name", f"must be a name of letters, digits, '-', '_' or '.', got {show(name)}")
        name = scenario.simulation.name

    known = all_outputs(scenario)
    outputs = table.get("outputs", known)
    if isinstance(outputs, str):
        outputs = [outputs]
    if not isinstance(outputs, list):
        problem("sweep.outputs", "must be a list of \"<fmu>.<output>\" names")
        outputs = known
    for i, text in enumerate(outputs):
        if text not in known:
            problem(f"sweep.outputs[{i}]", f"{show(text)} is not an output of the scenario's FMUs")
    outputs = [o for o in outputs if o in known]

    cases_file = None
    if "cases" in table:
        if isinstance(table["cases"], str) and table["cases"]:
            try:
                cases_file = (scenario.file.parent / table["cases"]).resolve()
                found = cases_file.is_file()
            except (OSError, ValueError) as exc:  # a NUL byte, a name too long
                problem("sweep.cases", f"cannot be used as a file name ({exc}): {show(table['cases'])}")
                cases_file, found = None, True
            if not found:
                problem("sweep.cases", f"file not found: {table['cases']}")
        else:
            problem("sweep.cases", "must be the name of a CSV file")

    grid: dict[str, tuple[Value, ...]] = {}
    raw_grid = table.get("grid", {})
    if not isinstance(raw_grid, Mapping):
        problem("sweep.grid", "must be a table of \"<fmu>.<parameter>\" = [values]")
        raw_grid = {}
    for key, values in raw_grid.items():
        if not isinstance(values, list) or not values:
            problem(f"sweep.grid.{key}", "must be a non-empty list of values")
        else:
            grid[key] = tuple(values)

    random: dict[str, RandomRange] = {}
    raw_random = table.get("random", {})
    if not isinstance(raw_random, Mapping):
        problem("sweep.random", "must be a table of \"<fmu>.<parameter>\" = {min=…, max=…} or {choices=[…]}")
        raw_random = {}
    for key, entry in raw_random.items():
        parsed = _random_range(key, entry, lambda k, m, key=key: problem(f"sweep.random.{key}{k}", m))
        if parsed is not None:
            random[key] = parsed
    return SweepSpec(name, tuple(outputs), cases_file, grid, random)


def _random_range(key: str, entry: Any, problem) -> RandomRange | None:
    if not isinstance(entry, Mapping):
        problem("", "must be a table: {min = …, max = …}, {mean = …, std = …} or {choices = […]}")
        return None
    bad = sorted(set(entry) - RANDOM_KEYS)
    if bad:
        problem(f".{bad[0]}", f"unknown key (allowed: {', '.join(sorted(RANDOM_KEYS))})")
        return None
    if "choices" in entry:
        choices = entry["choices"]
        if set(entry) != {"choices"}:
            problem("", "choices cannot be combined with min, max, mean or std")
        elif not isinstance(choices, list) or not choices:
            problem(".choices", "must be a non-empty list")
        else:
            return RandomRange(key, "choices", choices=tuple(choices))
        return None
    numbers = {k: entry[k] for k in ("min", "max", "mean", "std") if k in entry}
    for k, v in numbers.items():
        if not _number(v):
            problem(f".{k}", f"must be a finite number, got {show(v)}")
            return None
    low, high = numbers.get("min"), numbers.get("max")
    if low is not None and high is not None and not low < high:
        problem("", f"min ({low}) must be below max ({high})")
        return None
    if "mean" in numbers or "std" in numbers:
        if "mean" not in numbers or "std" not in numbers or numbers["std"] <= 0:
            problem("", "a normal distribution needs mean and a positive std")
            return None
        return RandomRange(key, "normal", low, high, numbers["mean"], numbers["std"])
    if low is None or high is None:
        problem("", "a uniform range needs min and max")
        return None
    return RandomRange(key, "uniform", low, high)
