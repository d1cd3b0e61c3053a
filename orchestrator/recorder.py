"""The MCAP recorder: an observer that writes every recorded signal of a run to one MCAP file.

Layout of a log (docs/logs.md; its names and metadata records are ``orchestrator.logformat``, which the
reader shares):

- one channel per FMU, topic ``/<fmu>``: one message per recorded step holding ``sim_time_s`` and every
  recorded signal, encoded as ROS 1 messages (``ros1``) with a ``ros1msg`` schema ``spacecosim/<fmu>`` that
  names each field after its FMU variable, with the unit and description as a comment. Foxglove decodes it
  natively and plots ``/tether.tension_N`` against log time; the ``mcap`` reader decodes it with
  ``mcap-ros1-support``. The channel's metadata ``signals`` (JSON) lists every field with its FMU variable,
  FMI type, causality, unit and description, for tools;
- ``/events``: scheduled changes, start, end and errors as ``foxglove.Log`` JSON messages (Foxglove's Log panel);
- ``log_time`` = scenario epoch + simulated time, integer nanoseconds (Unix time, as Foxglove reads it);
- a metadata record ``spacecosim`` (scenario, times in integer ns, versions, git revision), one ``fmu.<name>``
  per FMU (path, GUID, parameters), ``connections`` and ``events``; the scenario files as attachments.

Why ROS 1 and not JSON: formatting a float as JSON text (``repr``, the only exact form) costs about 0.45 µs,
so a 40-signal message cost 20 µs and recording took 45 % of the demo run; the ROS 1 bytes of a whole port are
its ctypes array as it is (0.6 µs for 31 fields; bench/bench_recording.py, docs/benchmarks.md). ROS 1's
wire format is plain little-endian values with no alignment, field names may carry the units' capitals
(``tension_N``; ROS 2's may not), and NaN and infinities survive, which JSON cannot carry.

The writer is foxglove-sdk's MCAP writer (Rust): under 1 µs a message against about 3 µs for the pure-Python
``mcap`` writer. It writes chunk by chunk (zstd) without seeking back, so a process killed mid-run leaves a
file that the ``mcap`` stream reader reads up to its last complete chunk; every normal or abnormal end of a
run goes through ``close``, which writes the summary section.

A channel reads its values from *taps*: ctypes value arrays that the algorithm already filled (connected and
recorded outputs, inputs), so recording at every step costs no extra FMI call.
"""

from __future__ import annotations

import ctypes
import json
import struct
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from operator import call
from pathlib import Path
from typing import Any

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from . import internals
from .errors import LogWriteError, RecordingError
from .logfile import LogFile
from .logformat import (
    EVENTS_MESSAGE_SCHEMA,
    EVENTS_SCHEMA,
    EVENTS_TOPIC,
    FMU_MESSAGE_ENCODING,
    FMU_SCHEMA_ENCODING,
    LOG_LEVEL,
    SIGNALS_KEY,
    ConnectionsRecord,
    EventsRecord,
    FmuRecord,
    RunRecord,
    ScheduledEvent,
    SignalField,
    field_names,
    fmu_schema_name,
    fmu_topic,
    format_epoch,
    signal_schema,
    signals_to_metadata,
)
from .model import Scenario, Variable
from .slaves import Port

FIELD_ORDER = ("Real", "Integer", "Boolean", "String")
# a port's ctypes element type -> the struct code of its ROS 1 field (little-endian, standard sizes)
_STRUCT_CODE = {ctypes.c_double: "d", ctypes.c_float: "f", ctypes.c_int8: "b", ctypes.c_uint8: "B",
                ctypes.c_int16: "h", ctypes.c_uint16: "H", ctypes.c_int32: "i", ctypes.c_uint32: "I",
                ctypes.c_int64: "q", ctypes.c_uint64: "Q", ctypes.c_bool: "?"}


def signals_metadata(variables: Sequence[Variable]) -> str:
    """The channel metadata ``signals``: every field with its FMU variable, type, causality, unit, description."""
    return signals_to_metadata([SignalField(field, v.name, v.type, v.causality, v.unit, v.description, v.fmi_type)
                                for v, field in zip(variables, field_names([v.name for v in variables]),
                                                    strict=True)])


# ROS 1's wire format is little-endian; on a little-endian host a whole ctypes array of numbers *is* the wire
# bytes of its fields (``bytes(array)``, 0.1 µs for 40 values, against 4 µs to unpack and repack
# them), and FMI 2.0 Booleans (fmi2True = 1, fmi2False = 0, as int32) are their low bytes.
_RAW = sys.byteorder == "little" and ctypes.sizeof(ctypes.c_int) == 4 and ctypes.sizeof(ctypes.c_double) == 8


class Tap:
    """A view of recorded values: ``names`` taken from ``values[indices]`` of one FMI type (a port's array).

    ``wire()`` gives the ROS 1 bytes of these fields.
    """

    __slots__ = ("kind", "names", "values", "indices", "whole", "wire")

    def __init__(self, kind: str, names: Sequence[str], values, indices: Sequence[int]):
        self.kind, self.names, self.values, self.indices = kind, tuple(names), values, tuple(indices)
        self.whole = self.indices == tuple(range(len(values)))
        self.wire = self._wire_function()

    @classmethod
    def of_port(cls, port: Port, names: Sequence[str] | None = None) -> Tap:
        """A tap on ``names`` of ``port`` (all of its variables by default)."""
        names = port.names if names is None else names
        return cls(port.kind, names, port.values, [port.names.index(n) for n in names])

    def _wire_function(self) -> Callable[[], bytes]:
        """``() -> bytes`` of the tap's current values; for a whole array a C-level callable (no Python frame)."""
        array, indices = self.values, self.indices
        if self.kind == "String":  # uint32 length, then the UTF-8 bytes
            length, whole = struct.Struct("<I").pack, self.whole
            empty = length(0)  # a NULL string is written as ""

            def strings() -> bytes:
                texts = array[:] if whole else [array[i] for i in indices]
                return b"".join([length(len(text)) + text if text else empty for text in texts])
            return strings
        element = array._type_
        if _RAW and self.whole:
            if self.kind == "Boolean" and ctypes.sizeof(element) == 4:  # FMI 2.0: the low byte of each int32,
                return partial(bytes, memoryview(array).cast("B")[::4])  # through a live strided view
            return partial(bytes, array)  # FMI 3.0 Booleans are one byte (C bool) already
        code = "?" if self.kind == "Boolean" else _STRUCT_CODE[element]
        pack = struct.Struct("<" + code * len(indices)).pack
        return lambda: pack(*[array[i] for i in indices])


class _Channel:
    """One FMU's channel: its log function and its taps' wire parts in the schema's order (Reals, Integers,
    Booleans, Strings); a message is ``sim_time_s`` followed by the parts (``McapRecorder.writer``)."""

    __slots__ = ("log", "parts")

    def __init__(self, log, taps: Sequence[Tap]):
        self.log = log  # foxglove BaseChannel.log(bytes, log_time)
        order = {kind: i for i, kind in enumerate(FIELD_ORDER)}
        self.parts = tuple(tap.wire for tap in sorted(taps, key=lambda t: order[t.kind]))  # stable: schema order


_TIME = struct.Struct("<d").pack


class McapRecorder:
    """Writes one run to an MCAP file; use as a context manager or call ``close`` in a ``finally``."""

    def __init__(self, path: Path, epoch_ns: int, *, compression: str = "zstd",
                 chunk_size_bytes: int = 256 * 1024, overwrite: bool = False,
                 on_failure: Callable[[LogWriteError], None] | None = None):
        """Create the log at ``path`` (an existing file only with ``overwrite``; never one another run writes:
        ``RecordingError``). ``on_failure(error)`` is told of the first write error (orchestrator/logfile.py)."""
        self.path = Path(path)
        self.epoch_ns = epoch_ns
        kind = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}[compression]
        self._file = LogFile.claim(self.path, overwrite=overwrite, on_failure=on_failure)
        self._context = foxglove.Context()  # this run's channels reach this file only
        # disable_seeking: a chunk is written whole once complete, never as a header patched later by a seek,
        # so a file cut short by a killed process ends in complete chunks plus at most one partial record.
        options = MCAPWriteOptions(compression=kind, chunk_size=chunk_size_bytes, compression_threads=0,
                                   profile="", disable_seeking=True)
        try:
            self._writer = foxglove.open_mcap(self._file, context=self._context, writer_options=options)
        except RuntimeError:  # the header could not be written
            self._file.close()
            raise self.failure or RecordingError(f"cannot write the log {self.path}") from None
        self._channels: dict[str, _Channel] = {}
        self._foxglove_channels: list[foxglove.Channel] = []
        self._events = self._channel(EVENTS_TOPIC, "json", foxglove.Schema(
            name=EVENTS_SCHEMA, encoding="jsonschema", data=json.dumps(EVENTS_MESSAGE_SCHEMA).encode()), {})
        self.messages = 0
        self.closed = False

    def _channel(self, topic: str, encoding: str, schema: foxglove.Schema, metadata: Mapping[str, str]):
        channel = foxglove.Channel(topic, message_encoding=encoding, context=self._context, schema=schema,
                                   metadata={k: str(v) for k, v in metadata.items()})
        self._foxglove_channels.append(channel)
        return channel.base.log

    # ------------------------------------------------------------------ set-up
    def add_fmu(self, fmu: str, variables: Sequence[Variable], taps: Sequence[Tap],
                metadata: Mapping[str, str] | None = None) -> None:
        """Register the channel ``/<fmu>`` recording ``taps``, which hold exactly ``variables`` (any order)."""
        by_name = {v.name: v for v in variables}
        order = {kind: i for i, kind in enumerate(FIELD_ORDER)}
        tapped = [by_name[name] for tap in sorted(taps, key=lambda t: order[t.kind]) for name in tap.names]
        schema = foxglove.Schema(name=fmu_schema_name(fmu), encoding=FMU_SCHEMA_ENCODING,
                                 data=signal_schema(fmu, tapped).encode())
        log = self._channel(fmu_topic(fmu), FMU_MESSAGE_ENCODING, schema,
                            {**(metadata or {}), SIGNALS_KEY: signals_metadata(tapped)})
        self._channels[fmu] = _Channel(log, taps)

    @property
    def failure(self) -> LogWriteError | None:
        """The first error writing the file, once there was one (then nothing more reaches the file)."""
        return self._file.failure

    def _written(self, write: Callable[[], None]) -> None:
        """A write the writer reports failing by raising (metadata, attachments): its ``LogWriteError``."""
        try:
            write()
        except RuntimeError as exc:  # foxglove's FoxgloveError
            raise self.failure or RecordingError(f"cannot write the log {self.path}: {exc}") from None

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """A metadata record; values that are not strings are stored as JSON."""
        values = {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}
        self._written(lambda: self._writer.write_metadata(name, values))

    def write_run_metadata(self, scenario: Scenario, versions: Mapping[str, str]) -> None:
        """The run's metadata records (``logformat``: run, one per FMU, connections, events) and the scenario
        files as attachments; ``versions`` holds ``logformat.VERSION_KEYS`` of the writing process."""
        connections = ConnectionsRecord(tuple((str(c.source), str(c.target)) for c in scenario.connections))
        events = EventsRecord(tuple(ScheduledEvent(e.at_ns, {str(ref): value for ref, value in e.changes})
                                    for e in scenario.events))
        for record in (run_record(scenario, versions), *fmu_records(scenario), connections, events):
            self.add_metadata(record.record_name, record.to_metadata())
        for source in scenario.sources:
            self.add_attachment(source.name, source.read_bytes(), "application/toml")

    def add_attachment(self, name: str, data: bytes, media_type: str) -> None:
        now = time.time_ns()
        self._written(lambda: self._writer.attach(log_time=now, create_time=now, name=name, media_type=media_type,
                                                  data=data))

    # ------------------------------------------------------------------ the stepping loop
    def record(self, fmu: str, sim_time_ns: int) -> None:
        """Write one message of ``fmu``'s channel from its taps' current values."""
        self.writer(fmu)(sim_time_ns)

    def writer(self, fmu: str) -> Callable[[int], None]:
        """A function ``sim_time_ns -> None`` that writes one message of ``fmu``'s channel, for the stepping
        loop: resolved once, one Python frame a message (the parts are C-level callables where they can be)."""
        channel = self._channels[fmu]
        log, parts, epoch_ns, join, pack_time = channel.log, channel.parts, self.epoch_ns, b"".join, _TIME

        def write(sim_time_ns: int) -> None:
            log(join((pack_time(sim_time_ns / 1e9), *map(call, parts))), epoch_ns + sim_time_ns)
            self.messages += 1

        return write

    # ------------------------------------------------------------------ events and status
    def log(self, sim_time_ns: int, message: str, level: str = "info", name: str = "spacecosim") -> None:
        log_time = self.epoch_ns + sim_time_ns
        payload = {"timestamp": {"sec": log_time // 1_000_000_000, "nsec": log_time % 1_000_000_000},
                   "level": LOG_LEVEL[level], "message": message, "name": name, "file": "", "line": 0,
                   "sim_time_s": sim_time_ns / 1e9}
        self._events(json.dumps(payload).encode(), log_time)

    def close(self) -> None:
        """Finish the file (summary, footer) and release it; safe to call twice. ``LogWriteError`` when the
        file could not be finished, unless the run already knows of the failure (``failure``)."""
        if self.closed:
            return
        self.closed = True
        known = self.failure
        try:
            self._writer.close()
        except RuntimeError as exc:
            if known is None:
                raise self.failure or RecordingError(f"cannot finish the log {self.path}: {exc}") from None
        finally:
            self._file.close()
            internals.forget_foxglove_channels(self._foxglove_channels)
        if known is None and self.failure is not None:
            raise self.failure

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def run_record(scenario: Scenario, versions: Mapping[str, str]) -> RunRecord:
    """The ``spacecosim`` metadata record of a run of ``scenario``."""
    sim = scenario.simulation
    return RunRecord(
        scenario_name=sim.name, scenario_file=str(scenario.file), description=sim.description,
        epoch_utc=format_epoch(sim.epoch), start_ns=sim.start_ns, stop_ns=sim.stop_ns,
        stop_when=None if sim.stop_when is None else str(sim.stop_when), step_ns=sim.step_ns,
        algorithm=sim.algorithm, record_every=scenario.record.every, versions=dict(versions))


def fmu_records(scenario: Scenario) -> list[FmuRecord]:
    """The ``fmu.<name>`` metadata records of a run of ``scenario``."""
    return [FmuRecord(name, instance.reference, str(instance.model.path), instance.model.model_name,
                      instance.model.guid, instance.model.generation_tool, instance.model.version,
                      instance.step_multiple, dict(instance.parameters))
            for name, instance in scenario.fmus.items()]
