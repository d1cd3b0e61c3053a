"""Recorded signals as columns on one time base, read in bulk: what ``orchestrator.api`` (``Log.arrays``,
``Log.signals``) and ``replay plot`` (``series``) read (docs/api.md, "Signals as a DataFrame": reading speed
and memory).

**Rows** (``general_columns``, the reference: one message at a time through ``RunLog.messages``, as
``replay export``'s ``export.rows``): one row per distinct log time of the chosen signals' channels, in time
order; its ``sim_time_s`` is the value recorded in the first message of that time (``RunLog.messages``'
order: log time, then chunk order, then file order); a signal's value at a row is that of its channel's
message at that time (the last, should there be two), a gap where its channel has none.

**In bulk** (``read_columns``): an FMU channel's message is ROS 1 of a fixed layout when its schema has no
``string`` (nor array, constant or nested) field: ``float64 sim_time_s`` then the fields, little-endian, each
of a fixed size (orchestrator/recorder.py ``signal_schema``, docs/logs.md). Each chunk ``RunLog.messages``
reads is decompressed and checked as it reads it (``RunLog.chunk_data``), its records walked once (opcode,
length, channel: no decoding), and the messages of each chosen fixed-layout channel viewed as a numpy
structured array; only the chosen fields are copied out, chunk by chunk, so the memory is the columns. A
channel with a string decodes its messages one by one with its ROS 1 decoder, as ``RunLog.messages`` does.
The rows are then aligned as above, with numpy.

Whatever the bulk reading does not cover is read by ``general_columns`` instead (which raises what it raises,
so errors are today's): messages outside chunks, a message whose length is not its channel's layout, a
message that does not decode, a topic with two channels, a chunk whose records do not walk to its end.
tests/orchestrator/test_columns.py proves both readings equal (hypothesis, over generated logs).
"""

from __future__ import annotations

import math
import re
import struct
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import SpacecosimError
from ..logformat import FMU_MESSAGE_ENCODING, FMU_SCHEMA_ENCODING, SCHEMA_PREFIX
from .reader import LogChannel, LogMessage, RunLog, Signal

if TYPE_CHECKING:
    import numpy as np

TIME_FIELD = "sim_time_s"
# ROS 1 fixed-size types -> numpy (little-endian, as the ROS 1 wire format); genpy decodes "bool" as bool(uint8)
_NUMPY = {"float64": "<f8", "float32": "<f4", "int8": "i1", "uint8": "u1", "byte": "i1", "char": "u1",
          "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
          "bool": "u1"}
_LINE = re.compile(r"([A-Za-z][A-Za-z0-9_]*)\s+([A-Za-z][A-Za-z0-9_]*)")
_MESSAGE = 0x05  # mcap.opcode.Opcode.MESSAGE
_HEAD = struct.Struct("<BQH")  # record opcode, length; a message's channel id
_PREFIX = 9 + 2 + 4 + 8 + 8  # record header, channel id, sequence, log time, publish time: then the data
_MOST_RESERVED = 1 << 24  # values reserved for a column at most (a count of a damaged log's summary: grown past)


@dataclass
class Columns:
    """Rows of signals: ``log_time_ns`` (int64) and ``sim_time_s`` (float64) per row; per signal (in the order
    asked) a float64 column with NaN in its gaps (Booleans 0/1), or for a String signal a list with None in its
    gaps; ``filled``: the rows that hold a value, per signal."""

    log_time_ns: np.ndarray
    sim_time_s: np.ndarray
    values: list[Any]
    filled: list[int]
    messages: int  # the messages read (more than the rows when channels share times, or one wrote twice at one)

    def __len__(self) -> int:
        return len(self.log_time_ns)


def general_columns(log: RunLog, signals: Sequence[Signal]) -> Columns:
    """The rows of ``signals`` read message by message through ``RunLog.messages`` (module docstring)."""
    import numpy as np

    by_topic: dict[str, list[tuple[int, Signal]]] = {}
    for index, signal in enumerate(signals):
        by_topic.setdefault(f"/{signal.fmu}", []).append((index, signal))
    log_times = array("q")
    sim_times = array("d")
    numeric = [s.type != "string" for s in signals]
    columns: list[Any] = [array("d") if n else [] for n in numeric]
    filled = [0] * len(signals)
    last = [-1] * len(signals)  # the last row a column got a value at
    row = -1
    current: int | None = None
    messages = 0
    for message in log.messages(topics=list(by_topic)):
        data = message.decode()
        messages += 1
        if message.log_time != current:
            current = message.log_time
            row += 1
            log_times.append(current)
            sim_times.append(float(data.get(TIME_FIELD, log.sim_time_s(current))))
            for column, is_number in zip(columns, numeric, strict=True):  # a gap until a value comes
                column.append(math.nan if is_number else None)
        for index, signal in by_topic[message.channel.topic]:
            if signal.name in data:
                value = data[signal.name]
                if numeric[index]:
                    value = math.nan if value is None else float(value)
                columns[index][row] = value
                if last[index] != row:
                    filled[index] += 1
                    last[index] = row
    return Columns(np.frombuffer(log_times, dtype=np.int64).copy() if len(log_times) else np.empty(0, np.int64),
                   np.frombuffer(sim_times, dtype=np.float64).copy() if len(sim_times) else np.empty(0),
                   [np.frombuffer(c, dtype=np.float64).copy() if n and len(c) else np.empty(0) if n else c
                    for c, n in zip(columns, numeric, strict=True)], filled, messages)


def fixed_layout(channel: LogChannel) -> list[tuple[str, str, bool]] | None:
    """``[(field, numpy type, is bool), …]`` of a channel's messages when they are ROS 1 of a fixed layout
    starting with ``float64 sim_time_s`` (module docstring), else None."""
    if (channel.message_encoding != FMU_MESSAGE_ENCODING or channel.schema_encoding != FMU_SCHEMA_ENCODING
            or not channel.schema_name.startswith(SCHEMA_PREFIX) or channel.decoder is None):
        return None
    try:
        text = channel.schema_data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    fields: list[tuple[str, str, bool]] = []
    for line in text.splitlines():
        if "=" in line:  # a constant (TYPE NAME=VALUE), or the separator of a nested message's definition
            return None
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = _LINE.fullmatch(line)
        if match is None or match[1] not in _NUMPY:  # a string, an array, a nested message
            return None
        fields.append((match[2], _NUMPY[match[1]], match[1] == "bool"))
    names = [name for name, _, _ in fields]
    if not fields or fields[0][:2] != (TIME_FIELD, "<f8") or len(set(names)) != len(names):
        return None
    return fields


class _Fallback(Exception):
    """Something the bulk reading does not cover: read message by message instead."""


class _Growing:
    """A column filled chunk by chunk into one array of the size the log's statistics give its channel (grown
    if more come): no per-chunk pieces to join, so the memory is the column's. Strings: a list."""

    def __init__(self, kind: str | None, capacity: int):
        import numpy as np

        self.data: Any = [] if kind is None else np.empty(capacity, dtype=kind)
        self.size = 0

    def extend(self, values: Any) -> None:
        if isinstance(self.data, list):
            self.data.extend(values)
            return
        end = self.size + len(values)
        if end > len(self.data):
            import numpy as np

            grown = np.empty(max(end, 2 * len(self.data)), dtype=self.data.dtype)
            grown[:self.size] = self.data[:self.size]
            self.data = grown
        self.data[self.size:end] = values  # a cast as ``astype`` casts (uint64 log time -> int64, … -> float64)
        self.size = end

    def take(self) -> Any:
        """The column (a copy only when the statistics promised more than came), and let go of it."""
        data, self.data = self.data, []
        if isinstance(data, list) or len(data) == self.size:
            return data
        return data[:self.size].copy()


@dataclass
class _Wanted:
    """One chosen channel: its signals (index into the columns, field), its layout (None: decoded one by one)
    and its columns as they are read: log times, simulated times, serials (the order of the messages among
    channels: chunk rank, offset in the chunk), one per signal."""

    channel: LogChannel
    signals: list[tuple[int, Signal, str]]
    layout: list[tuple[str, str, bool]] | None
    dtype: Any = None
    log_times: _Growing = None  # type: ignore[assignment]
    sim_times: _Growing = None  # type: ignore[assignment]
    serials: _Growing = None  # type: ignore[assignment]
    columns: list[_Growing] = None  # type: ignore[assignment]

    def start(self, many: bool) -> None:
        capacity = min(self.channel.message_count, _MOST_RESERVED)
        self.log_times, self.sim_times = _Growing("<i8", capacity), _Growing("<f8", capacity)
        self.serials = _Growing("<i8", capacity if many else 0)
        self.columns = [_Growing(None if signal.type == "string" else "<f8", capacity)
                        for _, signal, _ in self.signals]


def read_columns(log: RunLog, signals: Sequence[Signal]) -> Columns:
    """The rows of ``signals`` (module docstring), in bulk where the bulk reading covers the log, else
    ``general_columns``."""
    try:
        return _bulk_columns(log, signals)
    except _Fallback:
        return general_columns(log, signals)


def _wanted(log: RunLog, signals: Sequence[Signal]) -> dict[int, _Wanted]:
    import numpy as np

    wanted: dict[int, _Wanted] = {}
    by_topic: dict[str, _Wanted] = {}
    for index, signal in enumerate(signals):
        topic = f"/{signal.fmu}"
        entry = by_topic.get(topic)
        if entry is None:
            channel = log.channels.get(topic)
            if channel is None:
                raise _Fallback
            layout = fixed_layout(channel)
            entry = _Wanted(channel, [], layout)
            if layout is not None:
                entry.dtype = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                                        ("log_time", "<u8"), ("publish_time", "<u8"),
                                        *((f"f_{name}", kind) for name, kind, _ in layout)])
            by_topic[topic] = wanted[channel.id] = entry
        fields = dict(zip((s.name for s in entry.channel.signals), entry.channel.fields, strict=False))
        if signal.name not in fields or (entry.layout is not None and
                                         f"f_{fields[signal.name]}" not in (entry.dtype.names or ())):
            raise _Fallback
        entry.signals.append((index, signal, fields[signal.name]))
    topics = [c.topic for c in log.channels_by_id().values()]
    if any(topics.count(w.channel.topic) != 1 for w in wanted.values()):  # a topic of two channels
        raise _Fallback
    return wanted


def _bulk_columns(log: RunLog, signals: Sequence[Signal]) -> Columns:
    import numpy as np

    wanted = _wanted(log, signals)
    chunks = log.chunk_data()
    if chunks is None:
        raise _Fallback
    many = len(wanted) > 1  # several channels: a row's sim_time_s is its first message's (by serial)
    for entry in wanted.values():
        entry.start(many)
    for rank, data in enumerate(chunks):
        offsets: dict[int, list[int]] = {channel_id: [] for channel_id in wanted}
        _walk(data, offsets)
        for channel_id, found in offsets.items():
            if found:
                _take(wanted[channel_id], data, np.array(found, dtype=np.int64), rank, many)
    return _align(wanted, len(signals))


def _walk(data: bytes, offsets: dict[int, list[int]]) -> None:
    """The offsets of the messages of ``offsets``' channels among the records ``data`` holds."""
    unpack, end, pos = _HEAD.unpack_from, len(data), 0
    get = offsets.get
    try:
        while pos < end:
            opcode, length, channel_id = unpack(data, pos)
            if opcode == _MESSAGE:
                found = get(channel_id)
                if found is not None:
                    found.append(pos)
            pos += 9 + length
    except struct.error:  # a record cut at the chunk's end
        raise _Fallback from None
    if pos != end:
        raise _Fallback


def _take(entry: _Wanted, data: bytes, offsets: np.ndarray, rank: int, many: bool) -> None:
    """Copy the chosen fields of the messages at ``offsets`` of one chunk onto ``entry``'s columns."""
    import numpy as np

    if entry.layout is None:
        _take_decoded(entry, data, offsets, rank, many)
        return
    buffer = np.frombuffer(data, dtype=np.uint8)
    lengths = buffer[offsets[:, None] + np.arange(1, 9)].view("<u8").ravel()
    if (lengths != entry.dtype.itemsize - 9).any():  # the walk found each record inside the chunk
        raise _Fallback
    records = buffer[offsets[:, None] + np.arange(entry.dtype.itemsize)].view(entry.dtype).ravel()
    entry.log_times.extend(records["log_time"])
    entry.sim_times.extend(records[f"f_{TIME_FIELD}"])
    if many:
        entry.serials.extend(offsets + (rank << 32))
    bools = {name for name, _, is_bool in entry.layout if is_bool}
    for (_, _, name), column in zip(entry.signals, entry.columns, strict=True):
        values = records[f"f_{name}"]
        column.extend(values != 0 if name in bools else values)  # genpy: bool(uint8)


def _take_decoded(entry: _Wanted, data: bytes, offsets: np.ndarray, rank: int, many: bool) -> None:
    """A channel with strings: each message decoded by its channel's ROS 1 decoder (``LogMessage.decode``)."""
    import numpy as np

    log_times, sim_times = [], []
    piece: list[list[Any]] = [[] for _ in entry.signals]
    numeric = [signal.type != "string" for _, signal, _ in entry.signals]
    for pos in offsets.tolist():
        _, length, _, _, log_time, _ = struct.unpack_from("<BQHIQQ", data, pos)
        message = LogMessage(entry.channel, log_time, data[pos + _PREFIX:pos + 9 + length])
        try:
            decoded = message.decode()
        except SpacecosimError:
            raise _Fallback from None  # the message-by-message reading says what is wrong, as today
        if TIME_FIELD not in decoded or any(signal.name not in decoded for _, signal, _ in entry.signals):
            raise _Fallback
        log_times.append(log_time)
        sim_times.append(float(decoded[TIME_FIELD]))
        for values, (_, signal, _), is_number in zip(piece, entry.signals, numeric, strict=True):
            value = decoded[signal.name]
            values.append((math.nan if value is None else float(value)) if is_number else value)
    entry.log_times.extend(np.array(log_times, dtype=np.int64))
    entry.sim_times.extend(np.array(sim_times, dtype=np.float64))
    if many:
        entry.serials.extend(offsets + (rank << 32))
    for column, values, is_number in zip(entry.columns, piece, numeric, strict=True):
        column.extend(np.array(values, dtype=np.float64) if is_number else values)


def _align(wanted: dict[int, _Wanted], count: int) -> Columns:
    """The rows of the channels' messages (module docstring: ``general_columns``' rows)."""
    import numpy as np

    channels, messages = [], 0
    for entry in wanted.values():
        times, sims, serials = entry.log_times.take(), entry.sim_times.take(), entry.serials.take()
        columns = [column.take() for column in entry.columns]
        if len(times) > 1 and (times[1:] < times[:-1]).any():  # chunks overlapping in time: sort, stably
            order = np.argsort(times, kind="stable")
            times, sims = times[order], sims[order]
            serials = serials[order] if len(serials) else serials
            columns = [c[order] if isinstance(c, np.ndarray) else [c[i] for i in order.tolist()] for c in columns]
        channels.append((entry, times, sims, serials, columns))
        messages += len(times)
    if len(channels) == 1:
        row_times = channels[0][1]
        if len(row_times) > 1 and not (row_times[1:] != row_times[:-1]).all():
            row_times = np.unique(row_times)
    else:
        row_times = np.unique(np.concatenate([times for _, times, _, _, _ in channels]))
    rows = len(row_times)
    row_sims = np.empty(rows)
    values: list[Any] = [None] * count
    filled = [0] * count
    best = np.full(rows, np.iinfo(np.int64).max, dtype=np.int64)
    for entry, times, sims, serials, columns in channels:
        change = times[1:] != times[:-1]
        if len(times) == rows and change.all():  # one message at every row (sorted times, within the rows)
            where, first, last = None, slice(None), slice(None)
        else:  # the first and the last message of each time (none for a channel without messages)
            first = np.concatenate(([True], change))[:len(times)]
            last = np.concatenate((change, [True]))[:len(times)]
            where = np.searchsorted(row_times, times)
        if len(channels) == 1:
            row_sims = sims[first] if where is not None else sims
        else:
            at = where[first] if where is not None else np.arange(rows)
            earlier = serials[first] < best[at]
            best[at[earlier]] = serials[first][earlier]
            row_sims[at[earlier]] = sims[first][earlier]
        for (index, signal, _), column in zip(entry.signals, columns, strict=True):
            if where is None:
                values[index] = column
                filled[index] = rows
                continue
            at = where[last]
            if signal.type == "string":
                out = [None] * rows
                for row, value in zip(at.tolist(), (v for v, keep in zip(column, last.tolist(), strict=True)
                                                    if keep), strict=True):
                    out[row] = value
            else:
                out = np.full(rows, math.nan)
                out[at] = column[last]
            values[index] = out
            filled[index] = len(at)
    return Columns(np.asarray(row_times, dtype=np.int64), np.asarray(row_sims, dtype=np.float64), values, filled,
                   messages)


def series(log: RunLog, signals: Sequence[Signal]) -> dict[str, tuple[list[float], list[float]]]:
    """``reader.series`` (per signal key: simulated times [s] from log time, and values; String signals
    refused), read in bulk one FMU at a time where that gives the same (no FMU wrote twice at one time), else
    by ``reader.series``."""
    from .reader import NS_PER_S
    from .reader import series as message_series

    if any(signal.type == "string" for signal in signals):
        return message_series(log, signals)  # which refuses them, as before
    by_fmu: dict[str, list[Signal]] = {}
    for signal in signals:
        by_fmu.setdefault(signal.fmu, []).append(signal)
    out: dict[str, tuple[list[float], list[float]]] = {}
    epoch = log.run.epoch_ns
    for group in by_fmu.values():
        columns = read_columns(log, group)
        if columns.messages != len(columns):
            out.update(message_series(log, group))
            continue
        times = [(t - epoch) / NS_PER_S for t in columns.log_time_ns.tolist()]  # Python's exact int division
        for signal, values in zip(group, columns.values, strict=True):
            out[signal.key] = (list(times), values.tolist())
    return {signal.key: out[signal.key] for signal in signals}
