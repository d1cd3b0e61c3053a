"""The Python API of spacecosim, for scripts and notebooks (docs/api.md); ``from orchestrator import run, …``.

``runs`` (``run`` → ``Run``), ``signals`` (``open_log`` → ``Log``: DataFrames and arrays of recorded signals),
``sweeps`` (``sweep`` → DataFrame), ``plots`` (``Run.plot``); ``target`` and ``sensitivity`` are
``orchestrator.targeting.target`` and ``orchestrator.studies.sensitivity.sensitivity``. A thin layer over what
the commands use: nothing here computes what the engine computes.
"""

from __future__ import annotations

from ..studies.sensitivity import sensitivity
from ..targeting import target
from .runs import Run, run
from .signals import Log, SignalArrays, open_log
from .sweeps import sweep

__all__ = ["Log", "Run", "SignalArrays", "open_log", "run", "sensitivity", "sweep", "target"]
