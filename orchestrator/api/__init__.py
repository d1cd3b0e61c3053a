"""The Python API of spacecosim, for scripts and notebooks (docs/api.md); ``from orchestrator import run, …``.

``runs`` (``run`` → ``Run``), ``signals`` (``open_log`` → ``Log``: DataFrames and arrays of recorded signals),
``sweeps`` (``sweep`` → DataFrame), ``plots`` (``Run.plot``); ``target`` and ``sensitivity`` are
``orchestrator.targeting.target`` and ``orchestrator.studies.sensitivity.sensitivity``. A thin layer over what
the engine computes, and the layer the CLI stands on: ``spacecosim run`` runs through ``runs.execute`` (as
``run`` does) and ``spacecosim sweep`` through ``sweeps.run_plan`` (as ``sweep`` does) (docs/api.md, "The CLI
on the API"). Each name is imported on first use (PEP 562 ``__getattr__``), so that ``spacecosim run``
importing ``orchestrator.api.runs`` does not import the log reader, the studies or pandas.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..studies.sensitivity import sensitivity
    from ..targeting import target
    from .runs import Run, run
    from .signals import Log, SignalArrays, open_log
    from .sweeps import sweep

__all__ = ["Log", "Run", "SignalArrays", "open_log", "run", "sensitivity", "sweep", "target"]
_WHERE = {"Log": ".signals", "SignalArrays": ".signals", "open_log": ".signals", "Run": ".runs", "run": ".runs",
          "sweep": ".sweeps", "sensitivity": "orchestrator.studies.sensitivity", "target": "orchestrator.targeting"}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(import_module(_WHERE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'orchestrator.api' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
