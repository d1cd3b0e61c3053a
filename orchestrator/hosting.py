"""Where each FMU of a run is hosted, and why: the ``isolation`` policy (docs/orchestrator.md, "Hosting").

``[simulation] isolation`` is a policy for every FMU that does not choose for itself:

- ``"auto"`` (the default): the project's own built-in FMUs, named by their built-in name (``fmu = "tps"``,
  ``"tps@fmi3"``: pure-Python pythonfmu FMUs built from this repository, whose failures are FMI errors) run in
  the master's process; every other FMU runs in a worker process of its own — one given by a path or from an
  SSP package (code from outside the project, possibly native), one with ``python = …`` or a ``step_timeout``
  (its own or the run's: only a worker can be stopped in time);
- ``"process"``: every FMU in a worker process; ``"none"``: every FMU in the master's process.

``[fmus.NAME] isolation = "process" | "none"`` and ``python = …`` (a worker) decide for one FMU whatever the
policy. Under ``"auto"`` every instance of a built-in FMU is hosted in the master, also a second instance of one
in the scenario and an FMU this process has hosted and freed before: the built-in FMUs are re-entrant (they read
data only through their own instance's resources and keep their state in the instance: docs/architecture.md,
"FMUs").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .build import builtin_reference, builtin_sources
from .model import FmuInstance, Scenario, Simulation

IN_WORKER, IN_MASTER = "process", "none"  # the two hostings, as ``isolation`` names them


@dataclass(frozen=True)
class Hosting:
    """Where one FMU runs: ``isolation`` "process" (a worker process of its own) or "none" (the master's
    process), why (``reason``, for ``spacecosim validate``), the worker's interpreter and time limit."""

    isolation: str
    reason: str
    python: str | None = None  # the worker's interpreter; None: the master's
    step_timeout_s: float | None = None  # wall time one FMI call may take in the worker [s]; None: no limit
    builtin: str | None = None  # the built-in FMU's name ("tps" for "tps@fmi3"), None for an FMU given by path

    @property
    def in_worker(self) -> bool:
        return self.isolation == IN_WORKER

    def describe(self) -> str:
        """``in the master (…)`` or ``in a worker (…)``: one line of ``spacecosim validate``."""
        return f"{'in a worker' if self.in_worker else 'in the master'} ({self.reason})"


def plan_hosting(simulation: Simulation, fmus: Mapping[str, FmuInstance]) -> dict[str, Hosting]:
    """The hosting of every FMU, in scenario order."""
    known = builtin_sources()
    plan = {}
    for name, instance in fmus.items():
        found = builtin_reference(instance.reference)
        plan[name] = _host(instance, simulation, found[0] if found is not None and found[0] in known else None)
    return plan


def scenario_hosting(scenario: Scenario) -> dict[str, Hosting]:
    """``plan_hosting`` of a scenario's FMUs."""
    return plan_hosting(scenario.simulation, scenario.fmus)


def _host(instance: FmuInstance, simulation: Simulation, builtin: str | None) -> Hosting:
    timeout_s = instance.step_timeout_s if instance.step_timeout_s is not None else simulation.step_timeout_s
    key = f"fmus.{instance.name}"

    def worker(reason: str) -> Hosting:
        return Hosting(IN_WORKER, reason, instance.python, timeout_s, builtin)

    if instance.isolation == IN_MASTER:
        return Hosting(IN_MASTER, f'{key}.isolation = "none"', builtin=builtin)
    if instance.isolation == IN_WORKER:
        return worker(f'{key}.isolation = "process"')
    if instance.python:
        return worker(f"{key}.python: another interpreter")
    if simulation.isolation == IN_MASTER:
        return Hosting(IN_MASTER, 'simulation.isolation = "none"', builtin=builtin)
    if simulation.isolation == IN_WORKER:
        return worker('simulation.isolation = "process"')
    # "auto"
    if instance.step_timeout_s is not None:
        return worker(f"{key}.step_timeout: only a worker can be stopped in time")
    if simulation.step_timeout_s is not None:
        return worker("simulation.step_timeout: only a worker can be stopped in time")
    if builtin is None:
        return worker("given by path: an FMU from outside the project, possibly native code, is contained")
    return Hosting(IN_MASTER, f"built-in FMU '{builtin}': the project's own Python code, its failures are FMI "
                   "errors", builtin=builtin)
