"""spacecosim's co-simulation master; its Python API (docs/api.md) at the top, imported on first use::

    from orchestrator import run, sweep, open_log, target, sensitivity

``import orchestrator`` itself stays cheap (the worker and case processes import it): each name is imported
from ``orchestrator.api`` when it is first looked up (PEP 562 module ``__getattr__``). ``orchestrator.sweep``
is both the API's function and the sweep engine's subpackage: importing the subpackage does not rebind the
name (``_Package.__setattr__``), so ``orchestrator.sweep`` is always the function, and the subpackage is
``sys.modules["orchestrator.sweep"]`` (``from orchestrator.sweep.engine import …`` works as before).
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

__all__ = ["Log", "Run", "SignalArrays", "open_log", "run", "sensitivity", "sweep", "target"]

if TYPE_CHECKING:
    from .api import Log, Run, SignalArrays, open_log, run, sensitivity, sweep, target


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])


class _Package(types.ModuleType):
    """The ``orchestrator`` module: the import system binding a subpackage of an API name (``sweep``) on it is
    ignored, so that the API name keeps its API value."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in __all__ and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
