"""The cases of a sweep: from a CSV file, a grid (Cartesian product) or random draws, then validated.

A case is a set of overrides (``<fmu>.<parameter>`` or ``simulation.<key>`` → value) applied to the base
scenario. Sources combine as a Cartesian product: CSV rows × grid points × random draws (each source that is
given). Text values (CSV cells, ``--grid`` items) are converted to the type of the FMU variable they set, so
that ``1000`` and ``1000.0`` are the same case. Validation runs every case through ``load_scenario`` before
anything runs, and one ``SweepError`` lists every bad case and column with its file and key.
"""

from __future__ import annotations

import csv
import itertools
import math
import random as stdrandom
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..compose import COMMAND_LINE, toml_value
from ..errors import Problem, ScenarioError, SweepError, show
from ..model import Scenario, Value
from ..resolver import BuildingResolver, Resolver
from ..scenario import load_scenario
from .spec import RandomRange

CASE_COLUMN = "case"
GRID = "--grid"
CASE_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,199}")  # names <case>.mcap and <case>.json in the folder


@dataclass(frozen=True)
class Case:
    """One case: an id, its overrides in column order, and where it came from (for error messages)."""

    id: str
    overrides: Mapping[str, Value]
    file: str = COMMAND_LINE  # the file that defines the case
    where: str = ""  # e.g. "row 3", "grid point 2", "random draw 4"


@dataclass(frozen=True)
class ValidatedCase:
    """A case with its composed, validated scenario."""

    case: Case
    scenario: Scenario


def sweep_error(problems: Sequence[Problem], what: str = "sweep") -> SweepError:
    """One ``SweepError`` listing every problem (``.problems`` keeps them)."""
    return SweepError(problems=problems, what=what)


# ----------------------------------------------------------------------------------------------- values


def variable_type(scenario: Scenario, key: str) -> str | None:
    """The FMI type of the variable ``<fmu>.<parameter>`` names, or None if unknown (or a simulation key)."""
    fmu, _, name = key.partition(".")
    instance = scenario.fmus.get(fmu)
    variable = instance.model.variables.get(name) if instance is not None else None
    return variable.type if variable is not None else None


def _float(value: Value, what: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"expected {what}, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"expected {what}, got {show(value)}") from None
    except OverflowError:  # an integer beyond 1.8e308
        raise ValueError(f"expected {what} within the range of a 64-bit float, got {show(value)}") from None


def convert(value: Value, kind: str | None) -> Value:
    """``value`` (text or typed) as the FMI type ``kind``; raise ValueError when it is not one."""
    if kind == "Real":
        number = _float(value, "a number")
        if not math.isfinite(number):
            raise ValueError(f"expected a finite number, got {value!r}")
        return number
    if kind in ("Integer", "Enumeration"):
        number = _float(value, "a whole number")
        if not number.is_integer():
            raise ValueError(f"expected a whole number, got {value!r}")
        return int(number)
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text in ("true", "1", "yes"):
            return True
        if text in ("false", "0", "no"):
            return False
        raise ValueError(f"expected true or false, got {value!r}")
    if kind == "String":
        return value if isinstance(value, str) else str(value)
    if isinstance(value, str):  # unknown variable or a simulation key: read as TOML, a bare word is a string
        return toml_value(value)
    return value


def _convert_all(scenario: Scenario, raw: Mapping[str, Value], file: str, where: str,
                 problems: list[Problem]) -> dict[str, Value]:
    typed: dict[str, Value] = {}
    for key, value in raw.items():
        try:
            typed[key] = convert(value, variable_type(scenario, key))
        except (ValueError, TypeError) as exc:
            problems.append(Problem(file, f"{where}: {key}", str(exc)))
    return typed


# ----------------------------------------------------------------------------------------------- sources


def cases_from_csv(path: Path, scenario: Scenario, problems: list[Problem]) -> list[Case]:
    """One case per row; a ``case`` column gives ids (default ``row-0001``…); empty cells are not overridden."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except FileNotFoundError:
        problems.append(Problem(str(path), "(file)", "file not found"))
        return []
    except IsADirectoryError:
        problems.append(Problem(str(path), "(file)", "names a folder, not a CSV file"))
        return []
    except UnicodeDecodeError as exc:
        problems.append(Problem(str(path), "(file)", f"not UTF-8 text (byte offset {exc.start}); save it as UTF-8"))
        return []
    except (OSError, ValueError, csv.Error) as exc:  # a NUL in the name, a name too long, a field too large
        problems.append(Problem(str(path), "(file)", f"cannot be read as CSV: {exc}"))
        return []
    if not rows:
        problems.append(Problem(str(path), "(file)", "no cases: a header row and at least one row of values"))
        return []
    columns = [c for c in rows[0] if c is not None]
    for column in columns:
        if column != CASE_COLUMN and "." not in column:
            problems.append(Problem(str(path), f"column {column!r}",
                                    "expected <fmu>.<parameter>, simulation.<key> or 'case'"))
    cases, seen = [], {}
    for number, row in enumerate(rows, start=1):
        where = f"row {number}"
        if None in row:
            problems.append(Problem(str(path), where, "more values than columns"))
            continue
        case_id = (row.get(CASE_COLUMN) or "").strip() or f"row-{number:04d}"
        if not CASE_ID.fullmatch(case_id):
            problems.append(Problem(str(path), f"{where}: case", f"case id {show(case_id)} must be 1 to 200 letters, "
                                    "digits, '_', '-' or '.', not starting with '-' or '.' (it names the case's "
                                    "log and record files)"))
            continue
        if case_id in seen:
            problems.append(Problem(str(path), f"{where}: case", f"case id {case_id!r} repeats row {seen[case_id]}"))
        seen[case_id] = number
        raw = {c: v.strip() for c, v in row.items() if c != CASE_COLUMN and "." in c and v is not None and v.strip()}
        cases.append(Case(case_id, _convert_all(scenario, raw, str(path), f"{where} (case {case_id})", problems),
                          str(path), where))
    return cases


def parse_grid(texts: Iterable[str], problems: list[Problem]) -> dict[str, list[str]]:
    """``["fmu.param=v1,v2", ...]`` → {key: [text values]}."""
    grid: dict[str, list[str]] = {}
    for text in texts:
        key, sep, values = text.partition("=")
        key = key.strip()
        items = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or "." not in key or not items:
            problems.append(Problem(COMMAND_LINE, f"{GRID} {text}", "expected <fmu>.<parameter>=v1,v2,..."))
        elif key in grid:
            problems.append(Problem(COMMAND_LINE, f"{GRID} {text}", f"{key} is given twice"))
        else:
            grid[key] = items
    return grid


def cases_from_grid(grid: Mapping[str, Sequence[Value]], scenario: Scenario, file: str,
                    problems: list[Problem]) -> list[Case]:
    """The Cartesian product of the grid, the first key varying slowest."""
    typed: dict[str, list[Value]] = {}
    for key, values in grid.items():
        typed[key] = []
        for value in values:
            try:
                typed[key].append(convert(value, variable_type(scenario, key)))
            except (ValueError, TypeError) as exc:
                problems.append(Problem(file, f"{'grid' if file != COMMAND_LINE else GRID} {key}", str(exc)))
    keys = list(typed)
    return [Case(f"grid-{i:04d}", dict(zip(keys, point, strict=True)), file, f"grid point {i}")
            for i, point in enumerate(itertools.product(*typed.values()), start=1)]


def cases_from_random(ranges: Mapping[str, RandomRange], count: int, seed: int, scenario: Scenario,
                      problems: list[Problem]) -> list[Case]:
    """``count`` draws, reproducible from ``seed`` (Python's Mersenne Twister, keys drawn in sorted order)."""
    if not ranges:
        problems.append(Problem(str(scenario.file), "sweep.random",
                                "--random needs ranges: [sweep.random] \"<fmu>.<parameter>\" = {min = …, max = …}"))
        return []
    rng = stdrandom.Random(seed)
    cases = []
    for i in range(1, count + 1):
        overrides: dict[str, Value] = {}
        for key in sorted(ranges):
            overrides[key] = _draw(rng, ranges[key], variable_type(scenario, key))
        cases.append(Case(f"random-{i:04d}", overrides, str(scenario.file), f"random draw {i} (seed {seed})"))
    return cases


def _draw(rng: stdrandom.Random, spec: RandomRange, kind: str | None) -> Value:
    if spec.kind == "choices":
        return spec.choices[rng.randrange(len(spec.choices))]
    if spec.kind == "uniform":
        if kind in ("Integer", "Enumeration"):
            return rng.randint(math.ceil(spec.low), math.floor(spec.high))
        return rng.uniform(spec.low, spec.high)
    value = rng.gauss(spec.mean, spec.std)
    if spec.low is not None:
        value = max(value, spec.low)
    if spec.high is not None:
        value = min(value, spec.high)
    return round(value) if kind in ("Integer", "Enumeration") else value


def combine(*sources: list[Case]) -> list[Case]:
    """The Cartesian product of the given (non-empty) sources; ids join when more than one source is given."""
    given = [s for s in sources if s]
    if not given:
        return []
    if len(given) == 1:
        return list(given[0])
    cases = []
    for parts in itertools.product(*given):
        overrides: dict[str, Value] = {}
        for part in parts:
            overrides.update(part.overrides)
        cases.append(Case("_".join(p.id for p in parts), overrides, parts[0].file,
                          " × ".join(p.where for p in parts)))
    return cases


# ----------------------------------------------------------------------------------------------- validation


def _override_column(problem: Problem, overrides: Mapping[str, Value]) -> str | None:
    """The case column a scenario problem is about (``fmus.lin.parameters.x`` → ``lin.x``), if any."""
    if problem.file == COMMAND_LINE:
        return problem.key.removeprefix("--set ")
    parts = problem.key.split(".")
    if len(parts) == 4 and parts[0] == "fmus" and parts[2] == "parameters" and f"{parts[1]}.{parts[3]}" in overrides:
        return f"{parts[1]}.{parts[3]}"
    if len(parts) == 2 and parts[0] == "simulation" and problem.key in overrides:
        return problem.key
    return None


def validate_cases(path: Path, cases: Sequence[Case], base_overrides: Mapping[str, Value] | None = None,
                   problems: list[Problem] | None = None, *, resolve: Resolver | None = None) -> list[ValidatedCase]:
    """Compose and validate every case (``load_scenario(path, base_overrides | case.overrides)``), the FMUs
    resolved by ``resolve`` (one ``BuildingResolver`` for all cases by default).

    Raises one ``SweepError`` naming every bad case, each problem with its file and key, together with the
    ``problems`` found earlier (e.g. while reading the cases).
    """
    problems = list(problems or [])
    validated = []
    resolve = resolve if resolve is not None else BuildingResolver()
    for case in cases:
        try:
            scenario = load_scenario(path, {**(base_overrides or {}), **case.overrides}, resolve=resolve)
        except ScenarioError as exc:
            label = f"{case.where} (case {case.id})" if case.where else f"case {case.id}"
            for p in exc.problems:
                column = _override_column(p, case.overrides)
                if column is not None:  # a bad override: the case's own file and column
                    problems.append(Problem(case.file, f"{label}: {column}", p.message))
                else:
                    problems.append(Problem(p.file, f"{label}: {p.key}", p.message))
            continue
        validated.append(ValidatedCase(case, scenario))
    if problems:
        raise sweep_error(problems, "cases")
    return validated
