"""Reading recorded signals in bulk (orchestrator/replay/columns.py) gives what reading them message by message
gives: the same rows, times, values, gaps and counts (hypothesis, over logs the project's recorder writes:
every FMI type, strings, gaps, several FMUs at shared and unshared times, written out of order and twice at one
time, small chunks, each compression), on the demo's log, and on messages of the wrong length; ``replay
plot``'s series likewise."""

from __future__ import annotations

import json
import math
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO_ROOT, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.errors import LogFormatError
from orchestrator.logformat import RunRecord
from orchestrator.model import Variable
from orchestrator.recorder import McapRecorder, Tap
from orchestrator.replay import columns
from orchestrator.replay.columns import general_columns, read_columns
from orchestrator.replay.reader import open_log, select_signals, series
from orchestrator.slaves.base import FMI2_C_TYPES, FMI3_C_TYPES, KIND_OF, Port

EPOCH_NS = 1_267_401_600 * 10**9
RUN = RunRecord("generated", "generated.toml", "", "2010-03-01T00:00:00Z", 0, None, None, 1_000_000, "jacobi", 1)
INTEGER_RANGE = {"Integer": (-2**31, 2**31 - 1), "Int8": (-128, 127), "UInt8": (0, 255), "Int16": (-2**15, 2**15 - 1),
                 "UInt16": (0, 2**16 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
                 "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
TYPES = ["Real", "Integer", "Boolean", "String", "Float64", "Float32", *[t for t in INTEGER_RANGE if t != "Integer"]]


def assert_same(bulk: columns.Columns, general: columns.Columns) -> None:
    np.testing.assert_array_equal(bulk.log_time_ns, general.log_time_ns)
    assert bulk.log_time_ns.dtype == general.log_time_ns.dtype == np.int64
    np.testing.assert_array_equal(bulk.sim_time_s, general.sim_time_s)
    assert bulk.filled == general.filled
    for ours, theirs in zip(bulk.values, general.values, strict=True):
        if isinstance(theirs, list):
            assert list(ours) == theirs
        else:
            assert ours.dtype == theirs.dtype == np.float64
            np.testing.assert_array_equal(ours, theirs)  # NaN equals NaN here


def value_of(fmi_type: str):
    if fmi_type in ("Real", "Float64"):
        return st.floats()
    if fmi_type == "Float32":
        return st.floats(width=32)
    if fmi_type == "Boolean":
        return st.booleans()
    if fmi_type == "String":
        return st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=6)
    return st.integers(*INTEGER_RANGE[fmi_type])


@st.composite
def logs(draw):
    """``(fmus, writes, chunk_size, compression)``: FMUs as lists of FMI types, writes ``(fmu, time_ns, values)``
    in the order written."""
    fmus = draw(st.lists(st.lists(st.sampled_from(TYPES), min_size=1, max_size=4), min_size=1, max_size=3))
    times = st.integers(0, 12).map(lambda k: k * 1_000_000)
    writes = []
    for _ in range(draw(st.integers(1, 40))):
        fmu = draw(st.integers(0, len(fmus) - 1))
        writes.append((fmu, draw(times), [draw(value_of(t)) for t in fmus[fmu]]))
    return fmus, writes, draw(st.sampled_from([64, 700, 256 * 1024])), draw(st.sampled_from(["zstd", "lz4", "none"]))


def write_log(path: Path, fmus, writes, chunk_size: int, compression: str) -> None:
    ports: list[list[tuple[Port, list[int]]]] = []
    with McapRecorder(path, EPOCH_NS, chunk_size_bytes=chunk_size, compression=compression) as recorder:
        recorder.add_metadata(RUN.record_name, RUN.to_metadata())
        for n, types in enumerate(fmus):
            by_type: dict[str, list[int]] = {}
            for k, fmi_type in enumerate(types):
                by_type.setdefault(fmi_type, []).append(k)
            variables = [Variable(f"v{k}", k, KIND_OF[t], "output", "discrete", "m" if k % 2 else "", f"v{k}", None,
                                  fmi_type="" if t in FMI2_C_TYPES else t) for k, t in enumerate(types)]
            fmu_ports = [(Port(t, [variables[k] for k in ks], FMI2_C_TYPES if t in FMI2_C_TYPES else FMI3_C_TYPES),
                          ks) for t, ks in by_type.items()]
            ports.append(fmu_ports)
            recorder.add_fmu(f"f{n}", variables, [Tap.of_port(port) for port, _ in fmu_ports])
        for fmu, time_ns, values in writes:
            for port, ks in ports[fmu]:
                for i, k in enumerate(ks):
                    port.values[i] = values[k].encode() if isinstance(values[k], str) else values[k]
            recorder.record(f"f{fmu}", time_ns)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(log=logs(), cut=st.one_of(st.none(), st.floats(0.2, 1.0)), data=st.data())
def test_bulk_reading_equals_reading_message_by_message(log, cut, data):
    """``cut``: the log cut short at that fraction of its bytes (a killed run's log: read up to its last
    complete chunk)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "generated.mcap"
        write_log(path, *log)
        if cut is not None:
            content = path.read_bytes()
            path.write_bytes(content[:int(len(content) * cut)])
        try:
            opened = open_log(path)
        except LogFormatError:  # cut before its run metadata
            assert cut is not None
            return
        with opened as run_log:
            if not run_log.signals():
                return
            keys = [s.key for s in run_log.signals()]
            chosen = data.draw(st.permutations(keys))[:data.draw(st.integers(1, len(keys)))]
            signals = select_signals(run_log, chosen)
            general = general_columns(run_log, signals)
            assert_same(columns._bulk_columns(run_log, signals), general)  # no fallback: the bulk path ran
            assert_same(read_columns(run_log, signals), general)
            numbers = [s for s in signals if s.type != "string"]
            if numbers:  # replay plot's series, in bulk and message by message
                ours, theirs = columns.series(run_log, numbers), series(run_log, numbers)
                assert list(ours) == list(theirs)
                for key, (times, values) in theirs.items():
                    assert ours[key][0] == times and all(type(v) is float for v in ours[key][1])
                    np.testing.assert_array_equal(np.array(ours[key][1]), np.array(values))


@pytest.mark.slow  # the full demo's log read both ways: 5–7 s
def test_the_demo_log_reads_the_same_in_bulk(tmp_path):
    """The demo (scenarios/rlv_release_entry.toml, to 19 800 s as in docs/demo.ipynb): every signal."""
    log_path = tmp_path / "demo.mcap"
    done = run_cli("run", REPO_ROOT / "scenarios" / "rlv_release_entry.toml", "--set", "simulation.stop=19800",
                   "--log", log_path, "-q")
    assert done.returncode == 0, done.stderr
    with open_log(log_path) as log:
        signals = log.signals()
        assert len(signals) > 20 and len({s.fmu for s in signals}) == 3
        assert_same(columns._bulk_columns(log, signals), general_columns(log, signals))
        for fmu in {s.fmu for s in signals}:  # one FMU at a time: its own rows
            mine = [s for s in signals if s.fmu == fmu]
            assert_same(columns._bulk_columns(log, mine), general_columns(log, mine))


def _foreign_length_log(path: Path, payloads: list[bytes], silent: str | None = None) -> None:
    """A log of one channel ``float64 sim_time_s, float64 y`` whose messages are ``payloads`` (and one more of
    the same kind, ``silent``, without messages)."""
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="spacecosim")
        schema = writer.register_schema("spacecosim/a", "ros1msg", b"float64 sim_time_s\nfloat64 y\n")
        table = [{"field": "y", "variable": "y", "type": "Real", "causality": "output", "unit": "m",
                  "description": "y [m]"}]
        channel = writer.register_channel("/a", "ros1", schema, {"signals": json.dumps(table)})
        if silent:
            other = writer.register_schema(f"spacecosim/{silent}", "ros1msg", b"float64 sim_time_s\nfloat64 y\n")
            writer.register_channel(f"/{silent}", "ros1", other, {"signals": json.dumps(table)})
        for k, payload in enumerate(payloads):
            writer.add_message(channel, log_time=EPOCH_NS + k * 1_000_000, data=payload, publish_time=EPOCH_NS)
        writer.add_metadata(RUN.record_name, RUN.to_metadata())
        writer.finish()


def test_messages_of_the_wrong_length_read_as_message_by_message(tmp_path):
    """A message longer than its layout is read as the ROS 1 decoder reads it (its first fields), one shorter
    is the decoder's LogFormatError, whichever way the log is read."""
    longer = tmp_path / "longer.mcap"
    _foreign_length_log(longer, [struct.pack("<dd", 0.0, 1.0), struct.pack("<ddi", 0.001, 2.0, 7)])
    with open_log(longer) as log:
        signals = log.signals()
        assert_same(read_columns(log, signals), general_columns(log, signals))
        assert read_columns(log, signals).values[0].tolist() == [1.0, 2.0]
    shorter = tmp_path / "shorter.mcap"
    _foreign_length_log(shorter, [struct.pack("<dd", 0.0, 1.0), struct.pack("<d", 0.001)])
    with open_log(shorter) as log:
        for read in (read_columns, general_columns):
            with pytest.raises(LogFormatError, match="/a at log time .* does not decode"):
                read(log, log.signals())


def test_a_channel_with_strings_and_its_numbers_read_alike(tmp_path):
    """A String field makes the layout variable: such a channel's messages are decoded one by one."""
    path = tmp_path / "strings.mcap"
    write_log(path, [["Real", "String", "Boolean"], ["Integer"]],
              [(0, 0, [1.5, "ab", True]), (1, 0, [3]), (1, 1_000_000, [4]), (0, 2_000_000, [math.nan, "", False])],
              256 * 1024, "zstd")
    with open_log(path) as log:
        assert columns.fixed_layout(log.channels["/f0"]) is None
        assert columns.fixed_layout(log.channels["/f1"]) == [("sim_time_s", "<f8", False), ("v0", "<i4", False)]
        bulk = columns._bulk_columns(log, log.signals())
        assert_same(bulk, general_columns(log, log.signals()))
        text = [s.key for s in log.signals()].index("f0.v1")
        assert bulk.values[text] == ["ab", None, ""] and bulk.filled == [2, 2, 2, 2]


def test_plotting_a_glob_leaves_out_the_string_signals_it_matches_and_a_named_one_is_refused(tmp_path, capsys):
    """``replay plot LOG '*'`` of the demo's log ended in an error because the glob took in the TPS FMU's String
    outputs; they are left out now, with a note, and a String signal named by itself is still refused."""
    from orchestrator.cli import main

    path = tmp_path / "strings.mcap"
    write_log(path, [["Real", "String", "Boolean"]], [(0, 0, [1.5, "ab", True]), (0, 1_000_000, [2.5, "c", False])],
              256 * 1024, "zstd")
    assert main(["replay", "plot", str(path), "f0.*", "-o", str(tmp_path / "all.png")]) == 0
    captured = capsys.readouterr()
    assert "2 signal(s)" in captured.out and "left out 1 String signal(s) the patterns matched (f0.v1)" in captured.err
    assert (tmp_path / "all.png").stat().st_size > 0
    assert main(["replay", "plot", str(path), "f0.v1", "-o", str(tmp_path / "text.png")]) == 1
    assert "f0.v1 is a String signal: it cannot be plotted" in capsys.readouterr().err


def test_a_channel_without_messages_is_all_gaps(tmp_path):
    path = tmp_path / "silent.mcap"
    _foreign_length_log(path, [struct.pack("<dd", 0.0, 1.0), struct.pack("<dd", 0.001, 2.0)], silent="b")
    with open_log(path) as log:
        for chosen in (["a.y", "b.y"], ["b.y", "a.y"], ["b.y"]):
            signals = select_signals(log, chosen)
            bulk = columns._bulk_columns(log, signals)
            assert_same(bulk, general_columns(log, signals))
            assert bulk.filled[chosen.index("b.y")] == 0
