"""Scenario files: TOML in, a frozen, fully validated ``Scenario`` out.

A scenario names FMUs (built-in by name or any FMI 2.0 or 3.0 co-simulation ``.fmu`` by path), their parameters,
the connections between them, scheduled events, the master algorithm and what to record. Loading resolves
every name against the FMUs' model descriptions and collects *every* problem before anything runs (the fmpy
``ValidationError(problems)`` pattern); one ``ScenarioError`` lists them all, each with its file and key.

Composition: ``base = "other.toml"`` names a scenario this one inherits from, ``include = ["a.toml", ...]``
names fragments (e.g. a parameter set). They are merged in the order base, includes, this file: tables merge
key by key (later wins), ``[[connections]]`` and ``[[events]]`` are appended, other arrays are replaced.
Overrides (``--set fmu.parameter=value`` or ``--set simulation.key=value``) are applied last. Reading and
composing the files is ``orchestrator.compose``, which also says where each value was written: a problem is
reported against the file and key that hold the bad value (a base file, an include, the command line).

The entry point of three modules: ``compose`` reads and merges the files, ``validation`` checks the merged
document and builds the frozen types of ``model``, reading each FMU's model description through
``modeldescription``. docs/orchestrator.md lists what a user gets for each kind of bad input.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from .compose import compose
from .errors import Problem, ScenarioError
from .model import Scenario, Value
from .resolver import BuildingResolver, Resolver
from .validation import validate

__all__ = ["load_scenario"]


def load_scenario(path: str | Path, overrides: Mapping[str, Value] | None = None, *,
                  resolve: Resolver | None = None) -> Scenario:
    """Read, compose and validate a scenario; raise ``ScenarioError`` listing every problem found.

    ``resolve`` maps each FMU reference to its .fmu file (``orchestrator.resolver``); a command passes the one
    it created, so that it builds each FMU once however many scenarios it loads. By default a new
    ``BuildingResolver``: built-in FMUs named by the scenario are built first if missing or stale.
    """
    path = Path(path)
    problems: list[Problem] = []
    composed = compose(path, problems)
    if problems and not composed.document:
        raise ScenarioError(problems)
    return validate(path, composed, problems, resolve if resolve is not None else BuildingResolver(), overrides)
