"""Checkpoints in the log and runs resumed from them give the uninterrupted run's results, bit for bit.

Mock slaves (in this process) and the linear test FMU (through the CLI, in a subprocess) both serialize their
whole state; the comparison is exact.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from helpers import read_log_messages
from mock_systems import RING, ring, scenario_of

from orchestrator.checkpoint import Checkpoint, find_checkpoint, last_checkpoint
from orchestrator.cli import main
from orchestrator.errors import CheckpointError, RunInterrupted
from orchestrator.execution import run_scenario
from orchestrator.logformat import CHECKPOINT_PREFIX
from orchestrator.model import Event, SignalRef
from orchestrator.slaves import MockSlave

NS = 1_000_000_000


def interrupting_at(t_stop_s: float) -> MockSlave:
    def step(t_s, h_s, v):
        if t_s + h_s > t_stop_s + 1e-9:
            raise KeyboardInterrupt
        return None

    return MockSlave("c", inputs={"u": 0.0}, outputs={"y": lambda t, v: v["u"]}, on_step=step)


def quiet() -> MockSlave:
    return MockSlave("c", inputs={"u": 0.0}, outputs={"y": lambda t, v: v["u"]})


def the_scenario(slaves):
    early = Event(round(0.75 * NS), ((SignalRef("c", "u"), 3.0),))  # applied before the checkpoint at 1 s
    event = Event(round(1.25 * NS), ((SignalRef("c", "u"), 7.0),))  # after it, before the break
    late = Event(round(1.75 * NS), ((SignalRef("c", "u"), -2.0),))  # after the break
    return scenario_of(slaves, RING, step_s=0.05, stop_s=2.0, events=(early, event, late))


def quiet_log(path, checkpoint_every_ns: int | None = round(0.5 * NS)):
    """The log at ``path`` of the whole quiet run of ``the_scenario``, with checkpoints that often."""
    slaves = {**ring(), "c": quiet()}
    run_scenario(the_scenario(slaves), log_path=path, make_slave=lambda i: slaves[i.name],
                 checkpoint_every_ns=checkpoint_every_ns)
    return path


def test_a_run_resumed_from_its_last_checkpoint_equals_the_uninterrupted_run(tmp_path):
    whole_slaves = {**ring(), "c": quiet()}
    whole = run_scenario(the_scenario(whole_slaves), record=False, make_slave=lambda i: whole_slaves[i.name])

    broken_slaves = {**ring(), "c": interrupting_at(1.42)}
    log = tmp_path / "broken.mcap"
    with pytest.raises(RunInterrupted):
        run_scenario(the_scenario(broken_slaves), log_path=log, make_slave=lambda i: broken_slaves[i.name],
                     checkpoint_every_ns=round(0.5 * NS))
    checkpoint = last_checkpoint(log)
    assert checkpoint.t_ns == NS and checkpoint.k == 20  # checkpoints at 0.5 s and 1.0 s; the break at 1.45 s
    assert checkpoint.pending_events == 2

    resumed_slaves = {**ring(), "c": quiet()}
    resumed = run_scenario(the_scenario(resumed_slaves), log_path=tmp_path / "resumed.mcap",
                           make_slave=lambda i: resumed_slaves[i.name], resume=checkpoint)
    assert resumed.outputs == whole.outputs and resumed.steps == whole.steps
    assert resumed.outputs["c.y"] == -2.0  # the event after the break was applied, the early one not again
    messages = read_log_messages(tmp_path / "resumed.mcap")
    applied = [m["message"] for topic, _, m in messages if topic == "/events" and m["name"] == "events"]
    assert applied == ["event: c.u = 7.0", "event: c.u = -2.0"]  # the events after the checkpoint, once each
    times = [t for topic, t, _ in messages if topic == "/a"]
    epoch = the_scenario(resumed_slaves).simulation.epoch_ns
    assert times[0] - epoch == NS and times[-1] - epoch == 2 * NS  # the new log starts at the checkpoint


def test_a_checkpoint_of_another_scenario_is_refused(tmp_path):
    log = quiet_log(tmp_path / "a.mcap", NS)
    other = {**ring(), "c": quiet()}
    changed = replace(the_scenario(other), merged={"simulation": {"step": 0.1}})
    with pytest.raises(CheckpointError, match="another scenario"):
        run_scenario(changed, record=False, make_slave=lambda i: other[i.name], resume=last_checkpoint(log))


def test_a_log_without_checkpoints_or_a_damaged_one_is_a_clear_error(tmp_path):
    log = quiet_log(tmp_path / "plain.mcap", None)
    with pytest.raises(CheckpointError, match="has no checkpoint"):
        last_checkpoint(log)
    with pytest.raises(CheckpointError, match="damaged checkpoint"):
        Checkpoint.from_bytes(b'{"format": 1, "k": 3}', f"{log}: {CHECKPOINT_PREFIX}0")


def whole_and_resumed(path, every_s: str, tmp_path, run_cli) -> tuple[dict, dict, Checkpoint]:
    """Through the CLI: the summaries of the whole run of ``path`` and of the run resumed from the last
    checkpoint (written every ``every_s``) of a first run, and that checkpoint."""
    whole = run_cli("run", path, "--no-record", "-q", "--summary-json", tmp_path / "whole.json")
    assert whole.returncode == 0, whole.stderr
    first = run_cli("run", path, "--log", tmp_path / "first.mcap", "-q", "--checkpoint-every", every_s)
    assert first.returncode == 0, first.stderr
    resumed = run_cli("run", path, "--resume", tmp_path / "first.mcap", "--log", tmp_path / "second.mcap", "-q",
                      "--summary-json", tmp_path / "resumed.json")
    assert resumed.returncode == 0, resumed.stderr
    a, b = (json.loads((tmp_path / name).read_text()) for name in ("whole.json", "resumed.json"))
    return a, b, last_checkpoint(tmp_path / "first.mcap")


def test_resume_through_the_cli_equals_the_uninterrupted_run(oscillator, tmp_path, run_cli):
    """The linear test FMU serializes its state (pythonfmu's handle-state/serialize-state options)."""
    a, b, checkpoint = whole_and_resumed(oscillator(stop=2.0, step=0.05), "0.7", tmp_path, run_cli)
    assert checkpoint.t_ns == round(1.4 * NS)
    assert a["outputs"] == b["outputs"] and a["statistics"]["steps"] == b["statistics"]["steps"]


PEAK_CONTROL = """
[simulation.step_control]
error_test = "bounded-difference"
signals = ["a.y"]
tolerance = 0.5
absolute_tolerance = 1e-6
peak_tolerance = 0.00001
min_step = 0.001
max_step = 0.5
"""


def test_an_adaptive_run_with_a_peak_tolerance_resumes_onto_the_uninterrupted_steps(oscillator, tmp_path, run_cli):
    """The bounded-difference test with ``peak_tolerance`` bounds the curvature from the last accepted step's
    slopes (orchestrator/stepcontrol.py): a resumed run must start from them too, or its first steps are others
    than the uninterrupted run's and so is every later one."""
    path = oscillator(stop=6.0, step=0.05)
    path.write_text(path.read_text() + PEAK_CONTROL)
    a, b, checkpoint = whole_and_resumed(path, "2.5", tmp_path, run_cli)
    assert 5 * NS <= checkpoint.t_ns < 6 * NS and len(checkpoint.peak_slopes) == 1  # a.y's, mid-run
    assert a["statistics"]["steps"] > 40  # adaptive: the step follows the curvature of cos t
    assert a["outputs"] == b["outputs"]
    assert (a["statistics"]["steps"], a["statistics"]["steps_rejected"]) == (
        b["statistics"]["steps"], b["statistics"]["steps_rejected"])


def test_checkpoints_need_a_log_and_fmus_that_serialize_their_state(oscillator, native_fmu, run_cli):
    path = oscillator(stop=1.0, step=0.1, fmu_a=native_fmu)
    done = run_cli("run", path, "--no-record", "-q", "--checkpoint-every", "0.5")
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "--checkpoint-every writes into the log" in done.stderr
    done = run_cli("run", path, "-q", "--checkpoint-every", "0.5")
    assert done.returncode != 0 and "these cannot: a (" in done.stderr and "Traceback" not in done.stderr


def _attachment_data_spans(data: bytes) -> list[tuple[str, int, int]]:
    """(name, start, end) of the data of every attachment of an MCAP file, by its record layout (the MCAP format:
    opcode, length, log_time, create_time, name, media_type, data, crc), found independently of the reader."""
    import struct

    spans, offset = [], 8
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        if opcode == 0x09:
            at = offset + 9 + 16
            (n,) = struct.unpack_from("<I", data, at)
            name = data[at + 4:at + 4 + n].decode()
            at += 4 + n
            (m,) = struct.unpack_from("<I", data, at)
            at += 4 + m
            (size,) = struct.unpack_from("<Q", data, at)
            spans.append((name, at + 8, at + 8 + size))
        if opcode in (0x0F, 0x02):
            break
        offset += 9 + length
    return spans


def _flip_a_port_value(data: bytearray, start: int, end: int) -> None:
    """Flip the lowest bit of a digit of the first port value of the checkpoint at data[start:end]: '3' ↔ '2',
    still valid JSON, a different number (the silent wrong result of issue 21, row 2)."""
    at = data.index(b'"ports": [[', start, end) + len(b'"ports": [[')
    while not chr(data[at]).isdigit() or data[at] in b"01":
        at += 1
    data[at] ^= 1


def test_a_flipped_bit_in_the_last_checkpoint_falls_back_to_the_one_before_with_a_note(oscillator, tmp_path,
                                                                                         capsys):
    """Issue 21, row 2: one flipped bit in a checkpoint's port value was resumed from silently ("completed",
    exit 0, wrong outputs): the attachment's CRC was not checked. The reference is the same scenario run
    without interruption; the resumed run must equal it bit for bit."""
    path = oscillator(stop=2.0, step=0.05)
    inline = ["--set", 'simulation.isolation="none"', "-q"]
    assert main(["run", str(path), "--no-record", "--summary-json", str(tmp_path / "whole.json"), *inline]) == 0
    log = tmp_path / "first.mcap"
    assert main(["run", str(path), "--log", str(log), "--checkpoint-every", "0.5", *inline]) == 0
    data = bytearray(log.read_bytes())
    spans = [span for span in _attachment_data_spans(bytes(data)) if span[0].startswith(CHECKPOINT_PREFIX)]
    assert [name for name, _, _ in spans] == [f"{CHECKPOINT_PREFIX}{k * NS // 2}" for k in (1, 2, 3, 4)]
    _flip_a_port_value(data, *spans[-1][1:])
    log.write_bytes(bytes(data))

    checkpoint, notes = find_checkpoint(log)
    assert checkpoint.t_ns == round(1.5 * NS)  # the one before the damaged one
    assert len(notes) == 1 and f"{CHECKPOINT_PREFIX}{2 * NS}" in notes[0] and "fails its CRC-32" in notes[0]
    capsys.readouterr()
    assert main(["run", str(path), "--resume", str(log), "--log", str(tmp_path / "second.mcap"),
                 "--summary-json", str(tmp_path / "resumed.json"), *inline]) == 0
    err = capsys.readouterr().err
    assert "note: " in err and "fails its CRC-32" in err and "resumed from the last intact checkpoint" in err
    whole, resumed = (json.loads((tmp_path / name).read_text()) for name in ("whole.json", "resumed.json"))
    assert resumed["outputs"] == whole["outputs"] and resumed["statistics"]["steps"] == whole["statistics"]["steps"]


def test_a_log_whose_every_checkpoint_is_damaged_is_refused(tmp_path):
    log = quiet_log(tmp_path / "all.mcap")
    data = bytearray(log.read_bytes())
    for _, start, end in _attachment_data_spans(bytes(data)):
        if b'"ports"' in data[start:end]:
            _flip_a_port_value(data, start, end)
    log.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="every checkpoint of the log is damaged") as caught:
        last_checkpoint(log)
    assert str(caught.value).count("fails its CRC-32") == 4  # at 0.5, 1.0, 1.5 and 2.0 s


def test_a_checkpoint_cut_short_by_a_kill_is_passed_over_for_the_last_complete_one(tmp_path):
    log = quiet_log(tmp_path / "cut.mcap")
    data = log.read_bytes()
    last = _attachment_data_spans(data)[-1]
    (tmp_path / "killed.mcap").write_bytes(data[:last[1] + 10])  # the file ends inside the last checkpoint
    checkpoint, notes = find_checkpoint(tmp_path / "killed.mcap")
    assert checkpoint.t_ns == round(1.5 * NS) and notes == []


def test_a_checkpoint_record_claiming_an_impossible_data_length_is_damage_not_a_traceback(tmp_path):
    """Found by the fuzzing (tests/fuzz/edges.py): bytes overwritten in a checkpoint's data length field."""
    import struct

    log = quiet_log(tmp_path / "long.mcap")
    data = bytearray(log.read_bytes())
    _, start, _ = _attachment_data_spans(bytes(data))[-1]
    struct.pack_into("<Q", data, start - 8, 2**64 - 1)  # the last checkpoint's data length
    log.write_bytes(bytes(data))
    checkpoint, notes = find_checkpoint(log)
    assert checkpoint.t_ns == round(1.5 * NS) and any("does not parse" in n for n in notes)


def test_a_sweep_case_passes_a_damaged_checkpoint_over_with_a_note(oscillator, tmp_path):
    """The sweep's case process resumes through the same reader (orchestrator/sweep/child.py): the damaged
    last checkpoint is named in the case's note, and the case continues from the one before it."""
    from orchestrator.outcome import CaseOutcome, Status
    from orchestrator.scenario import load_scenario
    from orchestrator.sweep.child import CaseTask, run_checkpointed

    scenario = load_scenario(oscillator(stop=2.0, step=0.05), {"simulation.isolation": "none"})
    log = tmp_path / "case.mcap"
    run_scenario(scenario, log_path=log, checkpoint_every_ns=NS // 2)
    data = bytearray(log.read_bytes())
    _flip_a_port_value(data, *_attachment_data_spans(bytes(data))[-1][1:])
    log.write_bytes(bytes(data))
    resumed = CaseOutcome(Status.PENDING)
    summary = run_checkpointed(CaseTask("case", scenario, str(log), checkpoint_every_ns=NS // 2, resume=True),
                               resumed)
    assert summary.ok and resumed.resumed_from_s == 1.5
    assert f"{CHECKPOINT_PREFIX}{2 * NS}" in resumed.note and "fails its CRC-32" in resumed.note
    assert (tmp_path / "case.resumed-1.mcap").exists()
