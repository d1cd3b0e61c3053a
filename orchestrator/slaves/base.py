"""The slave interface (libcosim's ``slave.hpp``) and the ports through which values cross it.

A *slave* is one simulator instance the master steps: an FMU loaded in this process (``FmuSlave`` for FMI 2.0,
``Fmu3Slave`` for FMI 3.0), a pure Python model for the tests (``MockSlave``), or an FMU hosted elsewhere. The
algorithms, observers and manipulators see only this interface.

Values cross the interface in ``Port`` objects: preallocated ctypes arrays of one FMI type (in the C type of
its FMI version), created once by ``Slave.port`` for a fixed list of variables and then read and written in
place, so that a macro step allocates nothing and looks nothing up by name.
"""

from __future__ import annotations

import ctypes
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from functools import partial

from ..model import FmuModel, Value, Variable
from .fmi import FMI2, FMI3, FmiVersion, fmi_version

# The C type of one value, per FMI type of the get/set calls (``Variable.fmi_type``), by FMI version (fmi.py)
FMI2_C_TYPES, FMI3_C_TYPES = FMI2.c_types, FMI3.c_types
KINDS = ("Real", "Integer", "Boolean", "String")
KIND_OF = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String",
           "Float64": "Real", "Float32": "Real", **{name: "Integer" for name in FMI3_C_TYPES if "Int" in name}}


class Port:
    """Preallocated value references and values for a fixed list of variables of one FMI type.

    ``fmi_type`` is the FMI type of the get/set calls (FMI 2.0 "Real" …, FMI 3.0 "Float64", "Int8" …), ``kind``
    the master's kind of value ("Real" | "Integer" | "Boolean" | "String"). ``values`` is a ctypes array of
    ``c_types[fmi_type]``, read and written in place by the algorithms and observers. A slave may bind
    ``read``/``write`` (``bind``): its fmi2Get<kind>/fmi2Set<kind> on these arrays, returning the FMI status.
    """

    __slots__ = ("kind", "fmi_type", "names", "count", "refs", "values", "read", "write")

    def __init__(self, fmi_type: str, variables: Sequence[Variable], c_types: Mapping[str, type] = FMI2_C_TYPES):
        self.fmi_type = "Integer" if fmi_type == "Enumeration" else fmi_type
        self.kind = KIND_OF[self.fmi_type]
        self.names = tuple(v.name for v in variables)
        self.count = len(variables)
        self.refs = (ctypes.c_uint * self.count)(*(v.value_reference for v in variables))
        self.values = (c_types[self.fmi_type] * self.count)()
        self.read = self.write = None  # () -> FMI status, bound by an FMU slave

    def bind(self, component: int, getter, setter, *extra) -> None:
        """Bind ``read``/``write`` to an instance's raw fmi2Get<kind>/fmi2Set<kind> on this port's arrays
        (``extra``: arguments after the values, e.g. FMI 3.0's nValues)."""
        arrays = (component, ctypes.c_void_p(ctypes.addressof(self.refs)), ctypes.c_size_t(self.count),
                  ctypes.c_void_p(ctypes.addressof(self.values)), *extra)  # ctypes objects: passed as they are
        self.read, self.write = partial(getter, *arrays), partial(setter, *arrays)


def fmi_of(model: FmuModel) -> FmiVersion:
    """The table of a model's FMI version (orchestrator/slaves/fmi.py: ``FMI2`` or ``FMI3``)."""
    return fmi_version(model.is_fmi3)


def variables_by_type(variables: Mapping[str, Variable], names: Sequence[str]) -> dict[str, list[Variable]]:
    """The named variables grouped by FMI type (``Variable.fmi_type``), in the order given: one port each."""
    by_type: dict[str, list[Variable]] = {}
    for name in names:
        variable = variables[name]
        by_type.setdefault(variable.fmi_type, []).append(variable)
    return by_type


def ports_by_fmi_type(variables: Mapping[str, Variable], names: Sequence[str],
                  c_types: Mapping[str, type] = FMI2_C_TYPES) -> dict[str, Port]:
    """One ``Port`` per FMI type (``Variable.fmi_type``) for the named variables, in the order given, keyed by
    that type; ``c_types``: the C types of the FMI version (``FMI2_C_TYPES``, ``FMI3_C_TYPES``)."""
    return {fmi_type: Port(fmi_type, members, c_types)
            for fmi_type, members in variables_by_type(variables, names).items()}


def port_values(port: Port) -> list[Value]:
    """A port's values as Python values (strings decoded, Booleans as bool)."""
    if port.kind == "String":
        return [(v or b"").decode("utf-8", "replace") for v in port.values]
    if port.kind == "Boolean":
        return [bool(v) for v in port.values]
    return list(port.values)


class Slave(ABC):
    """One simulator instance stepped by the master.

    Lifecycle (the states of libcosim's slave, FMI 2.0 §4.2.4 for an FMU)::

        created ──instantiate()──▶ instantiated ──initialize(parameters, start_s, stop_s)──▶ stepping
        stepping ──do_step() returned False──▶ ended            (the slave ended the run by itself)
        stepping | ended ──terminate()──▶ terminated
        any state ──close()──▶ closed                            (idempotent; also after an error)

    What may be called when:

    - ``port`` from *instantiated* on (ports stay valid until ``close``); ``set_values`` (start values,
      scheduled events) and ``get_values`` in *stepping*; ``get_values`` also in *ended*;
    - ``do_step`` — or ``start_step`` then ``finish_step`` — and ``set`` in *stepping*; ``get`` in *stepping*
      and *ended*. ``set`` before a step gives that step its inputs; ``get`` after it reads its outputs;
    - ``terminate`` and ``close`` in any state; ``shutdown`` is both, keeping the first error out of the way.

    An error is an ``FmuError`` (orchestrator.errors) naming the slave, the call, the simulated time and the
    tail of the slave's log. After an error only ``terminate``, ``close`` and ``shutdown`` may be called; they
    do what is still safe (after a Fatal error an FMU is only freed).

    ``start_step``/``finish_step`` split a step for slaves that step concurrently (``steps_concurrently``): an
    algorithm starts every due slave, then finishes them, so that slaves hosted in other processes compute at
    the same time. For a slave stepping in the master's own thread, ``start_step`` only notes the step and
    ``finish_step`` does it.
    """

    name: str
    step_multiple: int
    variables: Mapping[str, Variable]
    steps_concurrently: bool = False
    can_save_state: bool = False  # save_state / restore_state / release_state work
    can_serialize_state: bool = False  # serialize_state / deserialize_state work
    log: Sequence[str] = ()  # the tail of the slave's own log (what errors quote)

    @property
    @abstractmethod
    def ended(self) -> bool:
        """True once the slave has ended the run by itself (FMI: Discard with Terminated)."""

    # ------------------------------------------------------------------ set-up
    @abstractmethod
    def instantiate(self) -> None:
        """Create the instance (for an FMU: load it, fmi2Instantiate)."""

    @abstractmethod
    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Set up the experiment from ``start_s`` [s] to ``stop_s`` [s] (None: open end), apply the start
        values ``parameters``, leave initialization: the slave is then *stepping* at ``start_s``."""

    @abstractmethod
    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, Port]:
        """Ports (one per FMI type) for the named variables.

        ``every_step``: the caller will ``get`` this port after every step (connected and published outputs);
        a slave hosted in another process then returns its values with each step's reply.
        """

    @abstractmethod
    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:
        """Set variables by name (start values, scheduled events: resolves names). ``why`` (``"scheduled
        event"``) follows the FMI call's name in errors: ``fmi2SetReal (scheduled event)``."""

    def get_values(self, names: Sequence[str]) -> dict[str, Value]:
        """Read variables by name (outside the stepping loop)."""
        values: dict[str, Value] = {}
        for port in self.port(names).values():
            self.get(port)
            values.update(zip(port.names, port_values(port), strict=True))
        return values

    # ------------------------------------------------------------------ the stepping loop
    @abstractmethod
    def do_step(self, time_s: float, step_s: float) -> bool:
        """Advance from ``time_s`` [s] by ``step_s`` [s]; False when the slave ended the run by itself."""

    def start_step(self, time_s: float, step_s: float) -> None:
        """Begin ``do_step(time_s, step_s)``; ``finish_step`` completes it."""
        self._started = (time_s, step_s)

    def finish_step(self) -> bool:
        """Complete the step begun by ``start_step``; the result of ``do_step``."""
        return self.do_step(*self._started)

    @abstractmethod
    def get(self, port: Port) -> None:
        """Read the current values of ``port``'s variables into ``port.values``."""

    @abstractmethod
    def set(self, port: Port) -> None:
        """Write ``port.values`` into the slave."""

    def port_call(self, port: Port, writing: bool) -> Callable[[], int | None]:
        """What the algorithms call at every step to ``set`` (``writing``) or ``get`` ``port``: a callable
        without arguments that returns None, or an FMI status when it is the FMU's own C function, which the
        caller passes to ``port_failed`` when it is an error (a slave in this process saves a Python call per
        port and step that way). By default ``set``/``get`` bound to the port."""
        return partial(self.set if writing else self.get, port)

    def port_failed(self, port: Port, status: int, writing: bool) -> None:
        """Raise the ``FmuError`` of a ``port_call`` that returned the error ``status``."""
        raise NotImplementedError(f"{type(self).__name__}'s port calls return no status")

    def port_call_name(self, port: Port, writing: bool) -> str:
        """The FMI call that sets (``writing``) or gets ``port``'s values, for messages: ``fmi2GetReal``,
        ``fmi3GetFloat32`` (by the slave's FMI version, ``fmi``; FMI 2.0's names for a slave without one)."""
        return getattr(self, "fmi", FMI2).port_call(port.fmi_type, writing)

    # ------------------------------------------------------------------ state (FMI 2.0 §2.1.8)
    def save_state(self, into: object | None = None) -> object:
        """The slave's whole state now (in *stepping*), as an opaque handle; ``into`` reuses an earlier handle.

        Restoring it and stepping on gives bit for bit what stepping on from here gives (rollback).
        """
        raise self._no_state("save_state")

    def restore_state(self, state: object) -> None:
        """Go back to a state from ``save_state`` (or ``deserialize_state``)."""
        raise self._no_state("restore_state")

    def release_state(self, state: object) -> None:  # noqa: B027 (nothing to free by default)
        """Free a saved state (FMI: fmi2FreeFMUstate)."""

    def serialize_state(self, state: object) -> bytes:
        """A saved state as bytes, to restore in another instance of the same model (also in another process)."""
        raise self._no_state("serialize_state")

    def deserialize_state(self, data: bytes) -> object:
        """A state handle from ``serialize_state``'s bytes."""
        raise self._no_state("deserialize_state")

    def _no_state(self, call: str) -> Exception:
        from ..errors import FmuError

        return FmuError(self.name, call, getattr(self, "time_s", 0.0), "not supported",
                        ["[Error] this slave cannot save, restore or serialize its state"])

    # ------------------------------------------------------------------ the end
    @abstractmethod
    def terminate(self) -> None:
        """End the simulation (when *stepping* or *ended*; otherwise nothing)."""

    @abstractmethod
    def close(self) -> None:
        """Release everything the slave holds, whatever state it is in; safe to call more than once."""

    def shutdown(self) -> None:
        """``terminate`` (its error, if any, is not the one to report), then ``close``, whatever happens."""
        from ..errors import FmuError

        try:
            self.terminate()
        except FmuError:
            pass
        finally:
            self.close()
