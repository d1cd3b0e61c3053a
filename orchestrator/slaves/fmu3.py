"""The FMI 3.0 FMU slave: one FMI 3.0 co-simulation instance loaded in this process, and the single place where
its FMI calls are made and their status checked.

The design of ``FmuSlave`` (orchestrator/slaves/fmu.py) for FMI 3.0 (FMI 3.0 §4): ``Fmu3Slave`` wraps an fmpy
``FMU3Slave``; set-up calls go through fmpy, the calls of the stepping loop (``fmi3DoStep``,
``fmi3Get<T>``/``fmi3Set<T>`` for the FMI 3.0 types, ``Port`` arrays in their C types) go straight to the C
functions through prototypes taking plain addresses, with the instance and the arrays bound once. Every status
above Warning becomes an ``FmuError`` naming the FMU, the call, the simulated time and the tail of the FMU's
log, captured per instance through its ``fmi3LogMessageCallback`` (FMI 3.0 messages arrive formatted).

The instance is created without event mode and without early return (``eventModeUsed`` and
``earlyReturnAllowed`` false): it handles its events inside ``fmi3DoStep``, which then only says so
(``eventHandlingNeeded``, nothing to do for the master), and must complete every step. ``terminateSimulation``
is the FMU ending the run by itself: ``do_step`` returns False. An early return although not allowed is an
error (the master's time grid needs whole steps).
"""

from __future__ import annotations

import ctypes
import shutil
import struct
from collections import deque
from collections.abc import Mapping
from functools import partial
from pathlib import Path

from fmpy.fmi3 import FMU3Slave, fmi3FMUState

from .. import internals
from ..model import FmuInstance, Value, Variable
from .base import FMI3_C_TYPES, Port, Slave
from .fmu import LOG_TAIL_LINES, STATUS, FmiPorts, FmiStatusMapping, _address_call, _SavedState, runs_python, unpack

# fmi3Status fmi3Get<T>/fmi3Set<T>(fmi3Instance, const fmi3ValueReference[], size_t nValueReferences,
#                                  <T> values[], size_t nValues)
_VALUES = (ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t)
# fmi3Status fmi3DoStep(fmi3Instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
#                       fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* eventHandlingNeeded,
#                       fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime)
_DO_STEP = (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool, ctypes.c_void_p,
            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
_VALUES_CALL, _DO_STEP_CALL = ctypes.CFUNCTYPE(*_VALUES), ctypes.CFUNCTYPE(*_DO_STEP)
_VALUES_CALL_GIL, _DO_STEP_CALL_GIL = ctypes.PYFUNCTYPE(*_VALUES), ctypes.PYFUNCTYPE(*_DO_STEP)  # as fmu.py's


class Fmu3Slave(FmiPorts, FmiStatusMapping, Slave):
    """One instance of an FMI 3.0 co-simulation FMU in this process (the lifecycle of ``Slave``).

    ``close`` is safe to call in any state, more than once, and after a Fatal error (it then only frees).
    """

    c_types = FMI3_C_TYPES

    def __init__(self, instance: FmuInstance, unzip_root: Path | None = None, log: deque[str] | None = None):
        self.name = instance.name
        self.step_multiple = instance.step_multiple
        self.instance = instance
        self.variables: Mapping[str, Variable] = instance.model.variables
        self.can_save_state = instance.model.can_get_and_set_state
        self.can_serialize_state = instance.model.can_get_and_set_state and instance.model.can_serialize_state
        self.log: deque[str] = log if log is not None else deque(maxlen=LOG_TAIL_LINES)
        self.time_s = 0.0
        self._unzip_dir = unpack(instance, unzip_root, "fmi3InstantiateCoSimulation")
        self._fmu: FMU3Slave | None = None
        # fmi3DoStep's outputs, written by the FMU at every step
        self._event_needed, self._terminate, self._early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        self._last_time = ctypes.c_double()
        self._state = "loaded"

    @property
    def ended(self) -> bool:
        """True once the FMU has ended the run by itself (terminateSimulation)."""
        return self._state == "ended"

    def _log_message(self, environment, status, category, message) -> None:  # noqa: ARG002 (FMI signature)
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        self.log.append(f"[{label}] {(message or b'').decode('utf-8', 'replace')}")

    # ---------------------------------------------------------------- lifecycle (not in the stepping loop)
    def instantiate(self) -> None:
        internals.note_fmu_loaded()
        model = self.instance.model
        self._fmu = FMU3Slave(guid=model.guid, unzipDirectory=str(self._unzip_dir),
                              modelIdentifier=model.model_identifier, instanceName=self.name)
        self._guarded("fmi3InstantiateCoSimulation",
                      lambda: self._fmu.instantiate(loggingOn=True, logMessage=self._log_message))
        functions = internals.fmpy_functions(self._fmu)  # fmpy's ctypes functions, called directly in the loop
        # the arguments of the loop's calls as ctypes objects, which ctypes passes as they are (about 0.3 µs a
        # call less than converting Python ints anew)
        self._instance = ctypes.c_void_p(self._fmu.component)
        values, step = (_VALUES_CALL_GIL, _DO_STEP_CALL_GIL) if runs_python(model) else (_VALUES_CALL, _DO_STEP_CALL)
        self._do_step = partial(_address_call(functions["fmi3DoStep"], step), self._instance)
        self._step_outputs = (ctypes.c_bool(True), *(ctypes.c_void_p(ctypes.addressof(flag)) for flag in (
            self._event_needed, self._terminate, self._early, self._last_time)))
        self._getters = {t: _address_call(functions[f"fmi3Get{t}"], values) for t in FMI3_C_TYPES}
        self._setters = {t: _address_call(functions[f"fmi3Set{t}"], values) for t in FMI3_C_TYPES}
        self._state = "instantiated"

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Enter initialization mode with the experiment's times, apply start values, exit into step mode."""
        self.time_s = start_s
        self._guarded("fmi3EnterInitializationMode",
                      lambda: self._fmu.enterInitializationMode(startTime=start_s, stopTime=stop_s))
        self.set_values(parameters, "start values")
        self._guarded("fmi3ExitInitializationMode", self._fmu.exitInitializationMode)
        self._state = "stepping"

    def bind(self, port: Port) -> None:
        port.bind(self._instance, self._getters[port.fmi_type], self._setters[port.fmi_type],
                  ctypes.c_size_t(port.count))

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:  # noqa: ARG002
        """Set variables by name (set-up and scheduled events only: resolves names)."""
        for fmi_type, port in self.port(list(values)).items():
            for i, name in enumerate(port.names):
                value = values[name]
                port.values[i] = value.encode("utf-8") if fmi_type == "String" else value
            self._check(port.write(), f"fmi3Set{fmi_type} ({', '.join(port.names)})")

    # ---------------------------------------------------------------- state (rollback, checkpoints)
    def save_state(self, into: _SavedState | None = None) -> _SavedState:
        """fmi3GetFMUState (into the FMU's earlier state object when ``into`` is given), with the slave's time."""
        if not self.can_save_state:
            raise self._no_state("fmi3GetFMUState")
        saved = into if into is not None else _SavedState(fmi3FMUState())
        self._guarded("fmi3GetFMUState", lambda: self._fmu.fmi3GetFMUState(self._instance, ctypes.byref(saved.fmu)))
        saved.time_s, saved.phase = self.time_s, self._state
        return saved

    def restore_state(self, state: _SavedState) -> None:
        self._guarded("fmi3SetFMUState", lambda: self._fmu.fmi3SetFMUState(self._instance, state.fmu))
        self.time_s, self._state = state.time_s, state.phase

    def release_state(self, state: _SavedState) -> None:
        if state.fmu and self._state not in ("freed", "fatal"):
            self._guarded("fmi3FreeFMUState",
                          lambda: self._fmu.fmi3FreeFMUState(self._instance, ctypes.byref(state.fmu)))

    def serialize_state(self, state: _SavedState) -> bytes:
        if not self.can_serialize_state:
            raise self._no_state("fmi3SerializeFMUState")
        data: list[bytes] = []
        self._guarded("fmi3SerializeFMUState", lambda: data.append(self._fmu.serializeFMUState(state.fmu)))
        return struct.pack("<d", state.time_s) + data[0]

    def deserialize_state(self, data: bytes) -> _SavedState:
        (time_s,) = struct.unpack_from("<d", data)
        saved = _SavedState(fmi3FMUState(), time_s, "stepping")
        buffer = ctypes.create_string_buffer(data[8:], len(data) - 8)
        # not fmpy's deserializeFMUState: it also asks for the number of continuous states, a Model Exchange call
        self._guarded("fmi3DeserializeFMUState", lambda: self._fmu.fmi3DeserializeFMUState(
            self._instance, ctypes.cast(buffer, ctypes.POINTER(ctypes.c_uint8)), len(buffer),
            ctypes.byref(saved.fmu)))
        return saved

    def terminate(self) -> None:
        """fmi3Terminate, when the instance is stepping or has ended the run by itself."""
        if self._state in ("stepping", "ended"):
            self._state = "terminated"
            self._guarded("fmi3Terminate", self._fmu.terminate)

    def close(self) -> None:
        """Free the instance and its unzipped files, whatever state it is in."""
        try:
            if self._fmu is not None and self._state not in ("freed", "fatal"):
                self._state = "freed"
                # fmi3FreeInstance only, not after Fatal, and the library stays loaded: as FmuSlave.close says
                component = getattr(self._fmu, "component", None)
                if component is not None:
                    self._fmu.fmi3FreeInstance(component)
        finally:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)

    # ---------------------------------------------------------------- the stepping loop
    def do_step(self, time_s: float, step_s: float) -> bool:
        status = self._do_step(time_s, step_s, *self._step_outputs)  # noSetFMUStatePriorToCurrentPoint = true
        if self._terminate.value and status <= 2:  # OK, Warning or Discard with terminateSimulation
            self._state = "ended"
            return False
        if status > 1:
            self._fail("fmi3DoStep", status, time_s)
        if self._early.value:
            self.log.append(f"[Error] fmi3DoStep returned early at t = {self._last_time.value!r} s although "
                            "earlyReturnAllowed is false")
            self._fail("fmi3DoStep", 3, time_s)
        self.time_s = time_s + step_s
        return True

    def get(self, port: Port) -> None:
        status = port.read()
        if status > 1:
            self._fail(f"fmi3Get{port.fmi_type}", status, self.time_s)
        if port.kind == "String":  # the FMU's buffers live only until its next call: keep our own copies
            port.values[:] = port.values[:]

    def set(self, port: Port) -> None:
        status = port.write()
        if status > 1:
            self._fail(f"fmi3Set{port.fmi_type}", status, self.time_s)

    def port_call(self, port: Port, writing: bool):
        """The port's fmi3Set/fmi3Get C call itself (its status to ``port_failed``); ``get`` for a String port
        (its values are copied after the call)."""
        if writing:
            return port.write
        return port.read if port.kind != "String" else partial(self.get, port)

    def port_failed(self, port: Port, status: int, writing: bool) -> None:
        self._fail(f"fmi3{'Set' if writing else 'Get'}{port.fmi_type}", status, self.time_s)

    # ---------------------------------------------------------------- status mapping
