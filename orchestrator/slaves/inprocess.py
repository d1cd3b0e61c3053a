"""The in-process slave of an FMU by its FMI version: what the master hosts in its own process and what a worker
process hosts for an isolated FMU (orchestrator/slaves/worker.py), so that both host it with the same class."""

from __future__ import annotations

from ..model import FmuInstance, FmuModel
from .base import Slave
from .fmu import FmiSlave, FmuSlave
from .fmu3 import Fmu3Slave


def fmu_slave_class(model: FmuModel) -> type[FmiSlave]:
    """The in-process slave class of an FMU: ``Fmu3Slave`` for FMI 3.0, ``FmuSlave`` for FMI 2.0 (the
    constructors take the same arguments)."""
    return Fmu3Slave if model.is_fmi3 else FmuSlave


def in_process_slave(instance: FmuInstance) -> Slave:
    """The slave hosting ``instance`` in this process (FMI 2.0 or 3.0)."""
    return fmu_slave_class(instance.model)(instance)
