"""The FMU slave: one FMI 2.0 or 3.0 co-simulation instance loaded in this process, and the single place where
FMI calls are made and their status checked.

``FmiSlave`` does all the work both versions share, driven by its version's table (``fmi``:
orchestrator/slaves/fmi.py: call names, C types, status codes): set-up through fmpy, start values and events,
ports, the FMU's states, the end. The calls of the stepping loop (``fmiXDoStep``, ``fmiXGet<T>``/``fmiXSet<T>``)
go straight to the C functions fmpy has loaded, with value reference and value arrays allocated once (``Port``),
so that a step allocates nothing and looks nothing up by name. Every status above Warning, and every exception
of an fmpy call, goes through one choke point (``_fail``) that builds the ``FmuError`` naming the FMU, the call,
the simulated time and the tail of the FMU's own log (the algorithms test a port call's status inline, for
speed, and hand an error to the same place: ``port_failed``).

What is code rather than data is in one small class per version: ``FmuSlave`` (FMI 2.0: fmpy's ``FMU2Slave``,
the process-wide logger callback, ``fmi2SetupExperiment``, and ``fmi2Discard`` from ``fmi2DoStep`` with
``fmi2Terminated`` set as the FMU ending the run) and ``Fmu3Slave`` (fmu3.py).
"""

from __future__ import annotations

import ctypes
import os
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
    fmi2Terminated,
    fmi2True,
)
from fmpy.logging import addLoggerProxy

from .. import internals
from ..archives import ArchiveError, file_identity
from ..archives import extract as extract_archive
from ..errors import FmuError
from ..model import FmuInstance, Value, Variable
from .base import Port, Slave, ports_by_fmi_type
from .fmi import ERROR_ABOVE, FMI2, FmiVersion, values_call

LOG_TAIL_LINES = 20
# The calls of the stepping loop go to the FMU's C functions through prototypes taking plain addresses, with the
# instance and a port's arrays bound once (``functools.partial``): 0.35–0.45 µs a call less than fmpy's ctypes
# functions, whose argument types convert and check every argument on every call (docs/benchmarks.md).
# The argument types of the loop's calls are the version's (fmi.py); a pythonfmu FMU's calls run Python code,
# which takes the GIL: they are made holding it (PYFUNCTYPE) rather than releasing it for the FMU to take it back
# at once (0.1–0.15 µs a call); a native FMU's calls release it, so that threads of its own calling back into
# Python never wait for the master's.


def loop_prototypes(fmi: FmiVersion, python: bool) -> tuple[type, type]:
    """The ctypes prototypes of the get/set calls and of the step of a version's FMU (``python``: holding the
    GIL, for a pythonfmu FMU)."""
    kind = ctypes.PYFUNCTYPE if python else ctypes.CFUNCTYPE
    return kind(*fmi.values_args), kind(*fmi.do_step_args)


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
        label = FMI2.statuses[status] if 0 <= status < len(FMI2.statuses) else str(status)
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


class FmiSlave(Slave):
    """One instance of an FMI co-simulation FMU in this process, of the version ``fmi`` (the lifecycle of
    ``Slave``): everything both versions share. A version's class adds ``_load`` (create and instantiate the
    fmpy object), ``_enter_initialization``, ``_bind_step`` and ``do_step``.

    ``close`` is safe to call in any state, more than once, and after a Fatal error (it then only frees).
    """

    fmi: FmiVersion

    def __init__(self, instance: FmuInstance, unzip_root: Path | None = None, log: deque[str] | None = None):
        """``log`` receives the FMU's log lines (default: a deque of the last ``LOG_TAIL_LINES``)."""
        self.name = instance.name
        self.step_multiple = instance.step_multiple
        self.instance = instance
        self.variables: Mapping[str, Variable] = instance.model.variables
        self.can_save_state = instance.model.can_get_and_set_state
        self.can_serialize_state = instance.model.can_get_and_set_state and instance.model.can_serialize_state
        self.c_types = self.fmi.c_types
        self.log: deque[str] = deque(maxlen=LOG_TAIL_LINES) if log is None else log
        self.time_s = 0.0
        self._unzip_dir = unpack(instance, unzip_root, self.fmi.calls["instantiate"])
        self._fmu = None
        self._state = "loaded"

    @property
    def ended(self) -> bool:
        """True once the FMU has ended the run by itself (FMI 2.0: Discard with Terminated; FMI 3.0:
        terminateSimulation)."""
        return self._state == "ended"

    # ---------------------------------------------------------------- lifecycle (not in the stepping loop)
    def instantiate(self) -> None:
        internals.note_fmu_loaded()
        model, fmi = self.instance.model, self.fmi
        self._fmu = self._load(model)
        functions = internals.fmpy_functions(self._fmu)  # fmpy's ctypes functions, called directly in the loop
        # the loop's calls get the instance as a ctypes object, which ctypes passes as it is (about 0.3 µs a call
        # less than converting a Python int anew)
        self._handle = ctypes.c_void_p(self._fmu.component)
        values, step = loop_prototypes(fmi, runs_python(model))
        self._getters = {t: _address_call(functions[fmi.get_call(t)], values) for t in fmi.c_types}
        self._setters = {t: _address_call(functions[fmi.set_call(t)], values) for t in fmi.c_types}
        self._bind_step(functions, step)
        self._state = "instantiated"

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Set up the experiment, apply start values, leave initialization mode."""
        self.time_s = start_s
        self._enter_initialization(start_s, stop_s)
        self.set_values(parameters, "start values")
        self._guarded("exit_initialization", self._fmu.exitInitializationMode)
        self._state = "stepping"

    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, Port]:  # noqa: ARG002
        """Ports (one per FMI type) for the named variables, bound to this instance's FMI functions."""
        ports = ports_by_fmi_type(self.variables, names, self.c_types)
        for port in ports.values():
            self.bind(port)
        return ports

    def bind(self, port: Port) -> None:
        """Bind a port of this FMU's variables (of ``c_types``) to its FMI functions; its arrays may live
        anywhere, e.g. in memory shared with another process (the worker of an isolated FMU)."""
        extra = (ctypes.c_size_t(port.count),) if self.fmi.counts_values else ()
        port.bind(self._handle, self._getters[port.fmi_type], self._setters[port.fmi_type], *extra)

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:
        """Set variables by name (set-up and events only: resolves names); an error names the call, ``why`` and
        the variables (``fmi2SetReal (scheduled event: x)``: ``values_call``)."""
        for fmi_type, port in self.port(list(values)).items():
            for i, name in enumerate(port.names):
                value = values[name]
                port.values[i] = value.encode("utf-8") if fmi_type == "String" else value
            status = port.write()
            if status > ERROR_ABOVE:
                self._fail(values_call(self.fmi.set_call(fmi_type), port.names, why), status)

    # ---------------------------------------------------------------- state (rollback, checkpoints)
    def save_state(self, into: _SavedState | None = None) -> _SavedState:
        """fmiXGetFMUState (into the FMU's earlier state object when ``into`` is given), with the slave's time."""
        if not self.can_save_state:
            raise self._no_state(self.fmi.calls["save_state"])
        saved = into if into is not None else _SavedState(ctypes.c_void_p())
        self._guarded("save_state", self._state_call, "save_state", ctypes.byref(saved.fmu))
        saved.time_s, saved.phase = self.time_s, self._state
        return saved

    def restore_state(self, state: _SavedState) -> None:
        self._guarded("restore_state", self._state_call, "restore_state", state.fmu)
        self.time_s, self._state = state.time_s, state.phase

    def release_state(self, state: _SavedState) -> None:
        if state.fmu and self._state not in ("freed", "fatal"):
            self._guarded("release_state", self._state_call, "release_state", ctypes.byref(state.fmu))

    def serialize_state(self, state: _SavedState) -> bytes:
        """The state's bytes (fmiXSerializedFMUStateSize, fmiXSerializeFMUState), after the slave's time."""
        if not self.can_serialize_state:
            raise self._no_state(self.fmi.calls["serialize_state"])
        size = ctypes.c_size_t()
        self._guarded("serialize_state", self._state_call, "serialized_size", state.fmu, ctypes.byref(size))
        buffer = ctypes.create_string_buffer(size.value)
        self._guarded("serialize_state", self._state_call, "serialize_state", state.fmu,
                      ctypes.cast(buffer, ctypes.POINTER(self.fmi.byte)), size)
        return struct.pack("<d", state.time_s) + buffer.raw

    def deserialize_state(self, data: bytes) -> _SavedState:
        (time_s,) = struct.unpack_from("<d", data)
        saved = _SavedState(ctypes.c_void_p(), time_s, "stepping")
        buffer = ctypes.create_string_buffer(data[8:], len(data) - 8)
        self._guarded("deserialize_state", self._state_call, "deserialize_state",
                      ctypes.cast(buffer, ctypes.POINTER(self.fmi.byte)), len(buffer), ctypes.byref(saved.fmu))
        return saved

    def _state_call(self, operation: str, *args) -> None:
        """fmpy's checked function of an operation on this instance (it raises on a status above Warning)."""
        getattr(self._fmu, self.fmi.calls[operation])(self._fmu.component, *args)

    # ---------------------------------------------------------------- the end
    def terminate(self) -> None:
        """fmiXTerminate, when the instance is stepping or has ended the run by itself."""
        if self._state in ("stepping", "ended"):
            self._state = "terminated"
            self._guarded("terminate", self._fmu.terminate)

    def close(self) -> None:
        """Free the instance and its unzipped files, whatever state it is in."""
        try:
            if self._fmu is not None and self._state not in ("freed", "fatal"):
                self._state = "freed"
                # Not after Fatal: FMI allows no further call to any instance then, and freeing a pythonfmu
                # instance whose model raised corrupts this interpreter (a crash at the next garbage collection).
                # fmiXFreeInstance only: fmpy's freeInstance() also unloads the shared library, and a pythonfmu FMU
                # leaves Python objects in this interpreter that point into it. The library stays mapped until
                # the process ends.
                component = getattr(self._fmu, "component", None)
                if component is not None:
                    getattr(self._fmu, self.fmi.calls["close"])(component)
        finally:
            self._closed()
            kept = _kept_folders()
            if kept is None or self._unzip_dir not in kept.folders.values():
                shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def _closed(self) -> None:
        """What a version releases besides the instance (FMI 2.0: its entry in the process-wide logger)."""

    # ---------------------------------------------------------------- the stepping loop
    def get(self, port: Port) -> None:
        status = port.read()
        if status > 1:  # ERROR_ABOVE, as a constant (the stepping loop)
            self.port_failed(port, status, False)
        if port.kind == "String":  # the FMU's buffers live only until its next call: keep our own copies
            port.values[:] = port.values[:]

    def set(self, port: Port) -> None:
        status = port.write()
        if status > 1:  # ERROR_ABOVE, as a constant (the stepping loop)
            self.port_failed(port, status, True)

    def port_call(self, port: Port, writing: bool):
        """The port's fmiXSet/fmiXGet C call itself (its status to ``port_failed``); ``get`` for a String port
        (its values are copied after the call)."""
        if writing:
            return port.write
        return port.read if port.kind != "String" else partial(self.get, port)

    def port_failed(self, port: Port, status: int, writing: bool) -> None:
        self._fail(self.fmi.port_call(port.fmi_type, writing), status)

    # ---------------------------------------------------------------- the one status choke point
    def _fail(self, call: str, status: int, time_s: float | None = None) -> None:
        """Raise the ``FmuError`` of ``call`` that returned ``status`` (above Warning) at ``time_s`` (default:
        the slave's time), noting what the FMU may still be asked (after Fatal: nothing but to be forgotten)."""
        if status >= 4:
            self._state = "fatal"  # the FMU's computations are corrupted: only free it
        elif self._state == "stepping":
            self._state = "failed"
        raise FmuError(self.name, call, self.time_s if time_s is None else time_s, self.fmi.status(status),
                       list(self.log))

    def _guarded(self, operation: str, action, *args) -> None:
        """Run an fmpy call of ``operation`` (a name of ``fmi.calls``), mapping its exception to ``_fail``."""
        try:
            action(*args)
        except FmuError:
            raise
        except Exception as exc:
            status = getattr(exc, "status", 3)
            try:
                self._fail(self.fmi.calls[operation], status if isinstance(status, int) and status > 1 else 3)
            except FmuError as error:
                raise error from exc

    # ---------------------------------------------------------------- a version's own
    def _load(self, model):  # pragma: no cover - per version
        """The version's fmpy object, instantiated (through ``_guarded``)."""
        raise NotImplementedError

    def _enter_initialization(self, start_s: float, stop_s: float | None) -> None:  # pragma: no cover
        """Set up the experiment and enter initialization mode."""
        raise NotImplementedError

    def _bind_step(self, functions: Mapping[str, object], prototype: type) -> None:  # pragma: no cover
        """Bind the version's ``fmiXDoStep`` (and what ``do_step`` reads after it) once."""
        raise NotImplementedError


class FmuSlave(FmiSlave):
    """One instance of an FMI 2.0 co-simulation FMU in this process (fmpy's ``FMU2Slave``)."""

    fmi = FMI2

    def __init__(self, instance: FmuInstance, unzip_root: Path | None = None, log: deque[str] | None = None):
        super().__init__(instance, unzip_root, log)
        self._callbacks = _shared_callbacks()
        _LOG_SINKS[self.name] = self.log

    def _load(self, model) -> FMU2Slave:
        fmu = FMU2Slave(guid=model.guid, unzipDirectory=str(self._unzip_dir),
                        modelIdentifier=model.model_identifier, instanceName=self.name)
        self._fmu = fmu
        self._guarded("instantiate", lambda: fmu.instantiate(callbacks=self._callbacks, loggingOn=True))
        return fmu

    def _enter_initialization(self, start_s: float, stop_s: float | None) -> None:
        self._guarded("setup_experiment", lambda: self._fmu.setupExperiment(startTime=start_s, stopTime=stop_s))
        self._guarded("enter_initialization", self._fmu.enterInitializationMode)

    def _bind_step(self, functions: Mapping[str, object], prototype: type) -> None:
        self._do_step = partial(_address_call(functions[self.fmi.calls["step"]], prototype), self._handle)
        self._get_boolean_status = functions[self.fmi.calls["boolean_status"]]
        self._component = self._fmu.component

    def _closed(self) -> None:
        if _LOG_SINKS.get(self.name) is self.log:
            del _LOG_SINKS[self.name]

    def do_step(self, time_s: float, step_s: float) -> bool:
        status = self._do_step(time_s, step_s, fmi2True)
        if status > 1:  # ERROR_ABOVE, as a constant (the stepping loop)
            if status == 2 and self._terminated():
                self._state = "ended"
                return False
            self._fail(self.fmi.calls["step"], status, time_s)
        self.time_s = time_s + step_s
        return True

    def _terminated(self) -> bool:
        flag = ctypes.c_int(0)
        status = self._get_boolean_status(self._component, fmi2Terminated, ctypes.byref(flag))
        return status <= 1 and bool(flag.value)


class _SavedState:
    """An FMU state (fmi2FMUstate, fmi3FMUState) with the slave's own time and lifecycle phase at that point."""

    __slots__ = ("fmu", "time_s", "phase")

    def __init__(self, fmu: ctypes.c_void_p, time_s: float = 0.0, phase: str = "stepping"):
        self.fmu, self.time_s, self.phase = fmu, time_s, phase


class _KeptFolders:
    """The FMUs' extracted folders a reused sweep case process keeps from case to case
    (``keep_extracted_fmus``), by FMU file (its device, inode, size and modification time) and instance name:
    the next case of the same FMUs loads them from the same folder, so it extracts nothing, finds its modules
    already imported from there and maps no new copy of the FMU's library."""

    def __init__(self, root: Path, owner_pid: int):
        self.root, self.owner_pid, self.folders = root, owner_pid, {}

    def folder(self, instance: FmuInstance, call: str) -> Path:
        key = (instance.name, *file_identity(instance.model.path))
        found = self.folders.get(key)
        if found is None or not found.is_dir():
            found = self.folders[key] = unpack_fresh(instance, self.root, call)
        return found


_kept: _KeptFolders | None = None


def keep_extracted_fmus(root: Path | None) -> None:
    """From now on this process (not the processes it forks) extracts each FMU once, into a folder under
    ``root``, and keeps it when the instance is freed (orchestrator/sweep/child.py: a case process that runs
    case after case of the same built-in FMUs); ``None`` stops keeping them. The caller removes ``root``."""
    global _kept
    _kept = None if root is None else _KeptFolders(Path(root), os.getpid())


def _kept_folders() -> _KeptFolders | None:
    return _kept if _kept is not None and _kept.owner_pid == os.getpid() else None


def unpack(instance: FmuInstance, root: Path | None, call: str) -> Path:
    """The FMU's files for a new instance: the folder this process keeps for it (``keep_extracted_fmus``),
    else a fresh one (``unpack_fresh``)."""
    kept = _kept_folders()
    if kept is not None:
        try:
            return kept.folder(instance, call)
        except OSError:  # the FMU file is gone: the fresh extraction says so
            pass
    return unpack_fresh(instance, root, call)


def unpack_fresh(instance: FmuInstance, root: Path | None, call: str) -> Path:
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
