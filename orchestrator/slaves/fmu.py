"""The FMU slave: one FMI 2.0 co-simulation instance loaded in this process, and the single place where its
FMI calls are made and their status checked.

``FmuSlave`` wraps an fmpy ``FMU2Slave``. Set-up calls go through fmpy; the calls of the stepping loop
(``fmi2DoStep``, ``fmi2Get*``/``fmi2Set*``) go straight to the C functions fmpy has loaded, with value
reference and value arrays allocated once (``Port``), so that a step allocates nothing and looks nothing up by
name. Every non-OK status becomes an ``FmuError`` naming the FMU, the call, the simulated time and the tail of
the FMU's own log, which is captured per instance through the FMI logger callback. ``fmi2Discard`` from
``fmi2DoStep`` with ``fmi2Terminated`` set is the FMU ending the run by itself: ``do_step`` returns False.
"""

from __future__ import annotations

import ctypes
import shutil
import struct
import tempfile
from collections import deque
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path

from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
    fmi2Terminated,
    fmi2True,
)
from fmpy.logging import addLoggerProxy

from .. import internals
from ..archives import ArchiveError
from ..archives import extract as extract_archive
from ..errors import FmuError
from ..model import FmuInstance, Value, Variable
from .base import FMI2_C_TYPES, KINDS, Port, Slave, ports_by_kind

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
LOG_TAIL_LINES = 20
# The calls of the stepping loop go to the FMU's C functions through prototypes taking plain addresses, with the
# instance and a port's arrays bound once (``functools.partial``): 0.35–0.45 µs a call less than fmpy's ctypes
# functions, whose argument types convert and check every argument on every call (docs/benchmarks.md).
# fmi2Status fmi2Get<T>/fmi2Set<T>(fmi2Component, const fmi2ValueReference[], size_t, <T>[])
_VALUES = (ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)
# fmi2Status fmi2DoStep(fmi2Component, fmi2Real currentCommunicationPoint, fmi2Real stepSize, fmi2Boolean)
_DO_STEP = (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
_VALUES_CALL, _DO_STEP_CALL = ctypes.CFUNCTYPE(*_VALUES), ctypes.CFUNCTYPE(*_DO_STEP)
# A pythonfmu FMU's calls run Python code, which takes the GIL: they are made holding it (PYFUNCTYPE) rather than
# releasing it for the FMU to take it back at once (0.1–0.15 µs a call); a native FMU's calls release it, so that
# threads of its own calling back into Python never wait for the master's.
_VALUES_CALL_GIL, _DO_STEP_CALL_GIL = ctypes.PYFUNCTYPE(*_VALUES), ctypes.PYFUNCTYPE(*_DO_STEP)


def _address_call(function, prototype):
    """The C function behind one of fmpy's ctypes functions, called through ``prototype``."""
    return prototype(ctypes.cast(function, ctypes.c_void_p).value)


def runs_python(model) -> bool:
    """The FMU was made by pythonfmu or pythonfmu3: its functions run Python code in the host's interpreter."""
    return model.generation_tool.startswith("PythonFMU")


# fmpy's native logger proxy (which formats the variadic C message) keeps *one* Python logger per process, so
# there is one callback structure for all instances, dispatching each message by instance name to its slave.
_LOG_SINKS: dict[str, deque] = {}
_CALLBACKS: fmi2CallbackFunctions | None = None


def _log_message(component, instance_name, status, category, message):  # noqa: ARG001 (FMI signature)
    sink = _LOG_SINKS.get((instance_name or b"").decode("utf-8", "replace"))
    if sink is not None:
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        sink.append(f"[{label}] {(message or b'').decode('utf-8', 'replace')}")


def _shared_callbacks() -> fmi2CallbackFunctions:
    global _CALLBACKS
    if _CALLBACKS is None:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_log_message)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        _CALLBACKS = callbacks
    return _CALLBACKS


class FmiStatusMapping:
    """The one mapping of FMI statuses and fmpy's set-up exceptions to ``FmuError`` (shared by the FMI 2.0 and
    FMI 3.0 slaves): needs ``name``, ``time_s``, ``log`` and the lifecycle phase ``_state``."""

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            self._fail(call, status, self.time_s)

    def _fail(self, call: str, status: int, time_s: float) -> None:
        if status >= 4:
            self._state = "fatal"  # the FMU's computations are corrupted: only free it
        elif self._state == "stepping":
            self._state = "failed"
        label = STATUS[status] if 0 <= status < len(STATUS) else f"illegal status {status}"
        raise FmuError(self.name, call, time_s, label, list(self.log))

    def _guarded(self, call: str, action) -> None:
        """Run an fmpy set-up call, mapping its exceptions to ``FmuError``."""
        try:
            action()
        except FmuError:
            raise
        except Exception as exc:
            status = getattr(exc, "status", 3)
            if status >= 4:
                self._state = "fatal"
            label = STATUS[status] if isinstance(status, int) and 0 <= status < len(STATUS) else "Error"
            error = FmuError(self.name, call, self.time_s, label, list(self.log))
            raise error from exc


class FmiPorts:
    """Ports bound to an FMU instance's own FMI functions (shared by the FMI 2.0 and FMI 3.0 slaves): needs
    ``variables``, ``c_types`` (the C types of the FMI version) and ``bind``."""

    c_types: Mapping[str, type]

    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, Port]:  # noqa: ARG002
        """Ports (one per FMI type) for the named variables, bound to this instance's FMI functions."""
        ports = ports_by_kind(self.variables, names, self.c_types)
        for port in ports.values():
            self.bind(port)
        return ports

    def bind(self, port: Port) -> None:
        """Bind a port of this FMU's variables (of ``c_types``) to its FMI functions; its arrays may live
        anywhere, e.g. in memory shared with another process (the worker of an isolated FMU)."""
        raise NotImplementedError


class FmuSlave(FmiPorts, FmiStatusMapping, Slave):
    """One instance of an FMI 2.0 co-simulation FMU in this process (the lifecycle of ``Slave``).

    ``close`` is safe to call in any state, more than once, and after a Fatal error (it then only frees).
    """

    c_types = FMI2_C_TYPES

    def __init__(self, instance: FmuInstance, unzip_root: Path | None = None, log: deque[str] | None = None):
        """``log`` receives the FMU's log lines (default: a deque of the last ``LOG_TAIL_LINES``)."""
        self.name = instance.name
        self.step_multiple = instance.step_multiple
        self.instance = instance
        self.variables: Mapping[str, Variable] = instance.model.variables
        self.can_save_state = instance.model.can_get_and_set_state
        self.can_serialize_state = instance.model.can_get_and_set_state and instance.model.can_serialize_state
        self.log: deque[str] = deque(maxlen=LOG_TAIL_LINES) if log is None else log
        self.time_s = 0.0
        self._unzip_dir = unpack(instance, unzip_root, "fmi2Instantiate")
        self._fmu: FMU2Slave | None = None
        self._callbacks = _shared_callbacks()
        _LOG_SINKS[self.name] = self.log
        self._state = "loaded"

    @property
    def ended(self) -> bool:
        """True once the FMU has ended the run by itself (Discard with Terminated)."""
        return self._state == "ended"

    # ---------------------------------------------------------------- lifecycle (not in the stepping loop)
    def instantiate(self) -> None:
        internals.note_fmu_loaded()
        model = self.instance.model
        self._fmu = FMU2Slave(guid=model.guid, unzipDirectory=str(self._unzip_dir),
                              modelIdentifier=model.model_identifier, instanceName=self.name)
        self._guarded("fmi2Instantiate", lambda: self._fmu.instantiate(callbacks=self._callbacks, loggingOn=True))
        functions = internals.fmpy_functions(self._fmu)  # fmpy's ctypes functions, called directly in the loop
        self._component = self._fmu.component
        # the loop's calls get the instance as a ctypes object, which ctypes passes as it is (no conversion)
        handle = ctypes.c_void_p(self._component)
        values, step = (_VALUES_CALL_GIL, _DO_STEP_CALL_GIL) if runs_python(model) else (_VALUES_CALL, _DO_STEP_CALL)
        self._do_step = partial(_address_call(functions["fmi2DoStep"], step), handle)
        self._getters = {kind: _address_call(functions[f"fmi2Get{kind}"], values) for kind in KINDS}
        self._setters = {kind: _address_call(functions[f"fmi2Set{kind}"], values) for kind in KINDS}
        self._handle = handle
        self._get_boolean_status = functions["fmi2GetBooleanStatus"]
        self._state = "instantiated"

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Set up the experiment, apply start values, run initialization mode."""
        self.time_s = start_s
        self._guarded("fmi2SetupExperiment", lambda: self._fmu.setupExperiment(startTime=start_s, stopTime=stop_s))
        self._guarded("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)
        self.set_values(parameters, "start values")
        self._guarded("fmi2ExitInitializationMode", self._fmu.exitInitializationMode)
        self._state = "stepping"

    def bind(self, port: Port) -> None:
        port.bind(self._handle, self._getters[port.fmi_type], self._setters[port.fmi_type])

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:  # noqa: ARG002
        """Set variables by name (set-up and scheduled events only: resolves names)."""
        for kind, port in self.port(list(values)).items():
            for i, name in enumerate(port.names):
                value = values[name]
                port.values[i] = value.encode("utf-8") if kind == "String" else value
            self._check(port.write(), f"fmi2Set{kind} ({', '.join(port.names)})")

    # ---------------------------------------------------------------- state (rollback, checkpoints)
    def save_state(self, into: _SavedState | None = None) -> _SavedState:
        """fmi2GetFMUstate (into the FMU's earlier state object when ``into`` is given), with the slave's time."""
        if not self.can_save_state:
            raise self._no_state("fmi2GetFMUstate")
        saved = into if into is not None else _SavedState(fmi2FMUstate())
        self._guarded("fmi2GetFMUstate", lambda: self._fmu.fmi2GetFMUstate(self._component, ctypes.byref(saved.fmu)))
        saved.time_s, saved.phase = self.time_s, self._state
        return saved

    def restore_state(self, state: _SavedState) -> None:
        self._guarded("fmi2SetFMUstate", lambda: self._fmu.fmi2SetFMUstate(self._component, state.fmu))
        self.time_s, self._state = state.time_s, state.phase

    def release_state(self, state: _SavedState) -> None:
        if state.fmu and self._state not in ("freed", "fatal"):
            self._guarded("fmi2FreeFMUstate", lambda: self._fmu.fmi2FreeFMUstate(self._component,
                                                                                  ctypes.byref(state.fmu)))

    def serialize_state(self, state: _SavedState) -> bytes:
        if not self.can_serialize_state:
            raise self._no_state("fmi2SerializeFMUstate")
        data: list[bytes] = []
        self._guarded("fmi2SerializeFMUstate", lambda: data.append(self._fmu.serializeFMUstate(state.fmu)))
        return struct.pack("<d", state.time_s) + data[0]

    def deserialize_state(self, data: bytes) -> _SavedState:
        (time_s,) = struct.unpack_from("<d", data)
        saved = _SavedState(fmi2FMUstate(), time_s, "stepping")
        self._guarded("fmi2DeSerializeFMUstate",
                      lambda: self._fmu.deSerializeFMUstate(data[8:], saved.fmu))
        return saved

    def terminate(self) -> None:
        """fmi2Terminate, when the instance is stepping or has ended the run by itself."""
        if self._state in ("stepping", "ended"):
            self._state = "terminated"
            self._guarded("fmi2Terminate", self._fmu.terminate)

    def close(self) -> None:
        """Free the instance and its unzipped files, whatever state it is in."""
        try:
            if self._fmu is not None and self._state not in ("freed", "fatal"):
                self._state = "freed"
                # Not after Fatal: FMI 2.0 allows no further call to any instance then, and freeing a pythonfmu
                # instance whose model raised corrupts this interpreter (a crash at the next garbage collection).
                # fmi2FreeInstance only: fmpy's freeInstance() also unloads the shared library, and a pythonfmu FMU
                # leaves Python objects in this interpreter that point into it. The library stays mapped until
                # the process ends.
                component = getattr(self._fmu, "component", None)
                if component is not None:
                    self._fmu.fmi2FreeInstance(component)
        finally:
            if _LOG_SINKS.get(self.name) is self.log:
                del _LOG_SINKS[self.name]
            shutil.rmtree(self._unzip_dir, ignore_errors=True)

    # ---------------------------------------------------------------- the stepping loop
    def do_step(self, time_s: float, step_s: float) -> bool:
        status = self._do_step(time_s, step_s, fmi2True)
        if status > 1:
            if status == 2 and self._terminated():
                self._state = "ended"
                return False
            self._fail("fmi2DoStep", status, time_s)
        self.time_s = time_s + step_s
        return True

    def get(self, port: Port) -> None:
        status = port.read()
        if status > 1:
            self._fail(f"fmi2Get{port.kind}", status, self.time_s)
        if port.kind == "String":  # the FMU's buffers live only until its next call: keep our own copies
            port.values[:] = port.values[:]

    def set(self, port: Port) -> None:
        status = port.write()
        if status > 1:
            self._fail(f"fmi2Set{port.kind}", status, self.time_s)

    def port_call(self, port: Port, writing: bool):
        """The port's fmi2Set/fmi2Get C call itself (its status to ``port_failed``); ``get`` for a String port
        (its values are copied after the call)."""
        if writing:
            return port.write
        return port.read if port.kind != "String" else partial(self.get, port)

    def port_failed(self, port: Port, status: int, writing: bool) -> None:
        self._fail(f"fmi2{'Set' if writing else 'Get'}{port.kind}", status, self.time_s)

    # ---------------------------------------------------------------- status mapping
    def _terminated(self) -> bool:
        flag = ctypes.c_int(0)
        status = self._get_boolean_status(self._component, fmi2Terminated, ctypes.byref(flag))
        return status <= 1 and bool(flag.value)


class _SavedState:
    """An FMU state (fmi2FMUstate) with the slave's own time and lifecycle phase at that point."""

    __slots__ = ("fmu", "time_s", "phase")

    def __init__(self, fmu: fmi2FMUstate, time_s: float = 0.0, phase: str = "stepping"):
        self.fmu, self.time_s, self.phase = fmu, time_s, phase


def unpack(instance: FmuInstance, root: Path | None, call: str) -> Path:
    """The FMU's files, extracted into a fresh folder under ``root`` (the system's temporary folder when None),
    every member checked (orchestrator/archives.py); a damaged or unsafe archive, or a folder that cannot be
    written, is an ``FmuError`` of ``call`` naming the FMU (nothing extracted is left)."""
    folder = None
    try:
        if root is not None:
            root.mkdir(parents=True, exist_ok=True)
        folder = Path(tempfile.mkdtemp(prefix=f"{instance.name}-", dir=root))
        return extract_archive(instance.model.path, folder)
    except (ArchiveError, OSError) as exc:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        text = str(exc) if isinstance(exc, ArchiveError) else f"cannot extract its files: {exc.strerror or exc}"
        raise FmuError(instance.name, call, 0.0, "Error", [f"[spacecosim] {text}"]) from None
