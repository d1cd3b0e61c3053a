"""The layout of a spacecosim MCAP log, shared by the writer (``recorder``) and the reader (``replay.reader``).

One place says what a log holds (docs/logs.md): the topic and schema names, the events channel's message
schema, the ROS 1 schema of an FMU's channel (``signal_schema``), the names of checkpoint attachments, the
channel metadata ``signals`` and the metadata records — the run (``spacecosim``), one per FMU
(``fmu.<name>``), ``connections``, ``events`` and the ``provenance`` of the numerics — as dataclasses with
``to_metadata()`` (the MCAP metadata map, every value a string) and ``from_metadata()`` (its inverse; a value
that is missing or malformed raises ``LogFormatError`` naming the record and the key, never a ``KeyError`` or
``ValueError``).

Times are integer nanoseconds: ``log_time`` is Unix time (scenario epoch + simulated time); the run's start,
stop and step and the events' times are simulated times. Logs of format 1 (before ``log_format`` was written)
stored them as float seconds (``start_s``, ``stop_s``, ``step_s``, ``at_s``); they are still read, rounded to
the nearest nanosecond, which gives back the integer the writer started from for every step of up to 2^53 ns
(104 days).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, ClassVar

from .errors import LogFormatError
from .model import (  # noqa: F401 - the topics and UTC format are the log format's, kept in the model for
    EVENTS_TOPIC,  # validation (which checks instance names against them) without this module's records
    NS_PER_S,
    Variable,
    fmu_topic,
    format_epoch,
    reserved_topics,
    unix_ns,
)

LOG_FORMAT = 2  # 1: times as float seconds (no ``log_format`` key); 2: integer nanoseconds

# ----------------------------------------------------------------------------------------------- channels
EVENTS_SCHEMA = "foxglove.Log"  # Foxglove's Log panel reads it
SCHEMA_PREFIX = "spacecosim/"  # an FMU channel's schema: ROS-style type name "spacecosim/<fmu>"
FMU_MESSAGE_ENCODING = "ros1"
FMU_SCHEMA_ENCODING = "ros1msg"
SIGNALS_KEY = "signals"  # channel metadata of an FMU channel: the JSON table of its fields
LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
EVENTS_MESSAGE_SCHEMA = {
    "title": EVENTS_SCHEMA,
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
        "sim_time_s": {"type": "number", "description": "simulated time [s]"},
    },
}

# ----------------------------------------------------------------------------------------------- FMU messages
# FMI type (Variable.fmi_type: FMI 2.0's, and FMI 3.0's at their own width) -> ROS 1 field type (the recorder writes
# a message's fields in recorder.FIELD_ORDER of their kinds).
ROS1_TYPE = {"Real": "float64", "Integer": "int32", "Boolean": "bool", "String": "string",
             **{t: t.lower() for t in ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                                       "Int64", "UInt64")}}
_FIELD = re.compile(r"[^A-Za-z0-9_]")


def field_names(names: Sequence[str]) -> list[str]:
    """ROS 1 field names for FMU variable names: letters, digits and '_' starting with a letter, unique.

    spacecosim's own variables keep their names; others (``body.r[1]``, ``der(x)``) get '_' for what ROS does
    not allow and a number when two would clash. The channel metadata maps them back.
    """
    fields: list[str] = []
    taken = {"sim_time_s"}
    for name in names:
        candidate = _FIELD.sub("_", name).strip("_") or "signal"
        if not candidate[0].isalpha():
            candidate = f"v_{candidate}"
        unique, n = candidate, 1
        while unique in taken:
            n += 1
            unique = f"{candidate}_{n}"
        taken.add(unique)
        fields.append(unique)
    return fields


def signal_schema(fmu: str, variables: Sequence[Variable]) -> str:
    """The ``ros1msg`` schema of one FMU's channel (``variables`` in message order)."""
    lines = [f"# spacecosim: the recorded signals of FMU instance '{fmu}', one message per recorded step.",
             "# Field names are the FMU's variable names; the unit of each is in its name and its comment.",
             "float64 sim_time_s  # simulated time since the scenario epoch [s]"]
    for variable, name in zip(variables, field_names([v.name for v in variables]), strict=True):
        ros_type = ROS1_TYPE[variable.fmi_type]
        note = " ".join(variable.description.split())
        unit = f" [{variable.unit}]" if variable.unit and not note.endswith("]") else ""
        lines.append(f"{ros_type} {name}  # {variable.causality}: {note}{unit}".rstrip())
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------- records
RUN_METADATA = "spacecosim"
FMU_METADATA_PREFIX = "fmu."
CONNECTIONS_METADATA = "connections"
EVENTS_METADATA = "events"
PROVENANCE_METADATA = "provenance"
# A checkpoint (orchestrator/checkpoint.py) is an attachment "checkpoint/<t_ns>" of this media type, JSON.
CHECKPOINT_MEDIA_TYPE = "application/vnd.spacecosim.checkpoint+json"
CHECKPOINT_PREFIX = "checkpoint/"
CHECKPOINT_FORMAT = 1
VERSION_KEYS = ("package_version", "fmpy_version", "pythonfmu_version", "python_version", "git_revision",
                "created_utc", "host")


def fmu_schema_name(fmu: str) -> str:
    """The schema name of FMU instance ``fmu``'s channel: ``spacecosim/<fmu>``."""
    return f"{SCHEMA_PREFIX}{fmu}"


# ----------------------------------------------------------------------------------------------- UTC times


def parse_utc(text: str) -> datetime:
    """An ISO 8601 time ("2010-03-01T00:00:00Z"; no offset means UTC) as an aware datetime in UTC."""
    value = datetime.fromisoformat(text.replace("Z", "+00:00"))
    return value.astimezone(UTC) if value.tzinfo else value.replace(tzinfo=UTC)


def utc_ns(text: str) -> int:
    """An ISO 8601 UTC time as Unix time in integer nanoseconds (microsecond resolution, exact)."""
    return unix_ns(parse_utc(text))


def format_utc(log_time: int) -> str:
    """Unix time [ns] as ISO 8601 UTC with nanoseconds: ``2010-03-01T00:00:01.250000000Z``."""
    seconds, nanoseconds = divmod(log_time, NS_PER_S)
    stamp = datetime.fromtimestamp(seconds, UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{stamp}.{nanoseconds:09d}Z"


# ----------------------------------------------------------------------------------------------- value codecs


class _Fields:
    """Reads the string values of one metadata record; every failure is a ``LogFormatError`` naming the key."""

    def __init__(self, record: str, data: Mapping[str, str]):
        self.record, self.data = record, data

    def fail(self, key: str, why: str) -> LogFormatError:
        return LogFormatError(f"the '{self.record}' metadata record of this log is damaged or not spacecosim's: "
                              f"{key}: {why}")

    def has(self, key: str) -> bool:
        return key in self.data

    def text(self, key: str, default: str | None = None) -> str:
        value = self.data.get(key, default)
        if value is None:
            raise self.fail(key, "missing")
        if not isinstance(value, str):
            raise self.fail(key, f"expected text, got {type(value).__name__}")
        return value

    def json(self, key: str, default: Any = None) -> Any:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "missing")
            return default
        try:
            return json.loads(self.text(key))
        except (ValueError, RecursionError) as exc:
            raise self.fail(key, f"not JSON ({exc})") from None

    def integer(self, key: str, default: int | None = None, *, minimum: int | None = None) -> int:
        if key not in self.data and default is not None:
            return default
        value = self.json(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected a whole number, got {self.data[key]!r:.80}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {value}")
        return value

    def optional_integer(self, key: str) -> int | None:
        if key not in self.data or self.data[key] == "null":
            return None
        return self.integer(key)

    def seconds_as_ns(self, key: str) -> int | None:
        """A format-1 time in float seconds (or "null") as integer nanoseconds."""
        if key not in self.data or self.data[key] == "null":
            return None
        value = self.json(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(key, f"expected a number of seconds, got {self.data[key]!r:.80}")
        return round(value * NS_PER_S)

    def time_ns(self, key_ns: str, key_s: str) -> int | None:
        """A time in integer ns (format 2) or, in a format-1 log, float seconds."""
        return self.optional_integer(key_ns) if key_ns in self.data else self.seconds_as_ns(key_s)


def _json_values(data: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata values are strings: text as it is, everything else as JSON."""
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}


# ----------------------------------------------------------------------------------------------- the run


@dataclass(frozen=True)
class RunRecord:
    """The run a log records (metadata record ``spacecosim``)."""

    scenario_name: str
    scenario_file: str
    description: str
    epoch_utc: str  # ISO 8601 UTC of t = 0
    start_ns: int  # simulated start time [ns]
    stop_ns: int | None  # simulated stop time [ns], None when the run had none (stop_when only)
    stop_when: str | None  # "<fmu>.<Boolean output>"
    step_ns: int  # communication step [ns]
    algorithm: str
    record_every: int  # a message every this many steps
    versions: Mapping[str, str] = field(default_factory=dict)  # VERSION_KEYS that the writer knew
    log_format: int = LOG_FORMAT
    record_name: ClassVar[str] = RUN_METADATA

    @property
    def epoch_ns(self) -> int:
        """Unix time of t = 0 [ns] (MCAP ``log_time`` of simulated time 0)."""
        return utc_ns(self.epoch_utc)

    @property
    def step_s(self) -> float:
        return self.step_ns / NS_PER_S

    def to_metadata(self) -> dict[str, str]:
        data: dict[str, Any] = {
            "log_format": LOG_FORMAT, "scenario_name": self.scenario_name, "scenario_file": self.scenario_file,
            "description": self.description, "epoch_utc": self.epoch_utc, "start_ns": self.start_ns,
            "step_ns": self.step_ns, "algorithm": self.algorithm, "record_every": self.record_every}
        if self.stop_ns is not None:
            data["stop_ns"] = self.stop_ns
        if self.stop_when is not None:
            data["stop_when"] = self.stop_when
        data.update({k: str(self.versions[k]) for k in VERSION_KEYS if k in self.versions})
        return _json_values(data)

    @classmethod
    def from_metadata(cls, data: Mapping[str, str]) -> RunRecord:
        fields = _Fields(RUN_METADATA, data)
        log_format = fields.integer("log_format", 1, minimum=1)
        if log_format > LOG_FORMAT:
            raise fields.fail("log_format", f"format {log_format} is newer than this spacecosim reads "
                                            f"({LOG_FORMAT}): update spacecosim")
        epoch = fields.text("epoch_utc")
        try:
            epoch_ns = utc_ns(epoch)
        except (ValueError, OverflowError) as exc:
            raise fields.fail("epoch_utc", f"not an ISO 8601 UTC time ({exc})") from None
        if not 0 <= epoch_ns < 2**64:
            raise fields.fail("epoch_utc", f"{epoch} is outside the MCAP log-time range")
        start_ns = fields.time_ns("start_ns", "start_s")
        step_ns = fields.time_ns("step_ns", "step_s")
        if step_ns is None or step_ns <= 0:
            raise fields.fail("step_ns", "missing" if step_ns is None else f"must be positive, got {step_ns}")
        stop_when = data.get("stop_when")
        return cls(
            scenario_name=fields.text("scenario_name", ""), scenario_file=fields.text("scenario_file", ""),
            description=fields.text("description", ""), epoch_utc=epoch,
            start_ns=0 if start_ns is None else start_ns, stop_ns=fields.time_ns("stop_ns", "stop_s"),
            stop_when=None if stop_when in (None, "", "null") else fields.text("stop_when"),
            step_ns=step_ns, algorithm=fields.text("algorithm", ""),
            record_every=fields.integer("record_every", 1, minimum=1),
            versions={k: fields.text(k) for k in VERSION_KEYS if k in data}, log_format=log_format)


# ----------------------------------------------------------------------------------------------- FMUs


@dataclass(frozen=True)
class FmuRecord:
    """What the log says of one FMU instance of the run (metadata record ``fmu.<name>``)."""

    name: str
    reference: str  # as the scenario wrote it: a built-in FMU name or a path
    path: str  # the .fmu file the run loaded
    model_name: str
    guid: str
    generation_tool: str
    version: str
    step_multiple: int
    parameters: Mapping[str, Any]  # the start values the run applied (parameters and inputs)

    @property
    def record_name(self) -> str:
        return f"{FMU_METADATA_PREFIX}{self.name}"

    def to_metadata(self) -> dict[str, str]:
        return _json_values({
            "reference": self.reference, "path": self.path, "model_name": self.model_name, "guid": self.guid,
            "generation_tool": self.generation_tool, "version": self.version,
            "step_multiple": self.step_multiple, "parameters": dict(self.parameters)})

    @classmethod
    def from_metadata(cls, name: str, data: Mapping[str, str]) -> FmuRecord:
        fields = _Fields(f"{FMU_METADATA_PREFIX}{name}", data)
        parameters = fields.json("parameters", {})
        if not isinstance(parameters, dict):
            raise fields.fail("parameters", f"expected a JSON object, got {type(parameters).__name__}")
        return cls(name, fields.text("reference", ""), fields.text("path", ""), fields.text("model_name", ""),
                   fields.text("guid", ""), fields.text("generation_tool", ""), fields.text("version", ""),
                   fields.integer("step_multiple", 1, minimum=1), parameters)


# ----------------------------------------------------------------------------------------------- connections, events


@dataclass(frozen=True)
class ConnectionsRecord:
    """The connections of the run (metadata record ``connections``): ``("<fmu>.<output>", "<fmu>.<input>")``."""

    connections: tuple[tuple[str, str], ...] = ()
    record_name: ClassVar[str] = CONNECTIONS_METADATA

    def to_metadata(self) -> dict[str, str]:
        return _json_values({"connections": [{"from": a, "to": b} for a, b in self.connections]})

    @classmethod
    def from_metadata(cls, data: Mapping[str, str]) -> ConnectionsRecord:
        fields = _Fields(CONNECTIONS_METADATA, data)
        entries = fields.json("connections", [])
        if not isinstance(entries, list) or not all(
                isinstance(e, dict) and isinstance(e.get("from"), str) and isinstance(e.get("to"), str)
                for e in entries):
            raise fields.fail("connections", 'expected a JSON list of {"from": "<fmu>.<output>", "to": ...}')
        return cls(tuple((e["from"], e["to"]) for e in entries))


@dataclass(frozen=True)
class ScheduledEvent:
    """A scheduled change, applied before the step that starts at ``at_ns`` (simulated time, ns)."""

    at_ns: int
    changes: Mapping[str, Any]  # "<fmu>.<variable>" -> value


@dataclass(frozen=True)
class EventsRecord:
    """The scheduled events of the run (metadata record ``events``), in time order."""

    events: tuple[ScheduledEvent, ...] = ()
    record_name: ClassVar[str] = EVENTS_METADATA

    def to_metadata(self) -> dict[str, str]:
        return _json_values({"events": [{"at_ns": e.at_ns, "set": dict(e.changes)} for e in self.events]})

    @classmethod
    def from_metadata(cls, data: Mapping[str, str]) -> EventsRecord:
        fields = _Fields(EVENTS_METADATA, data)
        entries = fields.json("events", [])
        shape = 'expected a JSON list of {"at_ns": <ns>, "set": {"<fmu>.<variable>": value}}'
        if not isinstance(entries, list):
            raise fields.fail("events", shape)
        events = []
        for i, entry in enumerate(entries):
            if not isinstance(entry, dict) or not isinstance(entry.get("set"), dict):
                raise fields.fail(f"events[{i}]", shape)
            at = entry.get("at_ns", entry.get("at_s"))
            exact = "at_ns" in entry
            if isinstance(at, bool) or not (isinstance(at, int) if exact else isinstance(at, int | float)) or (
                    not exact and not math.isfinite(at)):
                raise fields.fail(f"events[{i}]", f"{'at_ns' if exact else 'at_s'}: expected a time, got {at!r:.80}")
            events.append(ScheduledEvent(at if exact else round(at * NS_PER_S), entry["set"]))
        return cls(tuple(sorted(events, key=lambda e: e.at_ns)))


# ----------------------------------------------------------------------------------------------- provenance


@dataclass(frozen=True)
class ProvenanceRecord:
    """What the numbers of a run were computed with (metadata record ``provenance``; gathered once per run in the
    master process by ``orchestrator.provenance``). Logs written before it existed have none.

    ``threadpools`` is ``threadpoolctl.threadpool_info()`` as it was: one object per BLAS or OpenMP library
    loaded (``internal_api``, ``version``, ``architecture`` — the BLAS kernel —, ``num_threads``, ``filepath``, …).
    """

    python: str  # implementation, version and compiler: "CPython 3.11.7 (GCC 12.2.0)"
    numpy_version: str
    scipy_version: str
    threadpoolctl_version: str
    threadpools: tuple[Mapping[str, Any], ...]
    cpu_model: str  # /proc/cpuinfo "model name" ("" when the system does not say)
    machine: str  # platform.machine(): x86_64, aarch64, …
    cpu_count: int | None  # os.cpu_count()
    cpu_flags: tuple[str, ...]  # the SIMD extensions among PROVENANCE_CPU_FLAGS that the CPU reports
    platform: str  # platform.platform(): OS, kernel and C library
    libc: str  # "glibc 2.36"
    environment: Mapping[str, str]  # the variables that choose BLAS kernels and threads, those that were set
    record_name: ClassVar[str] = PROVENANCE_METADATA

    def to_metadata(self) -> dict[str, str]:
        return _json_values({
            "python": self.python, "numpy_version": self.numpy_version, "scipy_version": self.scipy_version,
            "threadpoolctl_version": self.threadpoolctl_version, "threadpools": [dict(t) for t in self.threadpools],
            "cpu_model": self.cpu_model, "machine": self.machine, "cpu_count": self.cpu_count,
            "cpu_flags": list(self.cpu_flags), "platform": self.platform, "libc": self.libc,
            "environment": dict(self.environment)})

    @classmethod
    def from_metadata(cls, data: Mapping[str, str]) -> ProvenanceRecord:
        fields = _Fields(PROVENANCE_METADATA, data)
        threadpools = fields.json("threadpools", [])
        if not isinstance(threadpools, list) or not all(isinstance(t, dict) for t in threadpools):
            raise fields.fail("threadpools", "expected a JSON list of objects (threadpoolctl.threadpool_info())")
        flags = fields.json("cpu_flags", [])
        if not isinstance(flags, list) or not all(isinstance(f, str) for f in flags):
            raise fields.fail("cpu_flags", "expected a JSON list of names")
        environment = fields.json("environment", {})
        if not isinstance(environment, dict) or not all(isinstance(v, str) for v in environment.values()):
            raise fields.fail("environment", "expected a JSON object of texts")
        return cls(fields.text("python", ""), fields.text("numpy_version", ""), fields.text("scipy_version", ""),
                   fields.text("threadpoolctl_version", ""), tuple(threadpools), fields.text("cpu_model", ""),
                   fields.text("machine", ""), fields.optional_integer("cpu_count"), tuple(flags),
                   fields.text("platform", ""), fields.text("libc", ""), environment)


# ----------------------------------------------------------------------------------------------- signals


@dataclass(frozen=True)
class SignalField:
    """One field of an FMU channel's messages (an entry of the channel metadata ``signals``)."""

    field: str  # the ROS 1 field name
    variable: str  # the FMU variable it holds
    type: str  # FMI type: Real, Integer, Enumeration, Boolean or String
    causality: str  # input or output
    unit: str
    description: str
    fmi_type: str = ""  # the FMI type of its values (Variable.fmi_type: FMI 3.0 Float32, Int8, …); "" in older logs


def signals_to_metadata(fields: Sequence[SignalField]) -> str:
    """The channel metadata ``signals``: a JSON list, one object per field in message order."""
    return json.dumps([{"field": f.field, "variable": f.variable, "type": f.type, "causality": f.causality,
                        "unit": f.unit, "description": f.description, "fmi_type": f.fmi_type} for f in fields])


def signals_from_metadata(topic: str, text: str) -> tuple[SignalField, ...]:
    """The fields of channel ``topic`` from its metadata ``signals``; ``LogFormatError`` when malformed."""
    def fail(why: str) -> LogFormatError:
        return LogFormatError(f"the channel metadata 'signals' of {topic} is damaged: {why}")

    try:
        table = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise fail(f"not JSON ({exc})") from None
    if not isinstance(table, list):
        raise fail("expected a JSON list")
    out = []
    for i, entry in enumerate(table):
        if not isinstance(entry, dict) or not all(isinstance(entry.get(k), str) for k in ("field", "variable")):
            raise fail(f"entry {i} lacks its 'field' and 'variable' names")
        text_of = {k: entry.get(k, "") if isinstance(entry.get(k, ""), str) else str(entry.get(k))
                   for k in ("type", "causality", "unit", "description", "fmi_type")}
        out.append(SignalField(entry["field"], entry["variable"], text_of["type"], text_of["causality"],
                               text_of["unit"], text_of["description"], text_of["fmi_type"]))
    return tuple(out)
