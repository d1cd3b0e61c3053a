"""Damaged logs (issue 13): a bit flipped in the summary or in a chunk is reported as damage — which record,
which channel — instead of "finished", never as a traceback; malformed foreign metadata is a LogFormatError;
the plain-mcap recipe of docs/logs.md reads a cut-short log. The logs are real ones written by the recorder
(foxglove's MCAP writer) from a scenario of the linear test FMU, without loading it."""

from __future__ import annotations

import json
import re
import struct
import zlib

import pytest
from fuzz.mutations import make_logs
from helpers import REPO_ROOT, read_log_messages

from orchestrator.cli import main
from orchestrator.errors import LogFormatError
from orchestrator.replay.reader import open_log

DATA_END = b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00"  # the DataEnd record's opcode and length


@pytest.fixture(scope="module")
def logs(tmp_path_factory, linear_fmu) -> dict[str, tuple[bytes, set]]:
    return make_logs(tmp_path_factory.mktemp("damage"), linear_fmu)


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of every record of an MCAP file, from its framing alone."""
    found, offset = [], 8
    while offset < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, offset)
        found.append((offset, opcode, length))
        offset += 9 + length
    return found


def flipped(data: bytes, offset: int, bit: int = 0) -> bytes:
    damaged = bytearray(data)
    damaged[offset] ^= 1 << bit
    return bytes(damaged)


def messages(log) -> set:
    return {(m.channel.topic, m.log_time, json.dumps(m.decode(), sort_keys=True)) for m in log.messages()}


def test_an_intact_log_is_finished_and_reads_every_message(logs, tmp_path):
    path = tmp_path / "intact.mcap"
    path.write_bytes(logs["zstd"][0])
    with open_log(path) as log:
        assert log.status == "finished" and log.finished and log.damage == []
        assert messages(log) == logs["zstd"][1] and len(logs["zstd"][1]) == 123  # 2 × 60 + 3 events


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_a_flip_in_the_summary_schema_record_is_damage_and_the_data_still_reads(logs, tmp_path, capsys,
                                                                               compression):
    data, written = logs[compression]
    schema = next(o for o, opcode, _ in records(data) if opcode == 0x03 and o > data.rfind(DATA_END))
    path = tmp_path / "summary.mcap"
    path.write_bytes(flipped(data, schema + 9 + 2 + 4 + 3))  # a letter of its name, "spacecosim/a"
    with open_log(path) as log:
        assert log.status == "damaged" and not log.finished
        assert log.damage == [f"the summary section (bytes {schema}–{len(data) - 37}: schemas, channels, "
                              "statistics, indexes) fails its CRC: not used"]
        assert messages(log) == written  # every chunk is intact: nothing lost
    for command in (["info"], ["info", "--json"], ["export"], ["plot", "a.y", "-o", str(tmp_path / "p.png")]):
        code = main(["replay", command[0], str(path), *command[1:]])
        out, err = capsys.readouterr()
        assert code == 0 and "Traceback" not in err and "is damaged (1 finding(s))" in err
    main(["replay", "info", str(path)])
    assert "status       DAMAGED: 1 finding(s)" in capsys.readouterr().out


def test_a_flip_in_a_chunk_names_the_chunk_and_the_channels_it_held(logs, tmp_path, capsys):
    data, written = logs["zstd"]
    chunks = [(o, length) for o, opcode, length in records(data) if opcode == 0x06]
    offset, length = chunks[2]
    path = tmp_path / "chunk.mcap"
    path.write_bytes(flipped(data, offset + 9 + length - 5))  # inside its compressed records
    with open_log(path) as log:
        data_end = data.rfind(DATA_END)
        assert log.status == "damaged" and log.damage[0] == f"the data section (bytes 0–{data_end}) fails its CRC"
        lost = re.fullmatch(rf"the Chunk record at byte {offset} \(log times \d+–\d+ by its header\) is damaged: "
                            r".+; its messages are lost: (.+)", log.damage[1])
        assert lost is not None, log.damage
        counts = dict(re.findall(r"(/\w+) \((\d+)\)", lost[1]))
        read = messages(log)
        assert read < written  # what is read was written; the chunk's messages are missing
        missing = written - read
        assert {topic: str(sum(1 for m in missing if m[0] == topic)) for topic in counts} == counts
        assert len(log.damage) == 2 + len(counts)  # and the summary's statistics per channel
        assert all(f"channel {t}: {n} of its" in "\n".join(log.damage) for t, n in counts.items())
    main(["replay", "info", str(path)])
    out = capsys.readouterr().out
    assert "status       DAMAGED" in out and "finished" not in out.splitlines()[1]


def test_a_flip_that_loses_the_chunk_defining_a_channel_still_names_that_channel(logs, tmp_path):
    """The chunk holding /b's Schema and Channel records is lost: the summary (CRC intact) still defines /b, so
    its messages in the other chunks still read."""
    data, written = logs["none"]
    first_b = next(o for o, opcode, length in records(data) if opcode == 0x06
                   and b"spacecosim/b" in data[o:o + 9 + length])
    path = tmp_path / "channel.mcap"
    path.write_bytes(flipped(data, data.index(b"spacecosim/b", first_b)))
    with open_log(path) as log:
        assert log.status == "damaged" and log.channels["/b"].schema_name == "spacecosim/b"
        assert log.damage[1].startswith(f"the Chunk record at byte {first_b} ")
        read = messages(log)
        assert read < written and {m for m in written if m[0] == "/b"} <= read


@pytest.mark.parametrize("where", ["footer", "data end", "magic"])
def test_a_flip_in_the_tail_of_the_file_is_damage_not_finished(logs, tmp_path, where):
    data, written = logs["lz4"]
    offset = {"footer": len(data) - 8 - 29 + 9 + 16, "data end": data.rfind(DATA_END) + 9,
              "magic": len(data) - 3}[where]
    path = tmp_path / "tail.mcap"
    path.write_bytes(flipped(data, offset, 3))
    with open_log(path) as log:
        assert log.status == "damaged" and messages(log) == written


def test_malformed_foreign_metadata_is_a_log_format_error(tmp_path, capsys):
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="someone else")
        writer.add_metadata("spacecosim", {"epoch_utc": "2010-03-01T00:00:00Z", "step_ns": "1000"})
        writer.add_metadata("fmu.a", {"step_multiple": "x"})
        writer.finish()
    with pytest.raises(LogFormatError, match="'fmu.a' metadata record .* step_multiple: not JSON"):
        open_log(path)
    assert main(["replay", "info", str(path)]) == 1
    assert "step_multiple" in capsys.readouterr().err


def _recipe() -> str:
    text = (REPO_ROOT / "docs" / "logs.md").read_text()
    return text.split("<!-- recipe: cut-short -->\n```python\n", 1)[1].split("```", 1)[0]


def test_the_plain_mcap_recipe_of_the_docs_reads_a_cut_short_log(logs, tmp_path):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    data, written = logs["zstd"]
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: len(data) // 2])
    with open(path, "rb") as stream, pytest.raises(McapError):  # what the docs warn of
        list(make_reader(stream).iter_messages())
    namespace: dict = {}
    exec(compile(_recipe(), "docs/logs.md", "exec"), namespace)  # noqa: S102 - the documented code, verbatim
    found = namespace["read_messages"](path)
    read = {(topic, t, json.dumps(values, sort_keys=True)) for topic, t, values in found}
    with open_log(path) as log:
        assert log.status == "cut short"
        assert read == messages(log) and 0 < len(read) < len(written) and read <= written
    full = tmp_path / "full.mcap"
    full.write_bytes(data)
    assert namespace["read_messages"](full) == read_log_messages(full)  # and a finished log whole


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_a_message_index_whose_opcode_lost_a_bit_is_damage_not_a_message(logs, tmp_path, compression):
    """0x07 (MessageIndex) with bit 1 flipped is 0x05 (Message): its body parses as a message of the channel it
    indexes, at the time of that chunk's first message, with the index entries as data. The fuzzer found one
    such message read as if written; nothing but a chunk's own CRC vouches for a damaged file's records, so a
    Message between chunks is damage. Bit 3 makes a DataEnd (0x0F), which must not end the scan early."""
    data, written = logs[compression]
    indexes = [o for o, opcode, _ in records(data) if opcode == 0x07 and o < data.rfind(DATA_END)]
    assert len(indexes) > 10
    path = tmp_path / "index.mcap"
    for offset in indexes:
        for bit in (1, 3):
            path.write_bytes(flipped(data, offset, bit))
            with open_log(path) as log:
                assert log.status == "damaged", (offset, bit)
                assert messages(log) == written, (offset, bit)  # the index is lost, every message still reads
                what = "lies between chunks" if bit == 1 else "before the end of the data section"
                assert any(f"at byte {offset} " in d and what in d for d in log.damage), log.damage


@pytest.mark.slow  # 8 s of CPU
def test_bits_flipped_inside_zstd_chunk_payloads_never_read_as_other_messages(logs, tmp_path):
    """Every third byte of the compressed records of every zstd chunk, one bit each: the log reads as damaged, that
    chunk named and its messages left out (or all of them, when zstd ignores that bit and the chunk's CRC
    holds), or is refused; what it reads was written."""
    data, written = logs["zstd"]
    path = tmp_path / "payload.mcap"
    outcomes: dict[str, int] = {}
    for offset, opcode, length in records(data):
        if opcode != 0x06 or offset > data.rfind(DATA_END):
            continue
        for position in range(_payload_start(data, offset), offset + 9 + length, 3):  # 1 300 of 3 900
            path.write_bytes(flipped(data, position, position % 8))
            try:
                with open_log(path) as log:
                    status, read, damage = log.status, messages(log), "\n".join(log.damage)
            except LogFormatError:
                status, read, damage = "refused", set(), ""
            assert status in ("damaged", "refused") and read <= written, (position, status)
            if status == "damaged" and read != written:
                assert f"the Chunk record at byte {offset} " in damage, (position, damage)
            kind = status if read != written else "damaged, all read"  # a bit zstd ignores: the chunk's CRC holds
            outcomes[kind] = outcomes.get(kind, 0) + 1
    assert outcomes["damaged"] > 1000 and outcomes["damaged"] > 10 * outcomes.get("damaged, all read", 0), outcomes


def _payload_start(data: bytes, chunk: int) -> int:
    """Where the (compressed) records of the Chunk record at ``chunk`` start: after its start and end times,
    uncompressed size and CRC, compression string and records length."""
    at = chunk + 9 + 8 + 8 + 8 + 4
    return at + 4 + struct.unpack_from("<I", data, at)[0] + 8


def _with_chunk_crc_zero(data: bytes, chunk: int, *, fix_data_crc: bool) -> bytes:
    damaged = bytearray(data)
    damaged[chunk + 9 + 24:chunk + 9 + 28] = bytes(4)
    if fix_data_crc:  # as a writer that leaves chunk CRCs out but computes the data section's would
        data_end = data.rfind(DATA_END)
        damaged[data_end + 9:data_end + 13] = struct.pack("<I", zlib.crc32(damaged[:data_end]))
    return bytes(damaged)


def test_a_chunk_whose_crc_is_zero_reads_when_the_data_section_crc_vouches_for_it_and_is_left_out_otherwise(
        logs, tmp_path):
    """CRC 0 means "not computed". With the data section's CRC matching, the chunk is read (finished, every
    message); in a file whose data section fails its CRC nothing tells whether that chunk is the damaged part,
    so it is left out and named (spacecosim's writer always fills the chunk CRC in)."""
    data, written = logs["zstd"]
    chunk = [o for o, opcode, _ in records(data) if opcode == 0x06][3]
    path = tmp_path / "crc0.mcap"
    path.write_bytes(_with_chunk_crc_zero(data, chunk, fix_data_crc=True))
    with open_log(path) as log:
        assert log.status == "finished" and messages(log) == written
    for position in (None, _payload_start(data, chunk) + 40):
        damaged = _with_chunk_crc_zero(data, chunk, fix_data_crc=False)
        path.write_bytes(damaged if position is None else flipped(damaged, position, 2))
        with open_log(path) as log:
            assert log.status == "damaged"
            assert any(d.startswith(f"the Chunk record at byte {chunk} ") and "its CRC is 0" in d
                       for d in log.damage), log.damage
            read = messages(log)
            assert read < written


def test_an_attachment_that_fails_its_crc_is_damage_and_left_out(logs, tmp_path):
    """Every attachment read is checked against its own CRC-32 once the data section's CRC no longer vouches
    for it (issue 21): a flipped bit in the scenario file attached to the log is named, and that attachment
    is not offered as the scenario that ran."""
    data, written = logs["zstd"]
    attachments = [(offset, length) for offset, opcode, length in records(data) if opcode == 0x09]
    assert attachments  # the scenario file (fuzz.toml)
    offset, length = attachments[0]
    path = tmp_path / "attachment.mcap"
    path.write_bytes(flipped(data, offset + 9 + length - 20))  # inside the attached file's text
    with open_log(path) as log:
        assert log.status == "damaged" and log.attachments == []
        assert any(f"the Attachment record at byte {offset} ('fuzz.toml') fails its CRC-32" in d for d in log.damage)
        assert messages(log) == written  # the chunks are intact
