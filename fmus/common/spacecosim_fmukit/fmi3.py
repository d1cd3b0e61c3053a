"""FMI 3.0 builds of the façades: :class:`Fmi3Facade` hosts a façade written for pythonfmu (FMI 2.0) in a
pythonfmu3 slave, so that one façade — one variable table (``Variables``), one set of methods calling the
physics — makes both FMUs.

An FMI 3.0 façade script is two lines of declaration (fmus/<name>/<name>_fmu3.py)::

    class SpacecosimTps(Fmi3Facade, Fmi3Slave):
        facade_module = "tps_fmu"

``facade_module`` names the FMI 2.0 façade's module, whose class of the same name (``tps_fmu.SpacecosimTps``) is
the façade; it is imported when the FMU is instantiated, not when pythonfmu3 imports the script: pythonfmu3
0.3.4 crashes its host (a segmentation fault) when the script's import raises, while an exception raised at
instantiation is an FMI error with the message in the FMU's log, so a package missing from the host is the
latter (``spacecosim_fmukit.host``). A façade class may also be given directly (``facade = SomeFacade``).

The FMI 3.0 slave creates one instance of the FMI 2.0 façade (``self.model``) and registers each of its
variables, in its order (the same value references), as the pythonfmu3 variable of the FMI 3.0 type that
FMI 2.0's maps to: Real → Float64, Integer → Int32, Boolean → Boolean, String → String, with the same
causality, variability, initial, description and start value; getters and setters read and write the FMI 2.0
façade's attributes. The independent variable ``time`` (FMI 3.0 §2.4.7.4) comes last. The lifecycle calls
go to the FMI 2.0 façade's methods, which therefore compute exactly what they compute in the FMI 2.0 FMU;
its log messages go to the FMI 3.0 log, and ``do_step`` returning False (FMI 2.0's Discard: the model has
ended) becomes ``terminateSimulation``. The FMU state (``handle-state``, ``serialize-state``) is the FMI 2.0
façade's own (``_get_fmu_state``, ``_fmu_state_to_bytes``, …: with ``full_fmu_state`` the whole façade) and the
independent variable's value.

Units: pythonfmu3 writes none by itself; orchestrator/build.py gives every Float64 whose description ends in
"[unit]" its unit and ``BaseUnit``, as for the FMI 2.0 builds. The FMI 3.0 FMU bundles pythonfmu's Python
modules (not its binaries), which the FMI 2.0 façade imports.

pythonfmu3's C++ side finds the slave class by the line ``class X(... Fmi3Slave ...):`` in the FMU's script,
so this is a mixin, not a subclass of ``Fmi3Slave``.
"""

from __future__ import annotations

import importlib
import struct
from functools import partial
from typing import Any, ClassVar

import pythonfmu
from pythonfmu import variables as fmi2
from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability, Int32, String
from pythonfmu3.fmi3slave import Fmi3StepResult

__all__ = ["FMI3_TYPES", "Fmi3Facade"]

FMI3_TYPES = {fmi2.Real: Float64, fmi2.Integer: Int32, fmi2.Boolean: Boolean, fmi2.String: String}


def _enum(kind: type, value: Any) -> Any:
    """The FMI 3.0 enum member named as an FMI 2.0 one (causality, variability, initial), or None."""
    return None if value is None else kind[value.name]


class Fmi3Facade:
    """Mixin of an FMI 3.0 slave that hosts the FMI 2.0 façade class ``facade`` (see the module docstring)."""

    facade: ClassVar[type[pythonfmu.Fmi2Slave]]
    facade_module: ClassVar[str]

    @classmethod
    def facade_class(cls) -> type[pythonfmu.Fmi2Slave]:
        """The FMI 2.0 façade: ``facade``, or the class named like this one in the module ``facade_module``."""
        given = getattr(cls, "facade", None)
        return given if given is not None else getattr(importlib.import_module(cls.facade_module), cls.__name__)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        model = self.model = self.facade_class()(**kwargs)
        model.log_queue = _Fmi3Log(self)  # pythonfmu's own attribute: not part of the façade's state
        for attribute in ("author", "description", "version", "copyright", "license"):
            value = getattr(type(model), attribute, None) or getattr(model, attribute, None)
            if value is not None:
                setattr(self, attribute, value)
        for variable in model.vars.values():
            self.register_variable(FMI3_TYPES[type(variable)](
                variable.name, causality=_enum(Fmi3Causality, variable.causality),
                variability=_enum(Fmi3Variability, variable.variability),
                initial=_enum(Fmi3Initial, variable.initial), description=variable.description,
                getter=partial(getattr, model, variable.name), setter=partial(setattr, model, variable.name)))
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="Simulated time [s]"))

    # -- the lifecycle: the FMI 2.0 façade's methods
    def setup_experiment(self, start_time: float) -> None:
        self.time = start_time
        self.model.setup_experiment(start_time, None, None)

    def enter_initialization_mode(self) -> None:
        self.model.enter_initialization_mode()

    def exit_initialization_mode(self) -> None:
        self.model.exit_initialization_mode()

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        going_on = self.model.do_step(current_time, step_size)
        self.time = current_time + step_size
        return Fmi3StepResult(terminateSimulation=not going_on)

    def terminate(self) -> None:
        self.model.terminate()

    # -- state: the FMI 2.0 façade's, and the time; (de)serialized through the class (pythonfmu3 calls them so)
    def _get_fmu_state(self) -> tuple[Any, float]:
        return self.model._get_fmu_state(), self.time

    def _set_fmu_state(self, state: tuple[Any, float]) -> None:
        self.model._set_fmu_state(state[0])
        self.time = state[1]

    @classmethod
    def _fmu_state_to_bytes(cls, state: tuple[Any, float]) -> bytes:
        return _TIME.pack(state[1]) + cls.facade_class()._fmu_state_to_bytes(state[0])

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> tuple[Any, float]:
        data = bytes(data)
        return cls.facade_class()._fmu_state_from_bytes(data[_TIME.size:]), _TIME.unpack_from(data)[0]


_TIME = struct.Struct("<d")


class _Fmi3Log(list):
    """The FMI 2.0 façade's log queue: each message pythonfmu's ``log`` appends goes to the FMI 3.0 slave's log,
    its status as its FMI 3.0 twin (the same numbers)."""

    def __init__(self, slave: Fmi3Facade) -> None:
        super().__init__()
        self.slave = slave

    def append(self, message: Any) -> None:
        self.slave.log(message.msg, Fmi3Status(message.status.value), message.category)
