"""What a sweep's fork server imports before it forks the cases (its *preload*): the work every case would
otherwise repeat, done once per sweep process or Dask worker.

- ``BASE``: the orchestrator's heavy modules and the third-party ones every case uses (fmpy, mcap, numpy,
  pythonfmu's runtime, threadpoolctl for the log's provenance);
- the top-level modules of every distribution the sweep's FMUs declare in ``resources/requirements.txt``
  that is one of the project's own dependencies (pyproject.toml), with the part of each that its top-level
  import leaves lazy (``packaging.preloaded_modules``): scipy's root finders for the tether, TPS and helio FMUs
  (0.7 s, no longer for a sweep of FMUs that do not declare scipy), the helio FMU's ``lamberthub`` (which
  imports numba, 0.3 s) and ``pyerfa`` (``erfa``). Only names, never an FMU's own modules (those are bundled
  in each FMU and must be imported from there, docs/architecture.md), and only the project's dependencies:
  a foreign FMU's other requirements are imported by its case as they would be anywhere;
- last, ``WARM_UP`` (orchestrator/sweep/warmup.py), which initializes what those imports left lazy (numba's
  compilation target, 0.4–0.6 s at a process's first compiled call or cache load).

The orchestrator imports no physics package here either: the modules are named by strings, and
``multiprocessing``'s fork server imports them in its own process.
"""

from __future__ import annotations

from ..model import Scenario
from ..packaging import preloaded_modules

BASE = ("orchestrator.sweep.child", "orchestrator.execution", "fmpy", "fmpy.fmi2", "mcap.writer", "numpy",
        "pythonfmu", "pythonfmu.fmi2slave", "threadpoolctl")
WARM_UP = "orchestrator.sweep.warmup"


def preload(scenario: Scenario | None) -> list[str]:
    """The fork server's preload for the cases of ``scenario`` (None: ``BASE`` and the warm-up only)."""
    extra = [] if scenario is None else preloaded_modules(instance.model.path for instance in scenario.fmus.values())
    return [*BASE, *(m for m in extra if m not in BASE), WARM_UP]
