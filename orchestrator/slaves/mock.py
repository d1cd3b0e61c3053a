"""A pure-Python slave: outputs are Python functions of the inputs, the parameters, the slave's own state and
time (libcosim's ``mock_slave``), so that algorithms and observers are tested without building an FMU.

Example: the linear system x' = a·x + b·u, y = x, exact over a step with u held (zero-order hold)::

    def integrate(t_s, h_s, v):
        v["x"] = math.exp(v["a"] * h_s) * v["x"] + (h_s if v["a"] == 0 else math.expm1(v["a"] * h_s) / v["a"]) * v["u"]

    MockSlave("lin", inputs={"u": 0.0}, parameters={"a": 0.0}, state={"x": 1.0},
              outputs={"y": lambda t_s, v: v["x"]}, on_step=integrate)

Values are held by name in one dict ``v``; an output is computed when it is read (so it may depend on the
inputs directly: feedthrough). ``on_step(t_s, step_s, v)`` advances the state and returns False to end the run
(FMI: Discard with Terminated). ``fail_at_s`` makes ``do_step`` fail like an FMU returning Error. Every
lifecycle call is appended to ``calls`` for the tests.
"""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import FmuError
from ..model import FmuInstance, FmuModel, Value, Variable
from .base import Port, Slave, ports_by_fmi_type

OutputFunction = Callable[[float, Mapping[str, Any]], Value]
StepFunction = Callable[[float, float, dict[str, Any]], "bool | None"]


@dataclass(frozen=True)
class MockVariable:
    """How a mock slave declares one of its variables (type from its start value unless given)."""

    causality: str
    start: Value
    type: str | None = None


def _kind(value: Value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, str):
        return "String"
    return "Real"


class MockSlave(Slave):
    """A slave whose outputs are ``outputs[name](t_s, values)``; see the module docstring."""

    def __init__(self, name: str, *, outputs: Mapping[str, OutputFunction],
                 inputs: Mapping[str, Value] | None = None, parameters: Mapping[str, Value] | None = None,
                 state: Mapping[str, Any] | None = None, output_types: Mapping[str, str] | None = None,
                 on_step: StepFunction | None = None, step_multiple: int = 1, fail_at_s: float | None = None):
        self.name = name
        self.step_multiple = step_multiple
        self._outputs = dict(outputs)
        self._on_step = on_step
        self._fail_at_s = fail_at_s
        self._initial = {**(state or {}), **(parameters or {}), **(inputs or {})}
        declared: dict[str, MockVariable] = {}
        for key, value in (parameters or {}).items():
            declared[key] = MockVariable("parameter", value)
        for key, value in (inputs or {}).items():
            declared[key] = MockVariable("input", value)
        for key in outputs:
            kind = (output_types or {}).get(key, "Real")
            declared[key] = MockVariable("output", _zero(kind), kind)
        self.variables: Mapping[str, Variable] = {
            key: Variable(key, reference, spec.type or _kind(spec.start), spec.causality,
                          "tunable" if spec.causality == "parameter" else "continuous", "", f"{key} (mock)",
                          spec.start)
            for reference, (key, spec) in enumerate(declared.items())}
        self.values: dict[str, Any] = {}
        self.time_s = 0.0
        self.calls: list[tuple[str, float]] = []
        self._state = "created"

    def instance(self, parameters: Mapping[str, Value] | None = None) -> FmuInstance:
        """An ``FmuInstance`` describing this slave, to put it in a ``Scenario`` built by hand."""
        model = FmuModel(Path(f"<mock {self.name}>"), f"mock_{self.name}", f"mock_{self.name}",
                         f"{{mock-{self.name}}}", "spacecosim MockSlave", "", self.variables)
        return FmuInstance(self.name, f"<mock {self.name}>", model, self.step_multiple, dict(parameters or {}))

    @property
    def ended(self) -> bool:
        return self._state == "ended"

    # ------------------------------------------------------------------ set-up
    def instantiate(self) -> None:
        self.calls.append(("instantiate", 0.0))
        self._state = "instantiated"

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        self.calls.append(("initialize", start_s))
        self.time_s = start_s
        self.values = dict(self._initial)
        self.values.update(parameters)
        self._state = "stepping"

    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, Port]:  # noqa: ARG002
        return ports_by_fmi_type(self.variables, names)

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:
        self.calls.append((f"fmi2Set* ({why})" if why else "fmi2Set*", self.time_s))
        self.values.update(values)

    # ------------------------------------------------------------------ the stepping loop
    def do_step(self, time_s: float, step_s: float) -> bool:
        self.calls.append(("do_step", time_s))
        if self._fail_at_s is not None and time_s + step_s >= self._fail_at_s:
            self._state = "failed"
            raise FmuError(self.name, "fmi2DoStep", time_s, "Error", [f"[Error] deliberate failure at {time_s:g} s"])
        if self._on_step is not None and self._on_step(time_s, step_s, self.values) is False:
            self._state = "ended"
            return False
        self.time_s = time_s + step_s
        return True

    def get(self, port: Port) -> None:
        values = port.values
        for i, name in enumerate(port.names):
            value = self._outputs[name](self.time_s, self.values) if name in self._outputs else self.values[name]
            values[i] = value.encode("utf-8") if port.kind == "String" else value

    def set(self, port: Port) -> None:
        for name, value in zip(port.names, port.values, strict=True):
            self.values[name] = value.decode("utf-8") if port.kind == "String" else value

    # ------------------------------------------------------------------ state
    can_save_state = can_serialize_state = True

    def save_state(self, into: object | None = None) -> tuple:  # noqa: ARG002 (a new copy every time)
        self.calls.append(("save_state", self.time_s))
        return copy.deepcopy((self.values, self.time_s, self._state))

    def restore_state(self, state: tuple) -> None:
        self.calls.append(("restore_state", state[1]))
        values, self.time_s, self._state = copy.deepcopy(state)
        self.values = values

    def serialize_state(self, state: tuple) -> bytes:
        return pickle.dumps(state)

    def deserialize_state(self, data: bytes) -> tuple:
        return pickle.loads(data)

    # ------------------------------------------------------------------ the end
    def terminate(self) -> None:
        self.calls.append(("terminate", self.time_s))
        if self._state in ("stepping", "ended"):
            self._state = "terminated"

    def close(self) -> None:
        self.calls.append(("close", self.time_s))
        self._state = "closed"


def _zero(kind: str) -> Value:
    return {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}[kind]
