"""Validation: the merged document of a scenario file (``compose.Composed``) in, a valid ``model.Scenario`` out.

``validate`` checks everything the run relies on later, so that a valid scenario runs: every value's type and
range (numbers that do not fit a 64-bit float or 32-bit FMI Integer, seconds beyond what 64-bit nanoseconds
hold), log times within MCAP's unsigned 64-bit nanoseconds from the epoch through the stop, a scenario name
short enough for the default log file name, step multiples whose common period the master can schedule, a
chunk size the MCAP writer can buffer, and FMU instance names that are not a topic the run writes itself
(``/events``). It collects *every* problem before anything runs (the fmpy ``ValidationError(problems)``
pattern), each placed where its value was written (``compose.Composed.place``). docs/orchestrator.md lists what
a user gets for each kind of bad input.
"""

from __future__ import annotations

import fnmatch
import math
import os
import re
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .archives import ArchiveError
from .compose import COMMAND_LINE, Composed, apply_overrides
from .errors import BuildError, Problem, ScenarioError, SpacecosimError, show
from .model import (
    ALGORITHMS,
    DEFAULT_EVENT_TOLERANCE_NS,
    DEFAULT_ISOLATION,
    EPOCH_PARAMETER,
    ERROR_TESTS,
    HOSTINGS,
    ISOLATIONS,
    MAX_LOG_TIME_NS,
    MAX_SCHEDULE,
    NS_PER_S,
    ON_NONFINITE,
    UNIX_EPOCH,
    Connection,
    Event,
    FmuInstance,
    FmuModel,
    Record,
    ReportLine,
    Scenario,
    ScheduleTooLong,
    SignalRef,
    Simulation,
    StepControl,
    TriggeredEvent,
    Value,
    Variable,
    effective_isolation,
    fmu_topic,
    format_epoch,
    reserved_topics,
    schedule_period,
    unix_ns,
)
from .modeldescription import read_fmu_model
from .resolver import Resolver
from .units import conversion, describe

MAX_SECONDS = MAX_LOG_TIME_NS / NS_PER_S  # any simulated time beyond this cannot be a log time
INT32 = (-(2**31), 2**31 - 1)
# the integer widths' ranges, by Variable.fmi_type
_BITS = (8, 16, 32, 64)
INTEGER_RANGES = ({"Integer": INT32} | {f"Int{bits}": (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) for bits in _BITS}
                  | {f"UInt{bits}": (0, 2**bits - 1) for bits in _BITS})
FLOAT32_MAX = 3.4028234663852886e38
# The default log file is "<name>-<YYYYmmddTHHMMSS>[-<n>].mcap" (execution.default_log_path): with a suffix of
# at most 26 bytes ("-20100301T000000-9999.mcap") a name of this many bytes fits a 255-byte file name.
NAME_MAX_BYTES = 255 - len("-20100301T000000-9999.mcap")
CHUNK_SIZE_BYTES = (1024, 64 * 1024 * 1024)  # the MCAP writer reserves a chunk's buffer at once

SIMULATION_KEYS = {"name", "epoch", "start", "stop", "stop_when", "step", "algorithm", "description", "on_nonfinite",
                   "step_control", "event_tolerance", "isolation", "step_timeout"}
STEP_CONTROL_KEYS = {"error_test", "tolerance", "absolute_tolerance", "min_step", "max_step", "log_rejected",
                     "signals", "peak_tolerance"}
FMU_KEYS = {"fmu", "step_multiple", "parameters", "isolation", "python", "step_timeout"}
RECORD_KEYS = {"every", "signals", "chunk_size_bytes", "compression"}
TOP_KEYS = {"base", "include", "simulation", "fmus", "connections", "events", "record", "sweep", "report"}


def _in_range(variable: Variable, value: int) -> bool:
    low, high = INTEGER_RANGES[variable.fmi_type]
    return low <= value <= high


def _fits(source: Variable, target: Variable) -> bool:
    """Every value of ``source`` is one of ``target`` (integers of FMI 3.0 widths; a Float64 rounds to a Float32
    as FMI 3.0 rounds it, to nearest)."""
    if source.type not in ("Integer", "Enumeration"):
        return True
    (low, high), (target_low, target_high) = INTEGER_RANGES[source.fmi_type], INTEGER_RANGES[target.fmi_type]
    return target_low <= low and high <= target_high


# ------------------------------------------------------------------------------------------------ checks


class Checker:
    """Collects problems while turning the merged document into a Scenario; each problem is placed where its
    value was written (``compose.Composed.place``)."""

    def __init__(self, file: Path, composed: Composed, problems: list[Problem], resolve: Resolver):
        self.file = str(file)
        self.composed = composed
        self.document = composed.document
        self.problems = problems
        self.resolve = resolve
        self.start_ns: int | None = None
        self.stop_ns: int | None = None
        self.step_ns: int | None = None
        self.triggered: list[TriggeredEvent] = []  # [[events]] with 'when', collected by events()

    def problem(self, key: str, message: str) -> None:
        file, placed = self.composed.place(self.file, key)
        self.problems.append(Problem(file, placed, message))

    def table(self, key: str) -> Mapping[str, Any]:
        """A top-level table, or {} with a problem when the key holds something else."""
        value = self.document.get(key, {})
        if isinstance(value, Mapping):
            return value
        self.problem(key, f"must be a table ([{key}]), got {type(value).__name__} {show(value)}")
        return {}

    def array_of_tables(self, key: str) -> list[Any]:
        """A top-level array of tables ([[key]]), or [] with a problem when the key holds something else."""
        value = self.document.get(key, [])
        if isinstance(value, list):
            return value
        self.problem(key, f"must be an array of tables ([[{key}]]), got {type(value).__name__} {show(value)}")
        return []

    def folder_of(self, key: str) -> Path:
        """The folder of the file that wrote ``key``: a relative path there is relative to that file."""
        file, _ = self.composed.place(self.file, key)
        return Path(file if file != COMMAND_LINE else self.file).parent

    def declared_fmus(self) -> Mapping[str, Any]:
        """The ``[fmus]`` table as written (empty when it is not a table)."""
        table = self.document.get("fmus", {})
        return table if isinstance(table, Mapping) else {}

    def unknown_keys(self, table: Mapping[str, Any], allowed: set[str], prefix: str) -> None:
        for key in sorted(set(table) - allowed):
            self.problem(f"{prefix}{key}", f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def seconds_to_ns(self, value: Any, key: str, positive: bool = False) -> int | None:
        """A time in seconds as integer nanoseconds, if it is a finite number that 64-bit log times can hold."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.problem(key, f"must be a number of seconds, got {show(value)}")
            return None
        if isinstance(value, float) and not math.isfinite(value):
            self.problem(key, f"must be a finite number of seconds, got {value!r}")
            return None
        if abs(value) > MAX_SECONDS:
            self.problem(key, f"{show(value)} s is beyond ±{MAX_SECONDS:.6g} s (584 years), the span that MCAP "
                         "log times (unsigned 64-bit nanoseconds) hold")
            return None
        ns = value * NS_PER_S if isinstance(value, int) else round(value * NS_PER_S)
        if positive and ns <= 0:
            self.problem(key, f"must be positive, got {show(value)}")
            return None
        return ns

    def whole_number(self, value: Any, key: str, low: int, high: int | None = None) -> int | None:
        """A whole number in [low, high], or None with a problem."""
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
            bound = f"≥ {low}" if high is None else f"from {low} to {high}"
            self.problem(key, f"must be a whole number {bound}, got {show(value)}")
            return None
        return value

    # -- [simulation]
    def simulation(self) -> Simulation | None:
        table = self.document.get("simulation")
        if not isinstance(table, Mapping):
            self.problem("simulation", "missing [simulation] table")
            return None
        self.unknown_keys(table, SIMULATION_KEYS, "simulation.")
        name = self.name(table.get("name"), "simulation.name")
        epoch = self.epoch(table.get("epoch", "2000-01-01T12:00:00Z"), "simulation.epoch")
        start_ns = self.seconds_to_ns(table.get("start", 0.0), "simulation.start")
        step_ns = None
        if "step" not in table:
            self.problem("simulation.step", "missing: the communication step in seconds")
        else:
            step_ns = self.seconds_to_ns(table["step"], "simulation.step", positive=True)
            if step_ns is not None and abs(step_ns - table["step"] * NS_PER_S) > 1e-3:
                self.problem("simulation.step", "must be a whole number of nanoseconds")
        stop_ns = None
        if "stop" in table:
            stop_ns = self.seconds_to_ns(table["stop"], "simulation.stop")
            if stop_ns is not None and start_ns is not None and stop_ns <= start_ns:
                self.problem("simulation.stop", f"must be after the start ({start_ns / NS_PER_S:g} s)")
            elif stop_ns is not None and start_ns is not None and step_ns and (stop_ns - start_ns) % step_ns:
                self.problem("simulation.stop", f"stop − start = {(stop_ns - start_ns) / NS_PER_S:g} s is not a "
                             f"whole number of steps of {step_ns / NS_PER_S:g} s")
        stop_when = None
        if "stop_when" in table:
            stop_when = self.signal_ref(table["stop_when"], "simulation.stop_when")
        if "stop" not in table and "stop_when" not in table:
            self.problem("simulation.stop", "missing: give stop (s), stop_when (a Boolean output) or both")
        algorithm = table.get("algorithm", "jacobi")
        if not isinstance(algorithm, str) or algorithm not in ALGORITHMS:
            self.problem("simulation.algorithm", f"unknown algorithm {show(algorithm)}; known: {', '.join(ALGORITHMS)}")
        on_nonfinite = table.get("on_nonfinite", "warn")
        if not isinstance(on_nonfinite, str) or on_nonfinite not in ON_NONFINITE:
            self.problem("simulation.on_nonfinite",
                         f"must be one of {', '.join(ON_NONFINITE)}, got {show(on_nonfinite)}")
        description = table.get("description", "")
        if not isinstance(description, str):
            self.problem("simulation.description", f"must be text, got {type(description).__name__}")
            description = ""
        if epoch is not None:
            self.log_time_range(epoch, start_ns, stop_ns, step_ns)
        isolation = self.isolation(table.get("isolation", DEFAULT_ISOLATION), "simulation.isolation", ISOLATIONS)
        step_timeout_s = self.step_timeout(table.get("step_timeout"), "simulation.step_timeout")
        self.start_ns, self.stop_ns, self.step_ns = start_ns, stop_ns, step_ns  # also for later checks
        if None in (name, epoch, start_ns, step_ns):
            return None
        step_control, event_tolerance_ns = self.rollback_options(table, step_ns, stop_when)
        return Simulation(name, epoch, start_ns, stop_ns, stop_when, step_ns, algorithm, description, on_nonfinite,
                          step_control, event_tolerance_ns, isolation or DEFAULT_ISOLATION, step_timeout_s)

    def rollback_options(self, table: Mapping[str, Any], step_ns: int,
                         stop_when: SignalRef | None) -> tuple[StepControl | None, int | None]:
        """``[simulation.step_control]`` and ``event_tolerance`` (docs/orchestrator.md, "Step control")."""
        control = None
        spec = table.get("step_control")
        if spec is not None:
            if not isinstance(spec, Mapping):
                self.problem("simulation.step_control", "must be a table (tolerance, min_step, max_step)")
            else:
                control = self.step_control(spec, step_ns)
        tolerance_ns = None
        if "event_tolerance" in table:
            tolerance_ns = self.seconds_to_ns(table["event_tolerance"], "simulation.event_tolerance", positive=True)
        elif control is not None and stop_when is not None:
            tolerance_ns = DEFAULT_EVENT_TOLERANCE_NS
        return control, tolerance_ns

    def step_control(self, spec: Mapping[str, Any], step_ns: int) -> StepControl | None:
        prefix = "simulation.step_control."
        self.unknown_keys(spec, STEP_CONTROL_KEYS, prefix)
        tolerance = spec.get("tolerance")
        if isinstance(tolerance, bool) or not isinstance(tolerance, int | float) or not 0 < tolerance < 1:
            self.problem(f"{prefix}tolerance", f"missing or not a relative tolerance in (0, 1): {show(tolerance)}")
            tolerance = None
        absolute = spec.get("absolute_tolerance", tolerance)
        if absolute is not None and (isinstance(absolute, bool) or not isinstance(absolute, int | float)
                                     or not 0 < absolute < math.inf):
            self.problem(f"{prefix}absolute_tolerance", f"must be a positive number, got {show(absolute)}")
            absolute = None
        low = self.seconds_to_ns(spec.get("min_step", step_ns / NS_PER_S / 1000), f"{prefix}min_step", positive=True)
        high = self.seconds_to_ns(spec.get("max_step", step_ns / NS_PER_S * 1000), f"{prefix}max_step", positive=True)
        if low is not None and high is not None and not low <= step_ns <= high:
            self.problem(prefix.rstrip("."), f"needs min_step ≤ step ≤ max_step, got {low / NS_PER_S:g} s, "
                         f"{step_ns / NS_PER_S:g} s, {high / NS_PER_S:g} s")
            return None
        if low is not None and low < 2:
            self.problem(f"{prefix}min_step", "must be at least 2 ns (a step is halved)")
            return None
        log_rejected = spec.get("log_rejected", False)
        if not isinstance(log_rejected, bool):
            self.problem(f"{prefix}log_rejected", f"must be true or false, got {show(log_rejected)}")
        signals = spec.get("signals", [])
        if not isinstance(signals, list) or not all(isinstance(p, str) for p in signals):
            self.problem(f"{prefix}signals", f"must be a list of glob patterns (\"tps.heat_*\"), got {show(signals)}")
            signals = []
        error_test = spec.get("error_test", ERROR_TESTS[0])
        if error_test not in ERROR_TESTS:
            self.problem(f"{prefix}error_test", f"must be one of {', '.join(map(repr, ERROR_TESTS))}, "
                         f"got {show(error_test)}")
            return None
        peak = spec.get("peak_tolerance")
        if peak is not None:
            if isinstance(peak, bool) or not isinstance(peak, int | float) or not 0 < peak < 1:
                self.problem(f"{prefix}peak_tolerance", f"must be a relative tolerance in (0, 1), got {show(peak)}")
                return None
            if error_test != "bounded-difference":
                self.problem(f"{prefix}peak_tolerance",
                             f"needs error_test = \"bounded-difference\", got {show(error_test)}")
                return None
        if None in (tolerance, absolute, low, high):
            return None
        return StepControl(float(tolerance), float(absolute), low, high, bool(log_rejected), tuple(signals),
                           error_test, None if peak is None else float(peak))

    def name(self, value: Any, key: str) -> str | None:
        """The scenario name: it names the default log file ``<name>-<UTC stamp>.mcap``."""
        if not isinstance(value, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", value):
            self.problem(key, f"must be a name of letters, digits, '-', '_' or '.', got {show(value)}")
            return None
        if len(value) > NAME_MAX_BYTES:
            self.problem(key, f"{len(value)} characters: at most {NAME_MAX_BYTES}, so that the default log file "
                         f"name '<name>-<UTC stamp>.mcap' fits the 255 bytes a file name may have")
            return None
        return value

    # -- isolation (simulation and fmus)
    def isolation(self, value: Any, key: str, known: Sequence[str] = HOSTINGS) -> str | None:
        if value is None or (isinstance(value, str) and value in known):
            return value
        self.problem(key, f"must be one of {', '.join(repr(i) for i in known)}, got {show(value)}")
        return None

    def step_timeout(self, value: Any, key: str) -> float | None:
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            self.problem(key, f"must be a positive number of seconds, got {show(value)}")
            return None
        return float(value)

    def interpreter(self, value: Any, key: str) -> str | None:
        """An interpreter given by path (relative to the scenario file) or by a name on PATH."""
        if not isinstance(value, str) or not value:
            self.problem(key, f"must be the path of a Python interpreter, got {show(value)}")
            return None
        if os.sep in value or value.startswith("."):
            path = Path(self.file).parent / Path(value).expanduser()
            found = str(path.absolute()) if path.is_file() and os.access(path, os.X_OK) else None
        else:
            found = shutil.which(value)
        if found is None:
            self.problem(key, f"no executable Python interpreter at {value!r}")
        return found

    def check_isolation(self, simulation: Simulation | None, fmus: Mapping[str, FmuInstance]) -> None:
        """An FMU hosted in the master's process cannot have another interpreter nor be stopped in time."""
        run_isolation = simulation.isolation if simulation is not None else DEFAULT_ISOLATION
        run_timeout = simulation.step_timeout_s if simulation is not None else None
        cannot_stop = "an FMU in the master's process cannot be stopped"
        inline = []
        for name, instance in fmus.items():
            if effective_isolation(instance, run_isolation) != "none":
                continue
            if instance.python:
                self.problem(f"fmus.{name}.python", "another interpreter needs isolation = \"process\"")
            if instance.step_timeout_s is not None:
                self.problem(f"fmus.{name}.step_timeout", f"needs isolation = \"process\" ({cannot_stop})")
            elif run_timeout is not None and instance.isolation:
                self.problem(f"fmus.{name}.isolation", f"\"none\" cannot keep simulation.step_timeout ({cannot_stop})")
            elif run_timeout is not None:
                inline.append(name)
        if inline:
            self.problem("simulation.step_timeout", f"needs isolation = \"process\" ({cannot_stop}: "
                         f"{', '.join(inline)})")

    def epoch(self, value: Any, key: str) -> datetime | None:
        if isinstance(value, datetime):
            parsed = value
        elif isinstance(value, str):
            try:
                parsed = datetime.fromisoformat(value.replace("Z", "+00:00"))
            except ValueError:
                self.problem(key, f"not an ISO 8601 date and time: {show(value)} (e.g. \"2010-03-01T00:00:00Z\")")
                return None
        else:
            self.problem(key, f"must be a date and time such as \"2010-03-01T00:00:00Z\", got {show(value)}")
            return None
        if parsed.tzinfo is None:
            parsed = parsed.replace(tzinfo=UTC)
        try:
            parsed = parsed.astimezone(UTC)
        except OverflowError:  # 0001-01-01T00:00:00+05:00 is in year 0 in UTC
            self.problem(key, f"{show(value)} lies outside the calendar (years 1 to 9999) in UTC")
            return None
        if parsed < UNIX_EPOCH:
            self.problem(key, f"{show(value)} is before 1970-01-01: MCAP log times (Unix time) cannot hold it")
            return None
        if unix_ns(parsed) > MAX_LOG_TIME_NS:
            self.problem(key, f"{show(value)} is after 2554-07-21T23:34:33Z, the last time that MCAP log times "
                         "(unsigned 64-bit nanoseconds) hold")
            return None
        return parsed

    def log_time_range(self, epoch: datetime, start_ns: int | None, stop_ns: int | None,
                       step_ns: int | None) -> None:
        """Every message's log time, epoch + simulated time, must be an unsigned 64-bit count of nanoseconds.
        Without a stop the run ends at the last step whose log time fits (``Simulation.end_ns``): the first
        step at least must."""
        epoch_ns = unix_ns(epoch)
        if stop_ns is None and start_ns is not None and step_ns and epoch_ns + start_ns >= 0 and (
                epoch_ns + start_ns + step_ns > MAX_LOG_TIME_NS):
            self.problem("simulation.stop_when", "without a stop the run ends at the last step whose log time "
                         "MCAP can hold (2554-07-21T23:34:33Z), and its first step would already end after it")
        if start_ns is not None and epoch_ns + start_ns < 0:
            self.problem("simulation.start", f"the run would start {(-epoch_ns - start_ns) / NS_PER_S:g} s before "
                         "1970-01-01 (epoch + start < 0): MCAP log times (Unix time) cannot hold it")
        if stop_ns is not None and epoch_ns + stop_ns > MAX_LOG_TIME_NS:
            self.problem("simulation.stop", "the run would end after 2554-07-21T23:34:33Z (epoch + stop), the "
                         "last time that MCAP log times (unsigned 64-bit nanoseconds) hold")

    def signal_ref(self, text: Any, key: str) -> SignalRef | None:
        if not isinstance(text, str) or text.count(".") < 1:
            self.problem(key, f"must be \"<fmu>.<variable>\", got {show(text)}")
            return None
        fmu, variable = text.split(".", 1)
        return SignalRef(fmu, variable)

    # -- [fmus.*]
    def fmus(self) -> dict[str, FmuInstance]:
        table = self.document.get("fmus")
        if not isinstance(table, Mapping) or not table:
            what = "" if table is None or isinstance(table, Mapping) else f" (got {type(table).__name__})"
            self.problem("fmus", f"no FMUs{what}: add at least one [fmus.<name>] table")
            return {}
        instances = {}
        for name, spec in table.items():
            prefix = f"fmus.{name}"
            if not isinstance(spec, Mapping):
                self.problem(prefix, "must be a table")
                continue
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                self.problem(prefix, "an FMU instance name is letters, digits and '_' (it names an MCAP topic)")
            elif fmu_topic(name) in reserved_topics():
                self.problem(prefix, f"'{name}' is reserved: the run writes its own topic {fmu_topic(name)}")
            self.unknown_keys(spec, FMU_KEYS, f"{prefix}.")
            model = self.fmu_model(spec.get("fmu"), f"{prefix}.fmu")
            multiple = self.step_multiple(spec.get("step_multiple", 1), f"{prefix}.step_multiple")
            parameters = spec.get("parameters", {})
            if not isinstance(parameters, Mapping):
                self.problem(f"{prefix}.parameters", "must be a table")
                parameters = {}
            isolation = self.isolation(spec.get("isolation"), f"{prefix}.isolation")
            python = self.interpreter(spec["python"], f"{prefix}.python") if "python" in spec else None
            step_timeout_s = self.step_timeout(spec.get("step_timeout"), f"{prefix}.step_timeout")
            if model is not None:
                for pname, value in parameters.items():
                    self.check_settable(model, pname, value, f"{prefix}.parameters.{pname}", at_start=True)
                instances[name] = FmuInstance(name, str(spec.get("fmu")), model, multiple, dict(parameters),
                                              isolation, python, step_timeout_s)
        self.check_schedule(instances)
        return instances

    def step_multiple(self, multiple: Any, key: str) -> int:
        step_ns, start_ns, stop_ns = self.step_ns, self.start_ns, self.stop_ns
        if self.whole_number(multiple, key, 1) is None:
            return 1
        if (step_ns and start_ns is not None and stop_ns is not None and (stop_ns - start_ns) % step_ns == 0
                and (stop_ns - start_ns) % (multiple * step_ns)):
            self.problem(key, f"{show(multiple)} steps of {step_ns / NS_PER_S:g} s do not divide the run of "
                         f"{(stop_ns - start_ns) / NS_PER_S:g} s")
        return multiple

    def check_schedule(self, instances: Mapping[str, FmuInstance]) -> None:
        """The master precomputes which FMUs step at k mod lcm(step multiples): that period must be schedulable
        (``model.schedule_period``, the algorithms' own)."""
        try:
            schedule_period(instance.step_multiple for instance in instances.values())
        except ScheduleTooLong as exc:
            name = list(instances)[exc.index]
            multiples = ", ".join(f"{n} {i.step_multiple}" for n, i in instances.items())
            self.problem(f"fmus.{name}.step_multiple", f"the step multiples ({multiples}) repeat only every "
                         f"{show(exc.period)} steps (their least common multiple); the master schedules at most "
                         f"{MAX_SCHEDULE}")

    def fmu_model(self, reference: Any, key: str) -> FmuModel | None:
        if not isinstance(reference, str) or not reference:
            self.problem(key, "missing: a built-in FMU name or a path to an .fmu file")
            return None
        try:
            path = self.resolve(reference, self.folder_of(key))
        except BuildError as exc:
            self.problem(key, f"could not build {reference!r}: {exc}")
            return None
        except SpacecosimError as exc:
            self.problem(key, str(exc))
            return None
        try:
            return read_fmu_model(path)
        except ArchiveError as exc:
            self.problem(key, f"the FMU {show(reference)} cannot be used: {'; '.join(exc.problems)}")
        except Exception as exc:  # a broken file: report, do not crash the validation
            self.problem(key, f"cannot read {show(reference)} as an FMI 2.0 or 3.0 co-simulation FMU: {exc}")
        return None

    def check_settable(self, model: FmuModel, name: str, value: Any, key: str, at_start: bool) -> None:
        variable = model.variables.get(name)
        if variable is None and name in model.unsupported:
            self.problem(key, f"'{name}' of {model.model_name} is {model.unsupported[name]}")
            return
        if variable is None:
            close = fnmatch.filter(model.variables, f"*{name[:4]}*")[:3]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            self.problem(key, f"{model.model_name} has no variable {show(name)}{hint}")
            return
        if at_start:
            allowed = variable.causality in ("parameter", "input") and variable.variability != "constant"
            why = "only parameters and inputs can be given values"
        else:
            allowed = variable.causality == "input" or (
                variable.causality == "parameter" and variable.variability == "tunable")
            why = "only inputs and tunable parameters can change during a run"
        if not allowed:
            self.problem(key, f"'{name}' is {variable.variability} {variable.causality}: {why}")
        self.check_type(variable, value, key)

    def check_type(self, variable: Variable, value: Any, key: str) -> None:
        ok = {
            "Real": isinstance(value, int | float) and not isinstance(value, bool),
            "Integer": isinstance(value, int) and not isinstance(value, bool),
            "Enumeration": isinstance(value, int) and not isinstance(value, bool),
            "Boolean": isinstance(value, bool),
            "String": isinstance(value, str),
        }.get(variable.type, False)
        if not ok:
            self.problem(key, f"'{variable.name}' is {variable.type}, got {type(value).__name__} {show(value)}")
        elif variable.type == "Real" and isinstance(value, int) and abs(value) > _LARGEST_DOUBLE:
            self.problem(key, f"'{variable.name}' is a 64-bit FMI Real: {show(value)} is beyond its range")
        elif variable.type == "Real" and not math.isfinite(value):
            self.problem(key, f"'{variable.name}' must be a finite number, got {value!r}")
        elif variable.fmi_type == "Float32" and abs(value) > FLOAT32_MAX:
            self.problem(key, f"'{variable.name}' is a Float32: {show(value)} is out of its range")
        elif variable.type in ("Integer", "Enumeration") and not _in_range(variable, value):
            width = "a 32-bit FMI Integer" if variable.fmi_type == "Integer" else f"an {variable.fmi_type}"
            self.problem(key, f"'{variable.name}' is {width}: {show(value)} is out of range")
        elif variable.type == "String" and "\0" in value:
            self.problem(key, f"'{variable.name}' is an FMI String, which ends at a NUL character: {show(value)}")

    def variable(self, ref: SignalRef | None, fmus: Mapping[str, FmuInstance], key: str) -> Variable | None:
        if ref is None:
            return None
        instance = fmus.get(ref.fmu)
        if instance is None:
            if ref.fmu not in self.declared_fmus():
                self.problem(key, f"no FMU named {show(ref.fmu)} in the scenario")
            return None
        variable = instance.model.variables.get(ref.variable)
        if variable is None:
            why = instance.model.unsupported.get(ref.variable)
            self.problem(key, f"FMU '{ref.fmu}' ({instance.model.model_name}) " + (
                f"has no variable {show(ref.variable)}" if why is None else f"variable {show(ref.variable)} is {why}"))
        return variable

    # -- [[connections]]
    def connections(self, fmus: Mapping[str, FmuInstance]) -> list[Connection]:
        entries = self.array_of_tables("connections")
        connections, targets = [], {}
        for i, entry in enumerate(entries):
            prefix = f"connections[{i}]"
            if not isinstance(entry, Mapping) or "from" not in entry or "to" not in entry:
                self.problem(prefix, "needs 'from' and 'to' (\"<fmu>.<variable>\")")
                continue
            self.unknown_keys(entry, {"from", "to", "factor", "offset"}, f"{prefix}.")
            source = self.signal_ref(entry["from"], f"{prefix}.from")
            target = self.signal_ref(entry["to"], f"{prefix}.to")
            sv = self.variable(source, fmus, f"{prefix}.from")
            tv = self.variable(target, fmus, f"{prefix}.to")
            if sv is not None and sv.causality != "output":
                self.problem(f"{prefix}.from", f"'{source}' is a {sv.causality}, not an output")
            if tv is not None and tv.causality != "input":
                self.problem(f"{prefix}.to", f"'{target}' is a {tv.causality}, not an input")
            factor, offset = 1.0, 0.0
            if sv is not None and tv is not None:
                if sv.type != tv.type:
                    self.problem(prefix, f"type mismatch: '{source}' is {sv.type}, '{target}' is {tv.type}")
                elif not _fits(sv, tv):
                    self.problem(prefix, f"'{source}' is {sv.fmi_type}, '{target}' is {tv.fmi_type}: not every "
                                 f"value of the output fits the input")
                elif "factor" in entry or "offset" in entry:
                    factor, offset = self.linear_transformation(entry, sv, prefix)
                elif sv.unit and tv.unit and sv.unit != tv.unit:
                    factor, offset = self.unit_conversion(sv, tv, source, target, prefix)
            if target is not None:
                if str(target) in targets:
                    self.problem(f"{prefix}.to", f"'{target}' is already connected by {targets[str(target)]}")
                else:
                    targets[str(target)] = prefix
            if source and target and sv and tv:
                connections.append(Connection(source, target, factor, offset))
        return connections

    def linear_transformation(self, entry: Mapping[str, Any], source: Variable, prefix: str) -> tuple[float, float]:
        """``factor``/``offset`` given in the scenario: target = factor·source + offset (Reals only; the units
        are then the user's business)."""
        values = []
        for key, default in (("factor", 1.0), ("offset", 0.0)):
            value = entry.get(key, default)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                self.problem(f"{prefix}.{key}", f"must be a finite number, got {show(value)}")
                value = default
            values.append(float(value))
        if source.type != "Real":
            self.problem(prefix, f"factor and offset apply to Reals; '{source.name}' is {source.type}")
        return values[0], values[1]

    def unit_conversion(self, sv: Variable, tv: Variable, source: SignalRef, target: SignalRef,
                        prefix: str) -> tuple[float, float]:
        """The conversion between two different units (orchestrator/units.py), or a problem."""
        if sv.si is None or tv.si is None:
            unknown = sv.unit if sv.si is None else tv.unit
            self.problem(prefix, f"unit mismatch: '{source}' is in {sv.unit}, '{target}' in {tv.unit} "
                         f"({unknown!r} has no SI definition, so they cannot be converted)")
            return 1.0, 0.0
        converted = conversion(sv.si, tv.si)
        if converted is None:
            self.problem(prefix, f"incompatible units: '{source}' is in {sv.unit} ({describe(sv.si[2])}), "
                         f"'{target}' in {tv.unit} ({describe(tv.si[2])})")
            return 1.0, 0.0
        return converted

    # -- [[events]]
    def events(self, fmus: Mapping[str, FmuInstance], connections: Sequence[Connection] = ()) -> list[Event]:
        targets = {str(c.target): i for i, c in enumerate(connections)}
        events = []
        for i, entry in enumerate(self.array_of_tables("events")):
            prefix = f"events[{i}]"
            if (not isinstance(entry, Mapping) or ("at" in entry) == ("when" in entry)
                    or not isinstance(entry.get("set"), Mapping)):
                self.problem(prefix, "needs 'at' (s) or 'when' (\"<fmu>.<Boolean output>\"), and 'set' (a table of "
                             "\"<fmu>.<variable>\" = value)")
                continue
            self.unknown_keys(entry, {"at", "when", "set"}, f"{prefix}.")
            when = self.trigger(entry["when"], fmus, f"{prefix}.when") if "when" in entry else None
            at_ns = self.seconds_to_ns(entry["at"], f"{prefix}.at") if "at" in entry else None
            start_ns, stop_ns, step_ns = self.start_ns, self.stop_ns, self.step_ns
            if at_ns is not None and start_ns is not None and step_ns:
                if at_ns < start_ns or (stop_ns is not None and at_ns >= stop_ns):
                    self.problem(f"{prefix}.at", "must lie within the run (start ≤ at < stop)")
                elif (at_ns - start_ns) % step_ns:
                    self.problem(f"{prefix}.at",
                                 f"must lie on the communication grid (steps of {step_ns / NS_PER_S:g} s)")
            changes = []
            for text, value in entry["set"].items():
                key = f"{prefix}.set.{text}"
                ref = self.signal_ref(text, key)
                if ref is None:
                    continue
                instance = fmus.get(ref.fmu)
                if instance is None:
                    self.variable(ref, fmus, key)
                    continue
                self.check_settable(instance.model, ref.variable, value, key, at_start=False)
                if str(ref) in targets:
                    self.problem(key, f"'{ref}' is connected by connections[{targets[str(ref)]}]: the connection "
                                 "sets it at every step, so an event cannot change it")
                changes.append((ref, value))
            if at_ns is not None:
                events.append(Event(at_ns, tuple(changes)))
            elif when is not None:
                self.triggered.append(TriggeredEvent(when, tuple(changes)))
        return sorted(events, key=lambda e: e.at_ns)

    def trigger(self, text: Any, fmus: Mapping[str, FmuInstance], key: str) -> SignalRef | None:
        """``when``: a Boolean output."""
        ref = self.signal_ref(text, key)
        variable = self.variable(ref, fmus, key) if ref is not None else None
        if variable is not None and (variable.type != "Boolean" or variable.causality != "output"):
            self.problem(key, f"'{ref}' must be a Boolean output, it is a {variable.type} {variable.causality}")
            return None
        return ref if variable is not None else None

    # -- [record]
    def record(self, fmus: Mapping[str, FmuInstance]) -> Record:
        table = self.table("record")
        self.unknown_keys(table, RECORD_KEYS, "record.")
        every = self.whole_number(table.get("every", 1), "record.every", 1) or 1
        signals = table.get("signals", ["*"])
        if isinstance(signals, str):
            signals = [signals]
        if not isinstance(signals, list):
            self.problem("record.signals", f"must be a list of glob patterns, got {type(signals).__name__}")
            signals = []
        names = [f"{f}.{v}" for f, inst in fmus.items() for v, var in inst.model.variables.items()
                 if var.causality in ("output", "input")]
        for i, pattern in enumerate(signals):
            if not isinstance(pattern, str):
                self.problem(f"record.signals[{i}]", "must be a glob pattern string")
            elif fmus and len(fmus) == len(self.declared_fmus()) and not fnmatch.filter(names, pattern):
                self.problem(f"record.signals[{i}]", f"pattern {show(pattern)} matches no input or output")
        compression = table.get("compression", "zstd")
        if not isinstance(compression, str) or compression not in ("zstd", "lz4", "none"):
            self.problem("record.compression", f"must be zstd, lz4 or none, got {show(compression)}")
            compression = "zstd"
        low, high = CHUNK_SIZE_BYTES
        chunk = self.whole_number(table.get("chunk_size_bytes", 256 * 1024), "record.chunk_size_bytes", low, high)
        return Record(every, tuple(s for s in signals if isinstance(s, str)), chunk or 256 * 1024, compression)

    # -- [[report]]
    def report(self, fmus: Mapping[str, FmuInstance]) -> list[ReportLine]:
        lines = []
        for i, entry in enumerate(self.array_of_tables("report")):
            key = f"report[{i}]"
            if not isinstance(entry, Mapping) or "signal" not in entry:
                self.problem(key, "needs 'signal' (\"<fmu>.<output>\"), optional 'label' and 'format' (e.g. \".1f\")")
                continue
            self.unknown_keys(entry, {"label", "signal", "format"}, f"{key}.")
            ref = self.signal_ref(entry["signal"], f"{key}.signal")
            variable = self.variable(ref, fmus, f"{key}.signal")
            if variable is not None and variable.causality != "output":
                self.problem(f"{key}.signal", f"'{ref}' is a {variable.causality}, not an output")
            fmt = entry.get("format", "")
            if not isinstance(fmt, str) or any(int(n) > MAX_FORMAT_WIDTH for n in re.findall(r"\d+", fmt)):
                self.problem(f"{key}.format", f"must be a Python format specification (widths and precisions up "
                             f"to {MAX_FORMAT_WIDTH}), got {show(fmt)}")
                continue
            try:
                format(1.0 if variable is None or variable.type == "Real" else 1, fmt)
            except (ValueError, TypeError):
                self.problem(f"{key}.format", f"not a Python format specification: {show(fmt)}")
            label = entry.get("label", str(ref))
            if not isinstance(label, str):
                self.problem(f"{key}.label", f"must be text, got {type(label).__name__}")
            elif ref is not None and variable is not None:
                unit = f" {variable.unit}" if variable.unit and variable.unit != "1" else ""
                lines.append(ReportLine(label + (f" [{unit.strip()}]" if unit else ""), ref, fmt))
        return lines


MAX_FORMAT_WIDTH = 100  # a report's format "{:>100000000}" would build a 100 MB line
_LARGEST_DOUBLE = 1.7976931348623157e308


def validate(path: Path, composed: Composed, problems: list[Problem], resolve: Resolver,
             overrides: Mapping[str, Value] | None = None) -> Scenario:
    """The scenario of the composed document of ``path`` with ``overrides`` applied (``--set``); raise
    ``ScenarioError`` listing every problem found (``problems``: those found so far, while composing)."""
    checker = Checker(path, composed, problems, resolve)
    checker.unknown_keys(composed.document, TOP_KEYS, "")
    apply_overrides(composed, overrides or {}, problems)
    sim = checker.simulation()
    fmus = checker.fmus()
    checker.check_isolation(sim, fmus)
    if sim is not None and sim.stop_when is not None:
        variable = checker.variable(sim.stop_when, fmus, "simulation.stop_when")
        if variable is not None and (variable.type != "Boolean" or variable.causality != "output"):
            checker.problem("simulation.stop_when", f"'{sim.stop_when}' must be a Boolean output, it is a "
                            f"{variable.type} {variable.causality}")
    if sim is not None:
        fmus = {name: _with_epoch(instance, sim.epoch) for name, instance in fmus.items()}
        _check_rollback(checker, sim, fmus)
    connections = checker.connections(fmus)
    events = checker.events(fmus, connections)
    record = checker.record(fmus)
    report = checker.report(fmus)
    sweep = checker.table("sweep")
    if problems or sim is None:
        raise ScenarioError(problems)
    return Scenario(path.resolve(), tuple(dict.fromkeys(composed.files)), sim, fmus, tuple(connections),
                    tuple(events), record, dict(sweep), tuple(report), composed.document, composed.origins,
                    tuple(checker.triggered))


def _check_rollback(checker: Checker, sim: Simulation, fmus: Mapping[str, FmuInstance]) -> None:
    """Step control and exact events roll FMUs back: each must save its state and step at every step."""
    if not sim.rollback:
        return
    why = "step control ([simulation.step_control])" if sim.step_control else "exact events (event_tolerance)"
    if sim.step_control is not None:
        for i, pattern in enumerate(sim.step_control.signals):
            if not any(fnmatch.fnmatchcase(f"{name}.{v.name}", pattern) for name, instance in fmus.items()
                       for v in instance.model.variables.values() if v.type == "Real" and v.causality == "output"):
                checker.problem(f"simulation.step_control.signals[{i}]", f"{pattern!r} matches no Real output")
    for name, instance in fmus.items():
        if not instance.model.can_get_and_set_state:
            checker.problem(f"fmus.{name}.fmu", f"{why} rolls FMUs back, but FMU '{name}' "
                            f"({instance.model.model_name}) cannot save its state (canGetAndSetFMUstate is false)")
        if instance.step_multiple != 1:
            checker.problem(f"fmus.{name}.step_multiple", f"{why} steps every FMU at every step: a step multiple "
                            f"of {instance.step_multiple} is not supported with it")


def _with_epoch(instance: FmuInstance, epoch: datetime) -> FmuInstance:
    """Give an FMU's String parameter ``epoch_utc`` the scenario epoch unless the scenario sets it."""
    variable = instance.model.variables.get(EPOCH_PARAMETER)
    if variable is None or variable.type != "String" or EPOCH_PARAMETER in instance.parameters:
        return instance
    return replace(instance, parameters={**instance.parameters, EPOCH_PARAMETER: format_epoch(epoch)})
