"""Slaves: the simulator instances the master steps (libcosim's *slave*).

``Slave`` (``base``) is the interface and its lifecycle contract; ``FmiSlave`` (``fmu``) hosts an FMI
co-simulation FMU in this process through fmpy, whichever its version, driven by that version's table (``fmi``:
call names, C types, status codes, shared with the channel to a worker); its classes ``FmuSlave`` (FMI 2.0,
``fmu``) and ``Fmu3Slave`` (FMI 3.0, ``fmu3``) add what is code (``inprocess.fmu_slave_class`` chooses by the
model description's FMI version); ``IsolatedSlave`` (``isolated``) hosts either in a worker process of its own
(``worker``, over the channel of ``transport``: ``channel`` is the master's end of it, ``supervision`` the
worker process); ``MockSlave`` (``mock``) is a pure-Python model whose outputs are functions of its inputs and
time, for testing algorithms and observers without building an FMU. ``make_slave`` hosts an FMU as
``orchestrator.hosting`` decides.
"""

from collections.abc import Callable

from ..hosting import Hosting, plan_hosting
from ..model import FmuInstance, Simulation
from .base import Port, Slave, port_values, ports_by_fmi_type
from .fmu import FmiSlave, FmuSlave
from .fmu3 import Fmu3Slave
from .inprocess import fmu_slave_class, in_process_slave
from .isolated import IsolatedSlave
from .mock import MockSlave, MockVariable


def make_slave(instance: FmuInstance, simulation: Simulation, should_stop: Callable[[], bool] | None = None,
               hosting: Hosting | None = None) -> Slave:
    """The slave hosting ``instance`` as ``hosting`` says (default: the plan of ``instance`` alone,
    ``orchestrator.hosting.plan_hosting``; a run passes the plan of its whole scenario): in a worker process, with
    its ``python`` and ``step_timeout``, or in this one. ``should_stop`` is polled while waiting for a worker (the
    master's Ctrl-C/SIGTERM flag): when it turns true the wait raises ``KeyboardInterrupt``. The same for FMI 2.0
    and FMI 3.0 FMUs (a worker hosts either with the slave this process would: ``fmu_slave_class``)."""
    if hosting is None:
        hosting = plan_hosting(simulation, {instance.name: instance})[instance.name]
    if not hosting.in_worker:
        return in_process_slave(instance)
    return IsolatedSlave(instance, python=hosting.python, step_timeout_s=hosting.step_timeout_s,
                         should_stop=should_stop)


__all__ = ["FmiSlave", "Fmu3Slave", "FmuSlave", "IsolatedSlave", "MockSlave", "MockVariable", "Port", "Slave",
           "fmu_slave_class", "in_process_slave", "make_slave", "port_values", "ports_by_fmi_type"]
