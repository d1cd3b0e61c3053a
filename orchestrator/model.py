"""The scenario's data: frozen types a validated scenario is made of, the master's time base and pure helpers.

Standard library only, imported by every layer: ``validation`` builds these types from a scenario file
(``scenario.load_scenario``), ``modeldescription`` builds ``FmuModel`` from an FMU, and the execution, the
slaves, the algorithms, the recorder and the tools read them. Nothing here does I/O.

Time is integer nanoseconds (``NS_PER_S``): simulated time from the scenario epoch, and log times (MCAP
``log_time``) as Unix time, epoch + simulated time, an unsigned 64-bit count (``MAX_LOG_TIME_NS``).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

Value = float | int | bool | str  # a value a scenario gives a variable (FMI Real, Integer, Boolean, String)

# ----------------------------------------------------------------------------------------------- time
NS_PER_S = 1_000_000_000
UNIX_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)  # MCAP log times are unsigned ns since then
MAX_LOG_TIME_NS = 2**64 - 1  # MCAP log_time is an unsigned 64-bit count of ns: 2554-07-21T23:34:33.709551615Z


def unix_ns(moment: datetime) -> int:
    """An aware datetime as Unix time in integer nanoseconds (exact: datetimes have microseconds)."""
    return (moment - UNIX_EPOCH) // timedelta(microseconds=1) * 1000


def format_epoch(epoch: datetime) -> str:
    """An aware datetime as ISO 8601 UTC with a ``Z``: ``2010-03-01T00:00:00Z``."""
    return epoch.astimezone(UTC).isoformat().replace("+00:00", "Z")


# The log's topics (docs/logs.md, orchestrator/logformat.py): an FMU instance's channel is /<instance>, beside
# the run's own topics, which no instance may be named after.
EVENTS_TOPIC = "/events"


def fmu_topic(fmu: str) -> str:
    """The topic of FMU instance ``fmu``'s channel: ``/<fmu>``."""
    return f"/{fmu}"


def reserved_topics() -> frozenset[str]:
    """Topics a run writes besides its FMUs' (an FMU instance may not be named after one)."""
    return frozenset({EVENTS_TOPIC})


# ----------------------------------------------------------------------------------------------- vocabulary
ALGORITHMS = ("jacobi", "gauss-seidel")  # [simulation] algorithm (orchestrator/algorithms.py)
MAX_SCHEDULE = 100_000  # the longest common period of step multiples the algorithms schedule [macro steps]
EPOCH_PARAMETER = "epoch_utc"  # set from [simulation] epoch when an FMU declares it
HOSTINGS = ("process", "none")  # an FMU in a worker process of its own, or in the master's (docs/orchestrator.md)
ISOLATIONS = ("auto", *HOSTINGS)  # [simulation] isolation: "auto" chooses per FMU (orchestrator/hosting.py)
DEFAULT_ISOLATION = "auto"
ERROR_TESTS = ("step-doubling", "bounded-difference")  # orchestrator/stepcontrol.py
DEFAULT_EVENT_TOLERANCE_NS = 1_000_000  # 1 ms: events located to this with step control
ON_NONFINITE = ("warn", "stop", "ignore")  # what a NaN or infinite output does to a run


@dataclass(frozen=True)
class Variable:
    """One variable of an FMU's model description (what the orchestrator needs of it).

    ``type`` is the master's kind of value, the same for FMI 2.0 and 3.0 (connections, events and checks use
    it): "Real" | "Integer" | "Boolean" | "String" | "Enumeration". ``fmi_type`` is the FMI type of the
    variable's get/set calls and value arrays (orchestrator/slaves/base.py): FMI 2.0's "Real", "Integer" (also for an
    Enumeration), "Boolean", "String"; FMI 3.0's "Float64", "Float32", "Int8" … "UInt64", "Boolean", "String"
    ("Int64" for an Enumeration); it gives the width of the value in the log and its range in checks.
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str
    description: str
    start: Value | None
    si: tuple[float, float, dict[str, int]] | None = None  # the unit in SI (orchestrator/units.py), if known
    fmi_type: str = ""  # "" (the default): FMI 2.0, from ``type``

    def __post_init__(self):
        if not self.fmi_type:
            object.__setattr__(self, "fmi_type", "Integer" if self.type == "Enumeration" else self.type)


@dataclass(frozen=True)
class FmuModel:
    """What a model description says about an FMU."""

    path: Path
    model_name: str
    model_identifier: str
    guid: str
    generation_tool: str
    version: str
    variables: Mapping[str, Variable]
    can_get_and_set_state: bool = False  # canGetAndSetFMUstate: the master may save and restore its state
    can_serialize_state: bool = False  # canSerializeFMUstate: ... and turn a saved state into bytes
    fmi_version: str = "2.0"  # "2.0" or "3.0"
    unsupported: Mapping[str, str] = field(default_factory=dict)  # variables left out of ``variables``: why

    @property
    def is_fmi3(self) -> bool:
        """An FMI 3.0 FMU (hosted by ``Fmu3Slave``), not an FMI 2.0 one."""
        return self.fmi_version.startswith("3.")


@dataclass(frozen=True)
class FmuInstance:
    """One FMU instance of a scenario."""

    name: str
    reference: str  # as written: a built-in name or a path
    model: FmuModel
    step_multiple: int
    parameters: Mapping[str, Value]
    isolation: str | None = None  # "process" | "none" (HOSTINGS); None: the run's policy ([simulation] isolation)
    python: str | None = None  # the worker's interpreter (absolute path); None: the master's
    step_timeout_s: float | None = None  # wall time one FMI call may take [s]; None: the run's


@dataclass(frozen=True)
class SignalRef:
    """``<fmu>.<variable>``."""

    fmu: str
    variable: str

    def __str__(self) -> str:
        return f"{self.fmu}.{self.variable}"


@dataclass(frozen=True)
class Connection:
    """``target = factor·source + offset`` (a unit conversion, or a linear transformation given in the scenario)."""

    source: SignalRef
    target: SignalRef
    factor: float = 1.0
    offset: float = 0.0

    @property
    def transformed(self) -> bool:
        return self.factor != 1.0 or self.offset != 0.0


@dataclass(frozen=True)
class Event:
    """A scheduled change of inputs or tunable parameters, applied before the step that starts at ``at_ns``."""

    at_ns: int
    changes: tuple[tuple[SignalRef, Value], ...]


@dataclass(frozen=True)
class TriggeredEvent:
    """A change applied before the first step that starts after the Boolean output ``when`` became true (once;
    with rollback, at the time it became true, located by bisection)."""

    when: SignalRef
    changes: tuple[tuple[SignalRef, Value], ...]


@dataclass(frozen=True)
class Record:
    every: int
    signals: tuple[str, ...]
    chunk_size_bytes: int
    compression: str


@dataclass(frozen=True)
class ReportLine:
    """One line of the key results a run prints: ``label: value`` of an output at the end of the run."""

    label: str
    signal: SignalRef
    format: str


@dataclass(frozen=True)
class StepControl:
    """``[simulation.step_control]``: tolerances and step bounds of adaptive communication steps
    (orchestrator/stepcontrol.py)."""

    tolerance: float  # relative, on the coupling signals [1]
    absolute_tolerance: float  # [unit of each signal]; defaults to ``tolerance``
    min_step_ns: int
    max_step_ns: int
    log_rejected: bool = False  # an /events debug line for every rejected step
    signals: tuple[str, ...] = ()  # glob patterns of Real outputs the error test measures (see error_test)
    error_test: str = "step-doubling"  # or "bounded-difference" (ERROR_TESTS)
    peak_tolerance: float | None = None  # bounded difference: relative bound on a sampled extremum's shortfall [1]


@dataclass(frozen=True)
class Simulation:
    name: str
    epoch: datetime
    start_ns: int
    stop_ns: int | None
    stop_when: SignalRef | None
    step_ns: int
    algorithm: str
    description: str = ""
    on_nonfinite: str = "warn"  # warn | stop | ignore (a NaN or infinite output)
    step_control: StepControl | None = None  # [simulation.step_control]: adaptive steps (orchestrator.stepcontrol)
    event_tolerance_ns: int | None = None  # stop_when located by bisection to this (needs FMU state)
    isolation: str = DEFAULT_ISOLATION  # "auto" | "process" | "none": for every FMU that does not say otherwise
    step_timeout_s: float | None = None  # wall time one FMI call may take [s]; None: no limit

    @property
    def rollback(self) -> bool:
        """The run saves the FMUs' states before every step (step control or exact events)."""
        return self.step_control is not None or self.event_tolerance_ns is not None

    @property
    def epoch_ns(self) -> int:
        """The epoch as Unix time in integer nanoseconds (MCAP log_time of t = 0)."""
        return unix_ns(self.epoch)

    @property
    def step_s(self) -> float:
        return self.step_ns / NS_PER_S

    @property
    def end_ns(self) -> int:
        """Where the run ends at the latest: ``stop`` or, without one (``stop_when`` only), the last time of the
        step grid whose log time, epoch + t, MCAP can hold (unsigned 64-bit ns: 2554-07-21T23:34:33Z)."""
        if self.stop_ns is not None:
            return self.stop_ns
        return self.start_ns + (MAX_LOG_TIME_NS - self.epoch_ns - self.start_ns) // self.step_ns * self.step_ns


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; runtime state lives in the execution, never here."""

    file: Path
    sources: tuple[Path, ...]
    simulation: Simulation
    fmus: Mapping[str, FmuInstance]
    connections: tuple[Connection, ...]
    events: tuple[Event, ...]
    record: Record
    sweep: Mapping[str, Any] = field(default_factory=dict)
    report: tuple[ReportLine, ...] = ()
    merged: Mapping[str, Any] = field(default_factory=dict)  # the merged TOML document, for the log
    origins: Mapping[str, tuple[str, str]] = field(default_factory=dict, compare=False, repr=False)
    triggered: tuple[TriggeredEvent, ...] = ()  # [[events]] with ``when`` instead of ``at``

    def place(self, key: str) -> tuple[str, str]:
        """(file, key) where the value at ``key`` of the merged document was written (``compose.Composed``)."""
        return place(self.origins, str(self.file), key)


# ----------------------------------------------------------------------------------------------- helpers


class ScheduleTooLong(ValueError):
    """The step multiples' common period exceeds ``MAX_SCHEDULE``; ``index``: the multiple that made it so."""

    def __init__(self, multiples: Iterable[int], index: int, period: int):
        self.multiples, self.index, self.period = list(multiples), index, period
        super().__init__(f"step multiples {self.multiples} have a common period of more than {period} steps; "
                         f"keep it at most {MAX_SCHEDULE}")


def schedule_period(multiples: Iterable[int]) -> int:
    """The common period lcm(step multiples) [macro steps]: the algorithms precompute which slaves step at k mod
    it. ``ScheduleTooLong`` (a ``ValueError``) as soon as the running lcm passes ``MAX_SCHEDULE``."""
    multiples = list(multiples)
    period = 1
    for i, multiple in enumerate(multiples):
        period = math.lcm(period, multiple)
        if period > MAX_SCHEDULE:
            raise ScheduleTooLong(multiples, i, period)
    return period


def key_prefixes(key: str) -> list[str]:
    """``fmus.a.parameters.x`` → [``fmus.a.parameters.x``, ``fmus.a.parameters``, ``fmus.a``, ``fmus``]; also
    cut at ``[``: ``connections[2].to`` → [..., ``connections[2]``, ``connections``]."""
    found = [key]
    for i in range(len(key) - 1, 0, -1):
        if key[i] in ".[":
            found.append(key[:i])
    return found


def place(origins: Mapping[str, tuple[str, str]], file: str, key: str) -> tuple[str, str]:
    """Where the value at ``key`` of a merged document was written: (file, key in that file), from ``origins``
    (``compose.Composed``); for a key no single file gave (a table merged from several, a missing key) ``file``
    (the scenario's) and ``key``."""
    for prefix in key_prefixes(key):
        origin = origins.get(prefix)
        if origin is not None:
            return origin[0], origin[1] + key[len(prefix):]
    return file, key


def effective_isolation(instance: FmuInstance, run_isolation: str) -> str:
    """An FMU's own ``isolation``, else "process" when it names an interpreter, else the run's policy ("auto" is
    decided per FMU by orchestrator/hosting.py, which never puts an FMU with a ``step_timeout`` in the master)."""
    return instance.isolation or ("process" if instance.python else run_isolation)


def error_signals(scenario: Scenario) -> list[SignalRef]:
    """The Real outputs that ``[simulation.step_control] signals`` names (the error test's, besides the
    connected outputs), in model-description order."""
    control = scenario.simulation.step_control
    if control is None or not control.signals:
        return []
    return [SignalRef(name, v.name) for name, instance in scenario.fmus.items()
            for v in instance.model.variables.values() if v.type == "Real" and v.causality == "output"
            and any(fnmatch.fnmatchcase(f"{name}.{v.name}", pattern) for pattern in control.signals)]


def recorded_signals(scenario: Scenario) -> dict[str, list[Variable]]:
    """Per FMU, the inputs and outputs matched by ``[record] signals``, in model-description order."""
    chosen: dict[str, list[Variable]] = {}
    for name, instance in scenario.fmus.items():
        chosen[name] = [
            var for var in instance.model.variables.values()
            if var.causality in ("output", "input")
            and any(fnmatch.fnmatchcase(f"{name}.{var.name}", pattern) for pattern in scenario.record.signals)
        ]
    return chosen
