"""FMI 2.0 and FMI 3.0 as data: the one table of what differs between the two versions for the master.

What differs is kept here as data, so that one slave (orchestrator/slaves/fmu.py) and the channel to a worker
(transport.py, worker.py, isolated.py) name the same calls the same way: the name of every FMI function a slave
operation calls (FMI 2.0 §2.1, FMI 3.0 §2.2 and §4), the C type of one value of each FMI type of the get/set
calls (FMI 2.0 §2.1.2, FMI 3.0 §2.2.6: a port's array), the status codes (FMI 2.0 §2.1.3, FMI 3.0 §2.2.3), the
argument types of the calls of the stepping loop and the byte type of a serialized state. What is code rather
than data (how fmpy instantiates each version, the step's termination flags) lives in the two small version
classes of fmu.py.

Standard library only: the worker may run in another interpreter (orchestrator/slaves/transport.py).
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

ERROR_ABOVE = 1  # a status above Warning (Discard, Error, Fatal) is what the caller must act on


@dataclass(frozen=True)
class FmiVersion:
    """One FMI version's names, types and codes (``FMI2``, ``FMI3``)."""

    version: str  # the model description's fmiVersion
    c_types: Mapping[str, type]  # the C type of one value, per FMI type of the get/set calls (Variable.fmi_type)
    statuses: tuple[str, ...]  # status names by code (fmi2OK = 0 …)
    calls: Mapping[str, str]  # a slave operation → the FMI function(s) it calls, for errors
    values_args: tuple[type, ...]  # fmiXStatus fmiXGet<T>/fmiXSet<T>(instance, vrs, nvr, values[, nValues])
    do_step_args: tuple[type, ...]  # fmiXStatus fmiXDoStep(instance, t, h, …)
    byte: type  # fmiXByte: a serialized state's bytes

    @property
    def prefix(self) -> str:
        """``fmi2`` or ``fmi3``: the prefix of every function name."""
        return f"fmi{self.version[0]}"

    @property
    def counts_values(self) -> bool:
        """The get/set calls take the number of values after the array (FMI 3.0's ``nValues``)."""
        return len(self.values_args) == 6

    def get_call(self, fmi_type: str) -> str:
        """``fmi2GetReal``, ``fmi3GetFloat32``, …"""
        return f"{self.prefix}Get{fmi_type}"

    def set_call(self, fmi_type: str) -> str:
        """``fmi2SetReal``, ``fmi3SetInt16``, …"""
        return f"{self.prefix}Set{fmi_type}"

    def port_call(self, fmi_type: str, writing: bool) -> str:
        """The set (``writing``) or get call of one FMI type."""
        return self.set_call(fmi_type) if writing else self.get_call(fmi_type)

    def status(self, code: int) -> str:
        """A status code's name (``Error``), or what is wrong with one the version does not define."""
        return self.statuses[code] if 0 <= code < len(self.statuses) else f"illegal status {code}"


def values_call(call: str, names: Sequence[str], why: str = "") -> str:
    """The name of a call that sets (or gets) variables by name, for errors: ``fmi2SetReal (scheduled event:
    a.x, a.y)``; without ``why``, ``fmi2SetReal (x, y)``. The same in the master's process and in a worker."""
    listed = ", ".join(names)
    return f"{call} ({why}: {listed})" if why else f"{call} ({listed})"


def _calls(prefix: str, state: str, **own: str) -> dict[str, str]:
    """The operations whose FMI functions are named alike in both versions, then the version's own."""
    return {"step": f"{prefix}DoStep", "terminate": f"{prefix}Terminate", "close": f"{prefix}FreeInstance",
            "set_values": f"{prefix}Set*", "get_values": f"{prefix}Get*",
            "exit_initialization": f"{prefix}ExitInitializationMode",
            "save_state": f"{prefix}Get{state}", "restore_state": f"{prefix}Set{state}",
            "release_state": f"{prefix}Free{state}", "serialize_state": f"{prefix}Serialize{state}",
            "serialized_size": f"{prefix}Serialized{state}Size", **own}


FMI2 = FmiVersion(
    "2.0",
    {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int, "String": ctypes.c_char_p},
    ("OK", "Warning", "Discard", "Error", "Fatal", "Pending"),
    _calls("fmi2", "FMUstate", instantiate="fmi2Instantiate", setup_experiment="fmi2SetupExperiment",
           enter_initialization="fmi2EnterInitializationMode",
           initialize="fmi2SetupExperiment … fmi2ExitInitializationMode", port="fmi2Instantiate (port set-up)",
           deserialize_state="fmi2DeSerializeFMUstate", boolean_status="fmi2GetBooleanStatus"),
    (ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p),
    # fmi2DoStep(fmi2Component, currentCommunicationPoint, stepSize, noSetFMUStatePriorToCurrentPoint)
    (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int),
    ctypes.c_char,
)

FMI3 = FmiVersion(
    "3.0",
    {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8,
     "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32,
     "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool, "String": ctypes.c_char_p},
    ("OK", "Warning", "Discard", "Error", "Fatal"),
    _calls("fmi3", "FMUState", instantiate="fmi3InstantiateCoSimulation",
           enter_initialization="fmi3EnterInitializationMode",
           initialize="fmi3EnterInitializationMode … fmi3ExitInitializationMode",
           port="fmi3InstantiateCoSimulation (port set-up)", deserialize_state="fmi3DeserializeFMUState"),
    (ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t),
    # fmi3DoStep(instance, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint,
    #            eventHandlingNeeded*, terminateSimulation*, earlyReturn*, lastSuccessfulTime*)
    (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool, ctypes.c_void_p,
     ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p),
    ctypes.c_uint8,
)

# Every call a slave makes while setting up (they get a longer time limit in a worker: isolated.py)
SETUP_OPERATIONS = ("instantiate", "initialize", "port")


def fmi_version(is_fmi3: bool) -> FmiVersion:
    """The table of an FMU's FMI version (``FmuModel.is_fmi3``)."""
    return FMI3 if is_fmi3 else FMI2
