"""Open a spacecosim MCAP log — finished, cut short or damaged — and read what it holds (layout: docs/logs.md).

A *finished* log ends with the MCAP summary and footer. Its bytes are checked against the CRCs its writer
stored (``mcapfile``: the data section's and the summary section's); when both match, it is read through the
summary's index, so that reading messages from a time on seeks to the chunks that hold them. A log *cut
short* (a process killed before it closed the file, a disk that filled up) has no footer: it is read record
by record from the start, up to its last complete record; an incomplete record at the end (a chunk half
written) is left out, and ``RunLog.cut_short`` says where and why the file ends. A *damaged* log (a CRC that
fails, a record that does not parse) is read record by record too, each chunk checked against its own CRC;
``RunLog.damage`` names each damaged record and the channels whose messages it held, and everything intact
still reads. ``RunLog.status`` is "finished", "cut short" or "damaged".

Anything that is not a spacecosim log — an empty file, a file that is not MCAP, an MCAP file of another
program, metadata that is not spacecosim's — is refused with a ``LogFormatError`` that says what the file is;
no damage of any kind ends in another exception.

Times: ``log_time`` is Unix time in integer nanoseconds (scenario epoch + simulated time); simulated time is
``log_time - epoch_ns`` nanoseconds, also stored in every message as ``sim_time_s`` (seconds, float).
"""

from __future__ import annotations

import fnmatch
import functools
import heapq
import io
import json
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, Message, Schema
from mcap.stream_reader import MAGIC_SIZE
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory

from ..errors import LogFormatError, RecordingError, SpacecosimError
from ..internals import drop_generated_modules
from ..logformat import (
    CONNECTIONS_METADATA,
    EVENTS_METADATA,
    EVENTS_TOPIC,
    FMU_MESSAGE_ENCODING,
    FMU_METADATA_PREFIX,
    FMU_SCHEMA_ENCODING,
    NS_PER_S,
    PROVENANCE_METADATA,
    RUN_METADATA,
    SCHEMA_PREFIX,
    SIGNALS_KEY,
    ConnectionsRecord,
    EventsRecord,
    FmuRecord,
    ProvenanceRecord,
    RunRecord,
    ScheduledEvent,
    SignalField,
    format_utc,
    signals_from_metadata,
)
from ..mcapfile import MAGIC, Contents, chunk_bytes, messages_in_time_order, read_contents

__all__ = ["EVENTS_TOPIC", "NS_PER_S", "FmuRecord", "LogChannel", "LogMessage", "ProvenanceRecord", "RunLog",
           "RunRecord", "ScheduledEvent", "Signal", "format_utc", "open_log", "select_signals", "series"]

SIGNAL_TYPE = {"Real": "number", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean",
               "String": "string"}


@dataclass(frozen=True)
class Signal:
    """One recorded variable of one FMU, as its channel's metadata describes it."""

    fmu: str
    name: str
    type: str  # "number" (FMI Real), "integer", "boolean" or "string"
    unit: str  # as in the FMU's model description ("" when it has none)
    causality: str  # "input" or "output"
    description: str

    @property
    def key(self) -> str:
        """``<fmu>.<variable>``, the name of the signal everywhere in spacecosim."""
        return f"{self.fmu}.{self.name}"


@dataclass(frozen=True)
class LogChannel:
    """One channel of the log, its schema and how many messages of it the log holds."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    metadata: Mapping[str, str]
    message_count: int
    signals: tuple[Signal, ...]  # empty for channels that are not an FMU's (``/events``)
    decoder: Callable[[bytes], dict[str, Any]] | None = field(default=None, compare=False, repr=False)
    fields: tuple[str, ...] = ()  # the ROS 1 field of each of ``signals`` (``recorder.field_names``)

    @property
    def fmu(self) -> str | None:
        """The FMU instance this channel records, or None (``/events``)."""
        return self.topic[1:] if self.schema_name.startswith(SCHEMA_PREFIX) else None


@dataclass(frozen=True)
class LogMessage:
    """One message: its channel, ``log_time`` (Unix time, ns) and its bytes (ROS 1 for FMU channels, JSON for
    ``/events``)."""

    channel: LogChannel
    log_time: int
    data: bytes

    def decode(self) -> dict[str, Any]:
        """``{"sim_time_s": t, "<variable>": value, ...}`` keyed by the FMU's variable names (an ``/events``
        message: its JSON object); ``LogFormatError`` when the bytes do not decode."""
        try:
            if self.channel.decoder is None:
                decoded = json.loads(self.data)
                if not isinstance(decoded, dict):
                    raise ValueError("not a JSON object")
                return decoded
            return self.channel.decoder(self.data)
        except LogFormatError:
            raise
        except Exception as exc:  # noqa: BLE001 - bytes that are not what their schema says
            raise LogFormatError(f"a message of {self.channel.topic} at log time {self.log_time} does not decode "
                                 f"({type(exc).__name__}: {exc})") from None


class RunLog:
    """An open spacecosim log. Use ``open_log``; close it (or use it as a context manager) when done."""

    def __init__(self, path: Path, stream: io.BufferedReader, contents: Contents, size: int):
        self.path = path
        self.size_bytes = size
        self._stream = stream
        self._contents = contents
        self.cut_short: str | None = contents.cut
        self.damage: list[str] = list(contents.damage)
        self.attachments: list[Attachment] = contents.attachments
        self.start_ns, self.end_ns = contents.start, contents.end
        header = contents.header
        self.library = header.library if header else ""
        self.profile = header.profile if header else ""
        self.metadata: dict[str, dict[str, str]] = {m.name: dict(m.metadata) for m in contents.metadata}
        self.channels: dict[str, LogChannel] = {}
        self._by_id: dict[int, LogChannel] = {}
        for channel in sorted(contents.channels.values(), key=lambda c: c.id):
            entry = self._channel(channel, contents.schemas.get(channel.schema_id), contents.counts)
            self.channels[channel.topic] = entry
            self._by_id[channel.id] = entry
        self._check_is_spacecosim()
        self.run = RunRecord.from_metadata(self.metadata[RUN_METADATA])
        self.fmus: dict[str, FmuRecord] = {
            name.removeprefix(FMU_METADATA_PREFIX): FmuRecord.from_metadata(name.removeprefix(FMU_METADATA_PREFIX),
                                                                            data)
            for name, data in self.metadata.items() if name.startswith(FMU_METADATA_PREFIX)}
        self.connections: list[tuple[str, str]] = list(
            ConnectionsRecord.from_metadata(self.metadata.get(CONNECTIONS_METADATA, {})).connections)
        self.events: list[ScheduledEvent] = list(
            EventsRecord.from_metadata(self.metadata.get(EVENTS_METADATA, {})).events)
        # the provenance of the numerics; None in logs written before spacecosim recorded it
        self.provenance: ProvenanceRecord | None = (
            ProvenanceRecord.from_metadata(self.metadata[PROVENANCE_METADATA])
            if PROVENANCE_METADATA in self.metadata else None)

    def _channel(self, channel: Channel, schema: Schema | None, counts: Mapping[int, int]) -> LogChannel:
        """A channel with its signals and decoder; a channel whose description is damaged is kept, without
        them, and named in ``damage``."""
        try:
            table = _signal_table(channel, schema)
            decoder = _decoder(channel, schema, table)
        except LogFormatError as exc:
            self.damage.append(str(exc))
            table, decoder = (), _undecodable(channel.topic, str(exc))
        signals = tuple(Signal(channel.topic[1:], entry.variable, SIGNAL_TYPE.get(entry.type, "string"), entry.unit,
                               entry.causality, entry.description) for entry in table)
        return LogChannel(channel.id, channel.topic, channel.message_encoding, schema.name if schema else "",
                          schema.encoding if schema else "", schema.data if schema else b"", dict(channel.metadata),
                          counts.get(channel.id, 0), signals, decoder, tuple(entry.field for entry in table))

    # ------------------------------------------------------------------ what the log holds
    @property
    def finished(self) -> bool:
        """True when the log was closed normally and nothing in it is damaged."""
        return self.cut_short is None and not self.damage

    @property
    def status(self) -> str:
        """``finished``, ``cut short`` (no summary and footer: its writer was stopped) or ``damaged``."""
        if self.damage:
            return "damaged"
        return "cut short" if self.cut_short is not None else "finished"

    @property
    def message_count(self) -> int:
        return sum(c.message_count for c in self.channels.values())

    def signals(self) -> list[Signal]:
        """Every recorded signal, channel by channel, in recording order."""
        return [s for c in self.channels.values() for s in c.signals]

    def sim_time_s(self, log_time: int) -> float:
        """Simulated time [s] of a log time [Unix ns]."""
        return (log_time - self.run.epoch_ns) / NS_PER_S

    # ------------------------------------------------------------------ messages
    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[LogMessage]:
        """Messages in log-time order, optionally of some topics and within [start_ns, end_ns) (Unix ns); the
        chunks a damaged log lost are left out (``damage`` names them)."""
        wanted = None if topics is None else set(topics)
        if wanted is not None and not wanted:
            return

        def keep(message: Message) -> bool:
            channel = self._by_id.get(message.channel_id)
            return channel is not None and (wanted is None or channel.topic in wanted) and (
                start_ns is None or message.log_time >= start_ns) and (end_ns is None or message.log_time < end_ns)

        chunks = [c for c in self._contents.chunks
                  if not ((start_ns is not None and c.end < start_ns) or (end_ns is not None and c.start >= end_ns))]
        loose = sorted((m for m in self._contents.loose if keep(m)), key=lambda m: m.log_time)
        try:
            in_chunks = messages_in_time_order(self._stream, chunks, keep)
            for message in _merged(loose, in_chunks):
                yield LogMessage(self._by_id[message.channel_id], message.log_time, message.data)
        except ValueError as exc:  # a chunk that read at open and not now: the file changed under us
            raise LogFormatError(f"{self.path}: a chunk cannot be read any more ({exc}); was the file changed "
                                 "while it was open?") from None

    def chunk_data(self) -> Iterator[bytes] | None:
        """For bulk readers (``replay.columns``): the records of each chunk as bytes, in the order ``messages``
        merges them (chunk start time, then file offset), or None when the log also holds messages outside
        chunks (those only ``messages`` reads). ``LogFormatError`` as ``messages``."""
        if self._contents.loose:
            return None

        def chunks() -> Iterator[bytes]:
            for place in sorted(self._contents.chunks, key=lambda c: (c.start, c.offset)):
                try:
                    yield chunk_bytes(self._stream, place)
                except ValueError as exc:  # as in ``messages``: a chunk that read at open and not now
                    raise LogFormatError(f"{self.path}: a chunk cannot be read any more ({exc}); was the file "
                                         "changed while it was open?") from None

        return chunks()

    def channels_by_id(self) -> dict[int, LogChannel]:
        """Every channel by its id (``channels`` holds one per topic)."""
        return dict(self._by_id)

    # ------------------------------------------------------------------ life cycle
    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _check_is_spacecosim(self) -> None:
        if RUN_METADATA in self.metadata:
            return
        topics = ", ".join(self.channels) or "none"
        if self.library == "spacecosim" or any(c.schema_name.startswith(SCHEMA_PREFIX) for c in self.channels.values()):
            what = "damaged" if self.damage else "cut short before its run metadata was written"
            detail = f": {'; '.join(self.damage)}" if self.damage else ""
            raise LogFormatError(f"{self.path}: a spacecosim log {what} ({self.size_bytes} bytes) without its "
                                 f"'{RUN_METADATA}' metadata record; there is nothing to replay{detail}")
        raise LogFormatError(
            f"{self.path} is an MCAP file but not a spacecosim log: it was written by "
            f"{self.library or 'an unnamed library'!r}" + (f" (profile {self.profile!r})" if self.profile else "")
            + f", has no '{RUN_METADATA}' metadata record, and its channels ({topics}) carry no "
            f"'{SCHEMA_PREFIX}*' schema")


def _merged(first: list[Message], second: Iterator[Message]) -> Iterator[Message]:
    """Two log-time-ordered message streams as one (``first`` wins ties)."""
    return heapq.merge(first, second, key=lambda m: m.log_time)


def open_log(path: str | Path) -> RunLog:
    """Open a spacecosim log; raise ``LogFormatError`` if the file is not one (or ``RecordingError``)."""
    path = Path(path)
    try:
        stream = open(path, "rb")  # noqa: SIM115 (owned by the RunLog, closed by its close())
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{path} is a folder, not an MCAP log") from None
    except (OSError, ValueError) as exc:
        raise RecordingError(f"cannot open {path}: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        return _open(path, stream)
    except BaseException:
        stream.close()
        raise


def _open(path: Path, stream: io.BufferedReader) -> RunLog:
    size = stream.seek(0, io.SEEK_END)
    stream.seek(0)
    head = stream.read(MAGIC_SIZE)
    if size == 0:
        raise LogFormatError(f"{path} is empty (0 bytes): not an MCAP log (a run killed before it wrote "
                             "anything leaves an empty file)")
    if head != MAGIC:
        if MAGIC.startswith(head):
            raise LogFormatError(f"{path}: an MCAP file cut short inside its first 8 bytes; nothing to read")
        kind = "a text file" if _looks_like_text(head) else "a binary file"
        raise LogFormatError(f"{path} is not an MCAP file: it is {kind} that starts with {head[:8]!r}, not with "
                             "the MCAP magic bytes")
    contents = read_contents(stream, size)
    if contents.header is None and not contents.channels and not contents.metadata:
        what = "damaged: " + "; ".join(contents.damage) if contents.damage else (
            "an MCAP file cut short before the end of its header record")
        raise LogFormatError(f"{path}: {what}; nothing to read")
    return RunLog(path, stream, contents, size)


def _looks_like_text(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return all(c >= 32 or c in (9, 10, 13) for c in data)


def _signal_table(channel: Channel, schema: Schema | None) -> tuple[SignalField, ...]:
    """The fields of an FMU channel (its metadata ``signals``), or () for other channels."""
    if schema is None or not schema.name.startswith(SCHEMA_PREFIX) or schema.encoding != FMU_SCHEMA_ENCODING:
        return ()
    return signals_from_metadata(channel.topic, channel.metadata.get(SIGNALS_KEY, "[]"))


def _decoder(channel: Channel, schema: Schema | None, table: Sequence[SignalField]):
    """A function ``bytes -> dict`` for an FMU channel (ROS 1 through mcap-ros1-support), None for JSON ones."""
    if not table or channel.message_encoding != FMU_MESSAGE_ENCODING:
        return None
    try:
        decode = _ros1_decoder(schema.name, schema.encoding, schema.data)
    except Exception as exc:  # noqa: BLE001 - a schema that is not ROS 1 message text (InvalidMsgSpec, …)
        raise LogFormatError(f"the schema of {channel.topic} is damaged or not ROS 1 message text "
                             f"({type(exc).__name__}: {exc})") from None
    if decode is None:
        return None
    fields = [("sim_time_s", "sim_time_s")] + [(entry.field, entry.variable) for entry in table]

    def to_dict(data: bytes) -> dict[str, Any]:
        message = decode(data)
        return {variable: getattr(message, name) for name, variable in fields}

    return to_dict


@functools.lru_cache(maxsize=256)
def _ros1_decoder(name: str, encoding: str, data: bytes) -> Callable[[bytes], Any] | None:
    """The ROS 1 decoder of a schema, generated once per schema text: mcap-ros1-support generates a Python
    module for each, in a new temporary folder that it appends to ``sys.path`` (until the process exits), so
    generating it at every ``open_log`` made every later import slower (ten thousand opens: seconds each). The
    folder's files are deleted and the folder taken off ``sys.path`` once the module is imported
    (``internals.drop_generated_modules``: genpy would leave them behind in a process ending with ``os._exit``)."""
    path_before = list(sys.path)
    try:
        return Ros1DecoderFactory().decoder_for(FMU_MESSAGE_ENCODING,
                                                Schema(id=0, data=data, encoding=encoding, name=name))
    finally:
        drop_generated_modules(path_before)


def _undecodable(topic: str, why: str) -> Callable[[bytes], dict[str, Any]]:
    def refuse(data: bytes) -> dict[str, Any]:  # noqa: ARG001
        raise LogFormatError(f"the messages of {topic} cannot be decoded: {why}")

    return refuse


def select_signals(log: RunLog, patterns: Iterable[str] | None) -> list[Signal]:
    """The signals whose ``<fmu>.<variable>`` matches one of the glob ``patterns`` (all when None or empty), in
    the order of the patterns (recording order within one); raise ``SpacecosimError`` naming the known signals
    when a pattern matches none."""
    signals = log.signals()
    patterns = list(patterns or [])
    if not patterns:
        return signals
    chosen: list[Signal] = []
    for pattern in patterns:
        found = [s for s in signals if fnmatch.fnmatchcase(s.key, pattern)]
        if not found:
            known = ", ".join(s.key for s in signals) or "none"
            raise SpacecosimError(f"no signal of {log.path.name} matches {pattern!r}; its signals are: {known}")
        chosen += [s for s in found if s not in chosen]
    return chosen


def series(log: RunLog, signals: Sequence[Signal]) -> dict[str, tuple[list[float], list[float]]]:
    """Per signal key: simulated times [s] and values (Booleans as 0/1, non-finite as NaN); String signals are
    refused (``SpacecosimError``)."""
    out: dict[str, tuple[list[float], list[float]]] = {s.key: ([], []) for s in signals}
    by_topic: dict[str, list[Signal]] = {}
    for signal in signals:
        if signal.type == "string":
            raise SpacecosimError(f"{signal.key} is a String signal: it cannot be plotted (export it instead)")
        by_topic.setdefault(f"/{signal.fmu}", []).append(signal)
    epoch = log.run.epoch_ns
    for message in log.messages(topics=list(by_topic)):
        data = message.decode()
        t = (message.log_time - epoch) / NS_PER_S
        for signal in by_topic[message.channel.topic]:
            if signal.name in data:
                value = data[signal.name]
                times, values = out[signal.key]
                times.append(t)
                values.append(math.nan if value is None else float(value))
    return out
