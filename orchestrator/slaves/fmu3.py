"""The FMI 3.0 version of the in-process FMU slave (FMI 3.0 §4): what is code rather than data.

Everything FMI 2.0 and 3.0 share — set-up, start values and events, ports, states, the end, the status choke
point — is ``FmiSlave``'s (orchestrator/slaves/fmu.py), driven by the FMI 3.0 table (``FMI3``: fmi.py). What is
FMI 3.0's own: fmpy's ``FMU3Slave`` with a per-instance ``fmi3LogMessageCallback`` (FMI 3.0 messages arrive
formatted), the experiment's times given to ``fmi3EnterInitializationMode``, and ``fmi3DoStep``'s flags.

The instance is created without event mode and without early return (``eventModeUsed`` and
``earlyReturnAllowed`` false): it handles its events inside ``fmi3DoStep``, which then only says so
(``eventHandlingNeeded``, nothing to do for the master), and must complete every step. ``terminateSimulation``
is the FMU ending the run by itself: ``do_step`` returns False. An early return although not allowed is an
error (the master's time grid needs whole steps).
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from functools import partial

from fmpy.fmi3 import FMU3Slave

from .fmi import FMI3
from .fmu import FmiSlave, _address_call


class Fmu3Slave(FmiSlave):
    """One instance of an FMI 3.0 co-simulation FMU in this process (fmpy's ``FMU3Slave``)."""

    fmi = FMI3

    def _log_message(self, environment, status, category, message) -> None:  # noqa: ARG002 (FMI signature)
        label = FMI3.statuses[status] if 0 <= status < len(FMI3.statuses) else str(status)
        self.log.append(f"[{label}] {(message or b'').decode('utf-8', 'replace')}")

    def _load(self, model) -> FMU3Slave:
        fmu = FMU3Slave(guid=model.guid, unzipDirectory=str(self._unzip_dir),
                        modelIdentifier=model.model_identifier, instanceName=self.name)
        self._fmu = fmu
        self._guarded("instantiate", lambda: fmu.instantiate(loggingOn=True, logMessage=self._log_message))
        return fmu

    def _enter_initialization(self, start_s: float, stop_s: float | None) -> None:
        self._guarded("enter_initialization",
                      lambda: self._fmu.enterInitializationMode(startTime=start_s, stopTime=stop_s))

    def _bind_step(self, functions: Mapping[str, object], prototype: type) -> None:
        self._do_step = partial(_address_call(functions[self.fmi.calls["step"]], prototype), self._handle)
        # fmi3DoStep's outputs, written by the FMU at every step
        self._event_needed, self._terminate, self._early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        self._last_time = ctypes.c_double()
        self._step_outputs = (ctypes.c_bool(True), *(ctypes.c_void_p(ctypes.addressof(flag)) for flag in (
            self._event_needed, self._terminate, self._early, self._last_time)))

    def do_step(self, time_s: float, step_s: float) -> bool:
        status = self._do_step(time_s, step_s, *self._step_outputs)  # noSetFMUStatePriorToCurrentPoint = true
        if self._terminate.value and status <= 2:  # OK, Warning or Discard with terminateSimulation
            self._state = "ended"
            return False
        if status > 1:  # ERROR_ABOVE, as a constant (the stepping loop)
            self._fail(self.fmi.calls["step"], status, time_s)
        if self._early.value:
            self.log.append(f"[Error] fmi3DoStep returned early at t = {self._last_time.value!r} s although "
                            "earlyReturnAllowed is false")
            self._fail(self.fmi.calls["step"], 3, time_s)
        self.time_s = time_s + step_s
        return True
