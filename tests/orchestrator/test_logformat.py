"""The log format shared by the writer and the reader (orchestrator/logformat.py, docs/logs.md): records round
trip, times are integer nanoseconds, logs of format 1 (float seconds) still read, malformed values are a
``LogFormatError`` naming the record and key."""

from __future__ import annotations

import json
import struct

import pytest
from mcap.reader import make_reader

from orchestrator.errors import LogFormatError
from orchestrator.logformat import (
    ConnectionsRecord,
    EventsRecord,
    FmuRecord,
    ProvenanceRecord,
    RunRecord,
    ScheduledEvent,
    SignalField,
    signals_from_metadata,
    signals_to_metadata,
)
from orchestrator.recorder import McapRecorder, run_record
from orchestrator.replay.reader import open_log
from orchestrator.scenario import load_scenario

RUN = RunRecord("osc", "/x/osc.toml", "two FMUs", "2010-03-01T00:00:00Z", start_ns=-3, stop_ns=2_000_000_001,
                stop_when="a.done", step_ns=1, algorithm="jacobi", record_every=5,
                versions={"package_version": "0.1.0", "host": "h"})


def test_every_record_round_trips_through_its_string_map():
    fmu = FmuRecord("a", "lin.fmu", "/x/lin.fmu", "ScTestLinear", "{1-2}", "pythonfmu", "0.1", 4,
                    {"b_per_s": 1.0, "label": "x", "n": 3, "flag": True})
    connections = ConnectionsRecord((("b.y", "a.u"), ("a.y", "b.u")))
    events = EventsRecord((ScheduledEvent(1_000_000_000, {"a.b_per_s": 2.0}),))
    for record, read in ((RUN, RunRecord.from_metadata), (connections, ConnectionsRecord.from_metadata),
                         (events, EventsRecord.from_metadata), (fmu, lambda d: FmuRecord.from_metadata("a", d))):
        data = record.to_metadata()
        assert all(isinstance(v, str) for v in data.values())  # MCAP metadata values are strings
        assert read(data) == record
    assert fmu.record_name == "fmu.a" and RUN.record_name == "spacecosim"
    fields = (SignalField("tension_N", "tension_N", "Real", "output", "N", "Tension [N]"),)
    assert signals_from_metadata("/a", signals_to_metadata(fields)) == fields


PROVENANCE = ProvenanceRecord(
    "CPython 3.11.7 (GCC 12.2.0)", "2.4.6", "1.17.1", "3.8.0",
    ({"user_api": "blas", "internal_api": "openblas", "num_threads": 2, "version": "0.3.30",
      "architecture": "Haswell", "filepath": "/x/scipy.libs/libscipy_openblas.so", "threading_layer": "pthreads"},),
    "AMD EPYC", "x86_64", 2, ("sse2", "avx2"), "Linux-6.1-x86_64-with-glibc2.36", "glibc 2.36",
    {"OPENBLAS_CORETYPE": "Haswell"})


def test_the_provenance_record_round_trips_and_names_a_malformed_key():
    data = PROVENANCE.to_metadata()
    assert all(isinstance(v, str) for v in data.values()) and PROVENANCE.record_name == "provenance"
    assert ProvenanceRecord.from_metadata(data) == PROVENANCE
    assert json.loads(data["threadpools"])[0]["architecture"] == "Haswell"
    assert ProvenanceRecord.from_metadata({}).threadpools == ()  # every key optional: a record of a newer writer
    for key, value, why in (("threadpools", "{}", "expected a JSON list of objects"),
                            ("threadpools", "[", "not JSON"), ("cpu_flags", "[1]", "expected a JSON list of names"),
                            ("environment", '{"A": 1}', "expected a JSON object of texts"),
                            ("cpu_count", '"two"', "expected a whole number")):
        with pytest.raises(LogFormatError, match=f"'provenance' metadata record .*{key}: {why}"):
            ProvenanceRecord.from_metadata({**data, key: value})


def test_times_are_stored_as_integer_nanoseconds():
    """A 1 ns step and a stop 1 ns past 2 s: exact as integers (as float seconds 2.000000001 s and 1e-9 s
    would only round back by luck)."""
    data = RUN.to_metadata()
    assert (data["step_ns"], data["start_ns"], data["stop_ns"]) == ("1", "-3", "2000000001")
    assert "step_s" not in data and data["log_format"] == "2"
    assert RunRecord.from_metadata(data).epoch_ns == 1267401600 * 10**9  # date -u -d 2010-03-01 +%s
    no_stop = RunRecord.from_metadata({k: v for k, v in data.items() if k not in ("stop_ns", "stop_when")})
    assert no_stop.stop_ns is None and no_stop.stop_when is None


def test_format_1_records_with_float_seconds_still_read():
    """What spacecosim wrote before log_format 2 (execution.py at commit 7011e4e): float seconds, "null"."""
    old = {"scenario_name": "osc", "scenario_file": "/x/osc.toml", "description": "", "epoch_utc":
           "2010-03-01T00:00:00Z", "start_s": "0.0", "stop_s": "null", "stop_when": "null", "step_s": "0.01",
           "algorithm": "jacobi", "record_every": "1", "package_version": "0.1.0"}
    run = RunRecord.from_metadata(old)
    assert (run.log_format, run.start_ns, run.stop_ns, run.stop_when, run.step_ns) == (1, 0, None, None, 10_000_000)
    assert RunRecord.from_metadata({**old, "stop_s": "2.5", "step_s": "0.1"}).stop_ns == 2_500_000_000
    events = EventsRecord.from_metadata({"events": json.dumps([{"at_s": 1.5, "set": {"a.b": 2.0}},
                                                               {"at_s": 0.25, "set": {}}])})
    assert [e.at_ns for e in events.events] == [250_000_000, 1_500_000_000]  # in time order


@pytest.mark.parametrize("record, key, value, expected", [
    ("run", "step_ns", "x", "step_ns: not JSON"),
    ("run", "step_ns", "0", "step_ns: must be positive"),
    ("run", "step_ns", "1.5", "step_ns: expected a whole number"),
    ("run", "epoch_utc", "yesterday", "epoch_utc: not an ISO 8601 UTC time"),
    ("run", "epoch_utc", "1960-01-01T00:00:00Z", "outside the MCAP log-time range"),
    ("run", "record_every", "0", "record_every: must be at least 1"),
    ("run", "log_format", "3", "log_format: format 3 is newer than this spacecosim reads"),
    ("run", "step_ns", None, "step_ns: missing"),
    ("run", "epoch_utc", None, "epoch_utc: missing"),
    ("fmu", "step_multiple", "x", "'fmu.a' metadata record of this log is damaged or not spacecosim's: "
                                  "step_multiple: not JSON"),
    ("fmu", "step_multiple", "true", "step_multiple: expected a whole number"),
    ("fmu", "parameters", "[1]", "parameters: expected a JSON object"),
    ("connections", "connections", '[{"from": 1}]', "connections: expected a JSON list"),
    ("events", "events", '{"at_s": 1}', "events: expected a JSON list"),
    ("events", "events", '[{"at_s": "soon", "set": {}}]', "events[0]: at_s: expected a time"),
    ("events", "events", '[{"at_ns": 1.5, "set": {}}]', "events[0]: at_ns: expected a time"),
])
def test_malformed_values_are_a_log_format_error_naming_record_and_key(record, key, value, expected):
    base = {"run": RUN.to_metadata(), "fmu": FmuRecord("a", "", "", "", "", "", "", 1, {}).to_metadata(),
            "connections": {}, "events": {}}[record]
    data = {k: v for k, v in base.items() if k != key} | ({} if value is None else {key: value})
    read = {"run": RunRecord.from_metadata, "fmu": lambda d: FmuRecord.from_metadata("a", d),
            "connections": ConnectionsRecord.from_metadata, "events": EventsRecord.from_metadata}[record]
    with pytest.raises(LogFormatError) as caught:
        read(data)
    assert expected in str(caught.value)


def test_a_damaged_signal_table_names_its_channel():
    for text, why in (("{", "not JSON"), ('{"a": 1}', "expected a JSON list"), ('[{"field": "x"}]', "entry 0")):
        with pytest.raises(LogFormatError, match=f"'signals' of /a is damaged: {why}"):
            signals_from_metadata("/a", text)


def test_the_writer_and_the_reader_agree_through_a_real_log(oscillator, tmp_path):
    """The recorder writes the records of a scenario; the mcap library sees integer ns; open_log reads them."""
    scenario = load_scenario(oscillator(stop=0.3, step=0.1))
    path = tmp_path / "meta.mcap"
    versions = {"package_version": "9.9", "git_revision": "abc"}
    with McapRecorder(path, scenario.simulation.epoch_ns) as recorder:
        recorder.write_run_metadata(scenario, versions)
        recorder.log(0, "start")
    with open(path, "rb") as stream:
        raw = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert raw["spacecosim"]["step_ns"] == "100000000" and raw["spacecosim"]["stop_ns"] == "300000000"
    assert json.loads(raw["connections"]["connections"]) == [{"from": "b.y", "to": "a.u"},
                                                             {"from": "a.y", "to": "b.u"}]
    with open_log(path) as log:
        assert log.run == run_record(scenario, versions)
        assert log.run.step_ns == 100_000_000 and log.run.epoch_ns == scenario.simulation.epoch_ns
        assert log.fmus["a"].parameters == {"b_per_s": 1.0, "x0": 1.0}
        assert log.fmus["b"].path == str(scenario.fmus["b"].model.path)
        assert log.connections == [("b.y", "a.u"), ("a.y", "b.u")]


def test_a_format_1_log_written_by_the_mcap_library_opens(tmp_path):
    """A whole log in the old layout (float seconds) written by the pure-Python mcap writer."""
    from mcap.writer import Writer

    path = tmp_path / "old.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="spacecosim")
        schema = writer.register_schema("spacecosim/a", "ros1msg", b"float64 sim_time_s\nfloat64 y\n")
        table = [{"field": "y", "variable": "y", "type": "Real", "causality": "output", "unit": "m",
                  "description": "y [m]"}]
        channel = writer.register_channel("/a", "ros1", schema, {"signals": json.dumps(table)})
        epoch_ns = 1267401600 * 10**9
        for k in range(3):
            writer.add_message(channel, log_time=epoch_ns + k * 10_000_000,
                               data=struct.pack("<dd", k * 0.01, float(k)), publish_time=epoch_ns)
        writer.add_metadata("spacecosim", {"scenario_name": "old", "epoch_utc": "2010-03-01T00:00:00Z",
                                           "start_s": "0.0", "stop_s": "0.02", "step_s": "0.01",
                                           "stop_when": "null", "algorithm": "jacobi", "record_every": "1"})
        writer.add_metadata("fmu.a", {"reference": "lin", "step_multiple": "1", "parameters": "{}"})
        writer.add_metadata("events", {"events": json.dumps([{"at_s": 0.01, "set": {"a.b": 1.0}}])})
        writer.finish()
    with open_log(path) as log:
        assert log.finished and log.run.log_format == 1
        assert log.provenance is None  # written before the provenance record existed
        assert (log.run.step_ns, log.run.stop_ns) == (10_000_000, 20_000_000)
        assert [e.at_ns for e in log.events] == [10_000_000]
        assert [m.decode()["y"] for m in log.messages()] == [0.0, 1.0, 2.0]
