"""The MCAP file layer: which records a log holds, read so that damage is found and named (the log reader's
``read_contents``), and the walk over a file's top-level records by their lengths (``walk_records``, what a
resume reads to find its checkpoints without decompressing a chunk: orchestrator/checkpoint.py).

An MCAP file (https://mcap.dev/spec) protects its bytes with CRC-32s: each chunk carries the CRC of its
uncompressed records, the ``DataEnd`` record the CRC of the whole data section (magic, header, chunks,
message indexes, metadata, attachments), and the footer the CRC of the summary section (schemas, channels,
statistics, indexes). spacecosim's writer fills in all three. ``read_contents`` uses them:

* **intact** (both section CRCs match): the summary is trusted; schemas, channels, counts and chunk
  locations come from it, metadata and attachments from the records its indexes point at;
* **damaged** (a CRC fails, a record does not parse, the file's closing magic is gone): the file is read
  record by record, every chunk decompressed and checked against its own CRC; a chunk that fails is left out
  and named in ``Contents.damage`` with the channels and message counts its message index records give (or
  the summary's statistics, when the summary itself passed its CRC), so the rest of the log still reads.
  Only a chunk's own CRC vouches for it then, so a chunk whose CRC is 0 is left out too, an attachment that
  fails its own CRC (or has none), and a Message,
  Schema or Channel record between chunks (spacecosim writes none there: it is a record whose opcode a flipped
  bit changed, such as a MessageIndex read as a Message of a real channel at a real time);
* **cut short** (no footer: a process killed before it closed the file): read record by record up to the
  last complete record, ``Contents.cut`` says where and why the file ends.

Every failure inside a record is data, never an exception out of this module: decompression is capped at the
size the chunk declares (a flipped size field cannot make it allocate gigabytes), and parse errors of any kind
become damage entries.
"""

from __future__ import annotations

import heapq
import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = struct.Struct("<BQ")  # opcode, record length
FOOTER = struct.Struct("<BQQQI")  # opcode, length (20), summary start, summary offset start, summary CRC
DATA_END = struct.Struct("<BQI")  # opcode, length (4), data section CRC
MAX_CHUNK_BYTES = 1 << 30  # a chunk claiming more (uncompressed) is damaged: spacecosim writes at most 64 MiB
_BLOCK = 1 << 20


@dataclass(frozen=True)
class ChunkPlace:
    """Where one chunk is and the log-time range of the messages in it (read from them, not from its header)."""

    offset: int
    length: int
    start: int
    end: int


@dataclass
class Contents:
    """What a log holds, as read by ``read_contents``."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    chunks: list[ChunkPlace] = field(default_factory=list)
    loose: list[Message] = field(default_factory=list)  # messages outside chunks (unchunked writers)
    start: int | None = None
    end: int | None = None
    indexed: bool = False  # read through the verified summary
    cut: str | None = None  # why and where a log cut short ends
    damage: list[str] = field(default_factory=list)  # what is damaged, one entry per record


@dataclass(frozen=True)
class Walk:
    """The top-level records of an MCAP file's data section, as ``walk_records`` found them: (offset, opcode,
    length) of each whole record in file order, and where the framing broke, if it did."""

    records: list[tuple[int, int, int]]
    broken_at: int | None = None  # the offset of a record that claims more bytes than the file holds


def walk_records(data, size: int) -> Walk:
    """The records of the data section of the MCAP file whose bytes are ``data`` (``bytes`` or an ``mmap``,
    ``size`` of them), followed by their lengths from the magic on (chunks are skipped whole, never
    decompressed) up to the ``DataEnd`` or ``Footer`` record, the end of the file, or a record whose length
    runs past the end (cut short by a kill, or a length a flipped bit changed: ``broken_at``)."""
    records: list[tuple[int, int, int]] = []
    offset = MAGIC_SIZE
    while offset + RECORD_HEADER.size <= size:
        opcode, length = RECORD_HEADER.unpack_from(data, offset)
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            break
        if length > size - offset - RECORD_HEADER.size:
            return Walk(records, offset)
        records.append((offset, opcode, length))
        offset += RECORD_HEADER.size + length
    return Walk(records)


def record_name(opcode: int) -> str:
    try:
        return f"{Opcode(opcode).name.replace('_', ' ').title().replace(' ', '')} record"
    except ValueError:
        return f"record of unknown opcode 0x{opcode:02x}"


def parse_record(data: bytes) -> Any:
    """One record (header and body bytes) as an ``mcap.records`` object; chunks are not broken up."""
    return next(StreamReader(io.BytesIO(data), skip_magic=True, emit_chunks=True).records)


def split_records(data: bytes) -> list[Any]:
    """Every record of a run of whole records (a summary section), parsed; ``ValueError`` when one is cut."""
    records, offset = [], 0
    while offset < len(data):
        if len(data) - offset < RECORD_HEADER.size:
            raise ValueError(f"a record header cut at byte {offset}")
        _, length = RECORD_HEADER.unpack_from(data, offset)
        end = offset + RECORD_HEADER.size + length
        if end > len(data):
            raise ValueError(f"the record at byte {offset} runs past the end")
        records.append(parse_record(data[offset:end]))
        offset = end
    return records


def attachment_crc_holds(body: bytes) -> bool:
    """An Attachment record's body (after opcode and length) matches the CRC-32 it ends with, which covers
    every field before it (the MCAP format; 0 means not computed, which spacecosim's writer never leaves)."""
    if len(body) < 4:
        return False
    stored = int.from_bytes(body[-4:], "little")
    return stored != 0 and zlib.crc32(memoryview(body)[:-4]) == stored


def _crc(stream: BinaryIO, start: int, end: int) -> int:
    stream.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = stream.read(min(_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def chunk_records(chunk: Chunk, require_crc: bool = False) -> list[Any]:
    """The records inside a chunk, decompressed (capped at its declared size) and checked against its CRC
    (``chunk_data``); ``ValueError`` saying what is wrong otherwise."""
    data = chunk_data(chunk, require_crc)
    try:
        return breakup_chunk(Chunk(compression="", data=data, message_end_time=chunk.message_end_time,
                                   message_start_time=chunk.message_start_time, uncompressed_crc=0,
                                   uncompressed_size=len(data)))
    except Exception as exc:  # noqa: BLE001 - a record inside that does not parse
        raise ValueError(f"a record inside it cannot be read ({type(exc).__name__}: {exc})") from None


def chunk_data(chunk: Chunk, require_crc: bool = False) -> bytes:
    """The records of a chunk as bytes, decompressed (capped at its declared size) and checked against its CRC;
    ``ValueError`` saying what is wrong otherwise. A chunk whose CRC is 0 (not computed) is refused when
    ``require_crc``: nothing else vouches for its records then (the data section's CRC fails or is absent)."""
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"it declares {size} uncompressed bytes, beyond any chunk spacecosim writes")
    if require_crc and not chunk.uncompressed_crc:
        raise ValueError("its CRC is 0 (not computed; spacecosim's writer always fills it in) and no CRC of the "
                         "data section vouches for its records either, so they cannot be told intact")
    try:
        if chunk.compression == "zstd":
            import zstandard

            reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data))
            data = _read_capped(lambda n: reader.read(n), size + 1)
        elif chunk.compression == "lz4":
            import lz4.frame

            decompressor, pending = lz4.frame.LZ4FrameDecompressor(), [chunk.data]

            def piece(n: int) -> bytes:
                return b"" if decompressor.eof else decompressor.decompress(pending.pop() if pending else b"",
                                                                            max_length=n)
            data = _read_capped(piece, size + 1)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise ValueError(f"unknown compression {chunk.compression[:20]!r}")
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors of damaged bytes, whatever their type
        raise ValueError(f"its {chunk.compression} data cannot be decompressed ({type(exc).__name__})") from None
    if len(data) != size:
        raise ValueError(f"it decompresses to {len(data)}{'+' if len(data) > size else ''} bytes, not the {size} "
                         "it declares")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("its records fail the chunk's CRC")
    return data


def _read_capped(read, cap: int) -> bytes:
    """Up to ``cap`` bytes from ``read(n)``, a block at a time: memory follows the bytes that really come, not
    a size a damaged header claims."""
    parts, total = [], 0
    while total < cap:
        block = read(min(_BLOCK, cap - total))
        if not block:
            break
        parts.append(block)
        total += len(block)
    return b"".join(parts)


def chunk_messages(stream: BinaryIO, place: ChunkPlace) -> list[Message]:
    """The messages of a chunk, in log-time order (file order among equal times)."""
    stream.seek(place.offset)
    records = chunk_records(parse_record(stream.read(place.length)))
    return sorted((r for r in records if isinstance(r, Message)), key=lambda m: m.log_time)


def chunk_bytes(stream: BinaryIO, place: ChunkPlace) -> bytes:
    """The records of a chunk as bytes, decompressed and checked (``chunk_data``): for readers that parse
    them in bulk (``replay.columns``)."""
    stream.seek(place.offset)
    return chunk_data(parse_record(stream.read(place.length)))


def messages_in_time_order(stream: BinaryIO, chunks: list[ChunkPlace], keep) -> Iterator[Message]:
    """Messages of ``chunks`` accepted by ``keep(message)``, merged in log-time order (chunks may overlap in
    time: a chunk is read only when the messages before its start have been given out)."""
    pending: list[tuple[int, int, Message]] = []
    serial = 0
    for place in sorted(chunks, key=lambda c: (c.start, c.offset)):
        while pending and pending[0][0] < place.start:
            yield heapq.heappop(pending)[2]
        for message in chunk_messages(stream, place):
            if keep(message):
                heapq.heappush(pending, (message.log_time, serial, message))
                serial += 1
    while pending:
        yield heapq.heappop(pending)[2]


# ----------------------------------------------------------------------------------------------- reading


@dataclass
class _Tail:
    """The end of a finished file: footer, summary and the section CRCs."""

    footer_offset: int
    footer: Footer
    summary: list[Any] | None = None  # the summary's records, None when it is absent or failed its CRC
    data_end_offset: int | None = None
    data_ok: bool = False  # the data section's CRC matches, or is 0 (not computed)
    data_verified: bool = False  # the data section's CRC is not 0 and matches: every record in it is intact


def read_contents(stream: BinaryIO, size: int) -> Contents:
    """What the file holds (the magic is checked by the caller)."""
    contents = Contents()
    tail = _tail(stream, size, contents.damage)
    if tail is not None and tail.summary is not None and tail.data_ok and _from_summary(stream, tail, contents):
        contents.indexed = True
        return contents
    known = len(contents.damage)
    _scan(stream, size, contents, tail)
    if tail is not None and not tail.data_ok and len(contents.damage) == known and contents.damage:
        contents.damage[-1] += (": every chunk passes its own CRC, so the damage is in a record outside the chunks "
                                "(header, metadata, attachment, message index) or in the CRC itself")
    return contents


def _tail(stream: BinaryIO, size: int, damage: list[str]) -> _Tail | None:
    """Footer, summary and section CRCs of a file that ends with the MCAP magic; None for a file cut short."""
    footer_offset = size - MAGIC_SIZE - FOOTER.size
    if footer_offset < MAGIC_SIZE:
        return None
    stream.seek(footer_offset)
    raw = stream.read(FOOTER.size + MAGIC_SIZE)
    if raw[FOOTER.size:] != MAGIC:
        return None
    opcode, length, summary_start, summary_offset_start, summary_crc = FOOTER.unpack(raw[:FOOTER.size])
    if opcode != Opcode.FOOTER or length != FOOTER.size - RECORD_HEADER.size:
        damage.append(f"the footer record at byte {footer_offset} is damaged (opcode 0x{opcode:02x}, length "
                      f"{length}); read record by record")
        return None
    tail = _Tail(footer_offset, Footer(summary_start, summary_offset_start, summary_crc))
    if summary_start == 0:  # no summary: the data end is right before the footer
        tail.data_end_offset = footer_offset - DATA_END.size
    elif not MAGIC_SIZE + DATA_END.size <= summary_start <= footer_offset:
        damage.append(f"the footer's summary start ({summary_start}) lies outside the file's "
                      f"{footer_offset} bytes before it: the footer is damaged")
        return tail
    else:
        tail.data_end_offset = summary_start - DATA_END.size
        covered_end = footer_offset + RECORD_HEADER.size + 16  # through the footer's summary_offset_start
        if summary_crc and _crc(stream, summary_start, covered_end) != summary_crc:
            damage.append(f"the summary section (bytes {summary_start}–{footer_offset}: schemas, channels, "
                          "statistics, indexes) fails its CRC: not used")
        else:
            stream.seek(summary_start)
            try:
                tail.summary = split_records(stream.read(footer_offset - summary_start))
            except Exception as exc:  # noqa: BLE001 - a summary that passed (or has no) CRC but does not parse
                damage.append(f"the summary section cannot be read ({type(exc).__name__}: {exc}): not used")
    stream.seek(tail.data_end_offset)
    opcode, length, data_crc = DATA_END.unpack(stream.read(DATA_END.size))
    if opcode != Opcode.DATA_END or length != 4:
        damage.append(f"the DataEnd record at byte {tail.data_end_offset} is damaged; read record by record")
    elif data_crc and _crc(stream, 0, tail.data_end_offset) != data_crc:
        damage.append(f"the data section (bytes 0–{tail.data_end_offset}) fails its CRC")
    else:
        tail.data_ok, tail.data_verified = True, bool(data_crc)
    return tail


def _from_summary(stream: BinaryIO, tail: _Tail, contents: Contents) -> bool:
    """Fill ``contents`` from a verified summary; False (nothing changed that matters) when it has no index."""
    records = tail.summary or []
    statistics = next((r for r in records if isinstance(r, Statistics)), None)
    indexes = [r for r in records if isinstance(r, ChunkIndex)]
    if not indexes and (statistics is None or statistics.message_count):
        return False  # no usable index: read it record by record
    try:
        stream.seek(MAGIC_SIZE)
        head = stream.read(RECORD_HEADER.size)
        opcode, length = RECORD_HEADER.unpack(head)
        header = parse_record(head + stream.read(length)) if opcode == Opcode.HEADER else None
        metadata, attachments = [], []
        for index in (r for r in records if isinstance(r, MetadataIndex | AttachmentIndex)):
            stream.seek(index.offset)
            record = parse_record(stream.read(index.length))
            (metadata if isinstance(index, MetadataIndex) else attachments).append(record)
    except Exception as exc:  # noqa: BLE001 - verified bytes that still do not parse: a writer's bug
        contents.damage.append(f"a record the summary points at cannot be read ({type(exc).__name__}: {exc})")
        return False
    contents.header = header if isinstance(header, Header) else None
    contents.schemas = {r.id: r for r in records if isinstance(r, Schema)}
    contents.channels = {r.id: r for r in records if isinstance(r, Channel)}
    contents.metadata = [m for m in metadata if isinstance(m, Metadata)]
    contents.attachments = [a for a in attachments if isinstance(a, Attachment)]
    contents.chunks = [ChunkPlace(i.chunk_start_offset, i.chunk_length, i.message_start_time, i.message_end_time)
                       for i in indexes]
    if statistics is not None:
        contents.counts = dict(statistics.channel_message_counts)
        if statistics.message_count:
            contents.start, contents.end = statistics.message_start_time, statistics.message_end_time
    return True


def _scan(stream: BinaryIO, size: int, contents: Contents, tail: _Tail | None) -> None:
    """One pass over the data section: every chunk decompressed and checked; damaged records named and skipped.

    Unless the data section's CRC verified every byte, only a chunk's own CRC vouches for what it holds, and
    nothing for the records between chunks: a Message, Schema or Channel record there (spacecosim's writer puts
    none there; a MessageIndex record with one bit flipped in its opcode parses as a Message of a real channel
    and time) is damage, left out, and so is a chunk whose CRC is 0 and a DataEnd or Footer before the end of
    the data section (a flipped opcode that would end the scan early)."""
    finished = tail is not None
    verified = tail is not None and tail.data_verified
    trusted = tail.summary if tail is not None else None  # passed its CRC: schemas and channels to fall back on
    end_of_data = tail.footer_offset if tail is not None else size
    loss = _Loss(contents, trusted)
    stream.seek(MAGIC_SIZE)
    offset = MAGIC_SIZE
    while True:
        head = stream.read(RECORD_HEADER.size)
        if not head:
            contents.cut = (f"the file ends after {offset} bytes, after a complete record, without the summary and "
                            "footer a finished log has: the process that wrote it did not close it")
            break
        if len(head) < RECORD_HEADER.size:
            contents.cut = _cut_message(offset, size, "a record header")
            break
        opcode, length = RECORD_HEADER.unpack(head)
        if length > end_of_data - offset - RECORD_HEADER.size:
            if finished:
                contents.damage.append(f"the {record_name(opcode)} at byte {offset} claims {length} bytes, past the "
                                       f"end of the data ({end_of_data}): damaged; the records after it are lost")
            else:
                contents.cut = _cut_message(offset, size, f"a {record_name(opcode)}")
            break
        body = stream.read(length)
        at = offset
        offset += RECORD_HEADER.size + length
        try:
            record = parse_record(head + body)
        except Exception as exc:  # noqa: BLE001 - a damaged record, whatever the error: skip it, framing holds
            loss.close()
            contents.damage.append(f"the {record_name(opcode)} at byte {at} cannot be read "
                                   f"({type(exc).__name__}); skipped")
            continue
        if isinstance(record, MessageIndex):
            loss.index(record)
            continue
        loss.close()
        if isinstance(record, DataEnd | Footer):  # the end of the data section (the summary is the tail's)
            if finished and tail.data_end_offset is not None and at < tail.data_end_offset:
                contents.damage.append(f"the {record_name(opcode)} at byte {at} lies before the end of the data "
                                       f"section (byte {tail.data_end_offset}): a damaged record; skipped")
                continue
            if not finished:
                contents.damage.append(f"the file has a {record_name(opcode)} at byte {at} but no intact footer "
                                       "and closing magic at its end")
            break
        if isinstance(record, Chunk):
            problem = _take_chunk(record, at, RECORD_HEADER.size + length, contents, require_crc=not verified)
            if problem is not None:
                loss.open(problem)
        elif isinstance(record, Attachment) and not verified and not attachment_crc_holds(body):
            contents.damage.append(f"the Attachment record at byte {at} ({record.name!r}) fails its CRC-32: "
                                   "damaged; left out")
        elif isinstance(record, Message | Schema | Channel) and not verified:
            contents.damage.append(f"the {record_name(opcode)} at byte {at} lies between chunks, where spacecosim's "
                                   "writer puts none, and no CRC vouches for it: a damaged record (a flipped "
                                   "opcode); left out")
        else:
            _take(contents, record)
    loss.close()
    if trusted is not None:
        _use_trusted_summary(trusted, contents)


class _Loss:
    """The damage entry of a damaged chunk, completed by the message index records that follow it (one per
    channel, each listing the messages the chunk held)."""

    def __init__(self, contents: Contents, trusted: list[Any] | None):
        self.contents, self.trusted = contents, trusted or []
        self.what: str | None = None
        self.lost: dict[int, int] = {}

    def open(self, what: str) -> None:
        self.close()
        self.what = what

    def index(self, record: MessageIndex) -> None:
        if self.what is not None:
            self.lost[record.channel_id] = self.lost.get(record.channel_id, 0) + len(record.records)

    def close(self) -> None:
        if self.what is None:
            return
        channels = {r.id: r for r in self.trusted if isinstance(r, Channel)} | self.contents.channels
        names = ", ".join(f"{channels[c].topic if c in channels else f'channel #{c}'} ({n})"
                          for c, n in sorted(self.lost.items()))
        self.contents.damage.append(f"{self.what}; its messages are lost: {names}" if names else
                                    f"{self.what}; its messages are lost (no message index names them)")
        self.what, self.lost = None, {}


def _use_trusted_summary(trusted: list[Any], contents: Contents) -> None:
    """A summary that passed its CRC names the channels defined only inside a damaged chunk, and its statistics
    say how many messages of each channel cannot be read."""
    for record in trusted:
        if isinstance(record, Schema):
            contents.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            contents.channels.setdefault(record.id, record)
    statistics = next((r for r in trusted if isinstance(r, Statistics)), None)
    if statistics is None:
        return
    for channel_id, expected in sorted(statistics.channel_message_counts.items()):
        found = contents.counts.get(channel_id, 0)
        if found < expected:
            topic = contents.channels[channel_id].topic if channel_id in contents.channels else f"#{channel_id}"
            contents.damage.append(f"channel {topic}: {expected - found} of its {expected} messages (by the "
                                   "summary's statistics) cannot be read")


def _take_chunk(chunk: Chunk, offset: int, length: int, contents: Contents, require_crc: bool) -> str | None:
    """Take the records of a chunk; the damage entry's start when it is damaged."""
    try:
        records = chunk_records(chunk, require_crc)
    except ValueError as exc:
        return (f"the Chunk record at byte {offset} (log times {chunk.message_start_time}–"
                f"{chunk.message_end_time} by its header) is damaged: {exc}")
    times = [r.log_time for r in records if isinstance(r, Message)]
    if times:
        contents.chunks.append(ChunkPlace(offset, length, min(times), max(times)))
    for record in records:
        _take(contents, record, in_chunk=True)
    return None


def _take(contents: Contents, record: Any, in_chunk: bool = False) -> None:
    if isinstance(record, Header):
        contents.header = record
    elif isinstance(record, Schema):
        contents.schemas[record.id] = record
    elif isinstance(record, Channel):
        contents.channels[record.id] = record
    elif isinstance(record, Message):
        contents.counts[record.channel_id] = contents.counts.get(record.channel_id, 0) + 1
        contents.start = record.log_time if contents.start is None else min(contents.start, record.log_time)
        contents.end = record.log_time if contents.end is None else max(contents.end, record.log_time)
        if not in_chunk:
            contents.loose.append(record)
    elif isinstance(record, Metadata):
        contents.metadata.append(record)
    elif isinstance(record, Attachment):
        contents.attachments.append(record)


def _cut_message(offset: int, size: int, what: str) -> str:
    return (f"the file ends inside {what} that starts at byte {offset} (the last {size - offset} of its {size} "
            "bytes are an incomplete record, left out): the process that wrote it was stopped mid-write; "
            "read up to the last complete record")
