"""Runs that end badly still leave a complete, readable MCAP and a clear message; the recorder is exact."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import pytest
from helpers import REPO_ROOT, read_log_messages, run_cli
from mcap.reader import make_reader

from orchestrator.execution import run_scenario
from orchestrator.model import Variable
from orchestrator.recorder import McapRecorder, Tap
from orchestrator.scenario import load_scenario
from orchestrator.slaves import Port


def read_log(path) -> tuple[dict, list]:
    """The summary-indexed reader's summary (needs a finished file) and every decoded message."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    return summary, read_log_messages(path)


def test_an_fmu_that_raises_gives_a_clear_error_and_a_finished_log(oscillator, tmp_path):
    """Runs in a subprocess: a pythonfmu model that raises leaves its host interpreter unstable (docs)."""
    path = oscillator(stop=5.0, step=0.5, extra_a="fail_raise_at_s = 2.0")
    log, summary_json = tmp_path / "failed.mcap", tmp_path / "summary.json"
    done = run_cli("run", path, "--log", log, "--summary-json", summary_json, "-q")
    assert done.returncode == 1
    # one paragraph: which FMU, which FMI call, at what simulated time, the tail of the FMU's own log
    assert "FMU 'a' failed in fmi2DoStep at simulated time t = 1.5 s (status Fatal)" in done.stderr
    assert "deliberate failure at t = 1.5" in done.stderr  # the step from 1.5 s reaches 2.0 s, where it raises
    assert f"The log is complete and readable: {log}" in done.stderr and "Traceback" not in done.stderr
    assert json.loads(summary_json.read_text())["status"] == "failed"
    summary, messages = read_log(log)
    assert summary.statistics.message_count == len(messages)
    events = [m for topic, _, m in messages if topic == "/events"]
    assert events[-1]["level"] == 4 and "FMU 'a' failed in fmi2DoStep" in events[-1]["message"]
    assert [m["sim_time_s"] for topic, _, m in messages if topic == "/a"] == [0.0, 0.5, 1.0, 1.5]


def test_an_fmu_that_ends_itself_terminates_the_run_normally(oscillator, tmp_path):
    path = oscillator(stop=5.0, step=0.5, extra_a="fail_discard_at_s = 2.0")
    result = run_scenario(load_scenario(path), tmp_path / "logs")
    assert result.status == "terminated" and result.ok
    assert result.sim_end_s == 2.0 and "ended by FMU a" in result.message
    summary, messages = read_log(result.log_path)
    assert messages[-1][2]["message"].startswith("run terminated")


def test_an_fmu_failing_in_its_first_step_is_reported_at_t0(oscillator, tmp_path):
    done = run_cli("run", oscillator(stop=1.0, step=0.5, extra_a="fail_raise_at_s = 0.0"), "-o", tmp_path, "-q")
    assert done.returncode == 1
    assert "FMU 'a' failed in fmi2DoStep at simulated time t = 0 s (status Fatal)" in done.stderr


def test_the_recorder_round_trips_every_signal_exactly(oscillator, tmp_path):
    result = run_scenario(load_scenario(oscillator(stop=1.0, step=0.01)), tmp_path / "logs")
    summary, messages = read_log(result.log_path)
    a_messages = [m for topic, _, m in messages if topic == "/a"]
    assert len(a_messages) == 101
    assert [m["steps"] for m in a_messages] == list(range(101))  # known sequence, exact
    assert a_messages[-1]["y"] == result.outputs["a.y"]  # the float as the FMU holds it, bit for bit
    # the provenance of the numerics, gathered in this (the master) process: threadpoolctl's view here
    import platform

    import numpy
    import threadpoolctl

    from orchestrator.replay.reader import open_log

    with open_log(result.log_path) as log:
        provenance = log.provenance
    assert list(provenance.threadpools) == threadpoolctl.threadpool_info()
    assert "blas" in {entry["user_api"] for entry in provenance.threadpools}
    assert provenance.numpy_version == numpy.__version__ and provenance.machine == platform.machine()
    assert provenance.python.startswith(f"{platform.python_implementation()} {platform.python_version()}")
    signals = {c.topic: {s["variable"]: s for s in json.loads(c.metadata["signals"])}
               for c in summary.channels.values() if c.topic != "/events"}
    assert signals["/a"]["u"]["unit"] == "1" and signals["/a"]["u"]["causality"] == "input"
    assert signals["/a"]["t_end_s"]["unit"] == "s"
    schema = next(summary.schemas[c.schema_id] for c in summary.channels.values() if c.topic == "/a")
    assert (schema.name, schema.encoding) == ("spacecosim/a", "ros1msg")
    assert "float64 t_end_s  # output: current_time + step_size of the last step [s]" in schema.data.decode()
    log_times = [t for topic, t, _ in messages if topic == "/a"]
    assert log_times[1] - log_times[0] == 10_000_000  # 0.01 s in ns, from the epoch 2010-03-01
    assert log_times[0] == 1267401600 * 10**9
    metadata = {}
    with open(result.log_path, "rb") as stream:
        for record in make_reader(stream).iter_metadata():
            metadata[record.name] = record.metadata
    assert metadata["spacecosim"]["scenario_name"] == "oscillator"
    assert json.loads(metadata["fmu.a"]["parameters"]) == {"b_per_s": 1.0, "x0": 1.0}


def test_the_recorder_writes_extreme_and_non_finite_values(tmp_path):
    """Binary doubles: every value survives bit for bit, NaN and infinities included (JSON could not)."""
    reals = [0.1, -0.0, 5e-324, 1.7976931348623157e308, 1 / 3, math.pi * 1e-300]
    variables = [Variable(f"r{i}", i, "Real", "output", "continuous", "m", "", None) for i in range(len(reals))]
    flags = [Variable("flag", 50, "Boolean", "output", "discrete", "", "", None)]
    names = [Variable("label", 60, "String", "output", "discrete", "", "", None)]
    real_port, bool_port, str_port = Port("Real", variables), Port("Boolean", flags), Port("String", names)
    log = tmp_path / "values.mcap"
    with McapRecorder(log, epoch_ns=0) as recorder:
        recorder.add_fmu("x", variables + flags + names,
                         [Tap.of_port(real_port), Tap.of_port(bool_port), Tap.of_port(str_port)])
        real_port.values[:] = reals
        bool_port.values[0] = 1
        str_port.values[0] = 'quote " and ünïcode'.encode()
        recorder.record("x", 0)
        real_port.values[0] = math.nan
        real_port.values[1] = math.inf
        recorder.record("x", 1)
    _, messages = read_log(log)
    first, second = (m for topic, _, m in messages if topic == "/x")
    assert [first[f"r{i}"] for i in range(len(reals))] == reals
    assert math.copysign(1, first["r1"]) == -1.0
    assert first["flag"] is True and first["label"] == 'quote " and ünïcode'
    assert math.isnan(second["r0"]) and second["r1"] == math.inf and second["r2"] == 5e-324


def _start_long_run(path, log):
    return subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--log", str(log), "-q"],
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_messages(log, deadline_s=60):
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if log.exists() and log.stat().st_size > 300_000:
            return
        time.sleep(0.1)
    raise AssertionError("the run did not write its log")


def test_ctrl_c_leaves_a_finished_log_and_exit_code_130(oscillator, tmp_path):
    path = oscillator(stop=1e6, step=0.001)
    log = tmp_path / "interrupted.mcap"
    process = _start_long_run(path, log)
    _wait_for_messages(log)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted at simulated time" in err and "Traceback" not in err
    summary, messages = read_log(log)  # the summary-indexed reader: the file was finished
    assert summary.statistics.message_count == len(messages) > 1000
    assert messages[-1][2]["message"].startswith("interrupted by the user")


def test_a_killed_run_is_readable_up_to_its_last_complete_chunk(oscillator, tmp_path):
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    path = oscillator(stop=1e6, step=0.001)
    log = tmp_path / "killed.mcap"
    process = _start_long_run(path, log)
    _wait_for_messages(log)
    process.kill()
    process.wait(timeout=30)
    count = 0
    from mcap.exceptions import EndOfFile

    with open(log, "rb") as stream, pytest.raises(EndOfFile):  # no summary and footer: the stream just ends
        for record in StreamReader(stream, skip_magic=False).records:
            count += isinstance(record, Message)
    assert count > 1000


def test_connected_inputs_are_recorded_at_t0_with_the_value_they_receive(oscillator, tmp_path):
    """At t0 a connected input holds its source's initial output (a.u ← b.y = b.x0), not 0 nor its own start."""
    path = oscillator(stop=0.1, step=0.1, extra_a="u = 0.5")
    path.write_text(path.read_text().replace("b_per_s = -1.0", "b_per_s = -1.0\nx0 = 0.25"))
    result = run_scenario(load_scenario(path), tmp_path / "logs")
    _, messages = read_log(result.log_path)
    first_a = next(m for topic, _, m in messages if topic == "/a")
    first_b = next(m for topic, _, m in messages if topic == "/b")
    assert first_a["u"] == 0.25 and first_b["u"] == 1.0


def test_an_fmu_with_a_step_multiple_is_recorded_at_its_own_communication_points(oscillator, tmp_path):
    """b steps every 4 communication steps: its channel holds t0 and every 4th step, nothing between."""
    result = run_scenario(load_scenario(oscillator(stop=0.12, step=0.01, multiple_b=4)), tmp_path / "logs")
    _, messages = read_log(result.log_path)
    times = {topic: [round(m["sim_time_s"], 9) for t, _, m in messages if t == topic] for topic in ("/a", "/b")}
    assert times["/a"] == [round(0.01 * k, 9) for k in range(13)]
    assert times["/b"] == [0.0, 0.04, 0.08, 0.12]
    assert [m["steps"] for t, _, m in messages if t == "/b"] == [0.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize(("every", "times_a", "times_b"), [
    (5, [0, 5, 10, 12], [0, 12]),  # the end (k = 12) is off the every-grid: each FMU once more, at the end
    (3, [0, 3, 6, 9, 12], [0, 12]),  # the end is on every grid: recorded once, not twice
])
def test_decimated_and_multi_rate_recording_always_ends_at_the_last_time_once(oscillator, tmp_path, every, times_a,
                                                                              times_b):
    """b's step multiple is 4: a is recorded at k ≡ 0 (mod every), b where k is also ≡ 0 (mod 4), each at k = 12."""
    result = run_scenario(load_scenario(oscillator(stop=0.12, step=0.01, every=every, multiple_b=4)),
                          tmp_path / "logs")
    _, messages = read_log(result.log_path)
    times = {topic: [round(m["sim_time_s"], 9) for t, _, m in messages if t == topic] for topic in ("/a", "/b")}
    assert times["/a"] == [round(0.01 * k, 9) for k in times_a]
    assert times["/b"] == [round(0.01 * k, 9) for k in times_b]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_two_linear_fmus_follow_each_algorithms_closed_form(oscillator, algorithm):
    """The oscillator through real FMUs (tests/mock_systems.py gives the recurrences, test_algorithms.py the
    same with mock slaves): Jacobi is explicit Euler, Gauss–Seidel symplectic Euler."""
    from mock_systems import jacobi_closed_form, seidel_closed_form

    summary = run_scenario(load_scenario(oscillator(stop=1.0, step=0.05, algorithm=algorithm)), record=False)
    x1, x2 = (jacobi_closed_form if algorithm == "jacobi" else seidel_closed_form)(0.05, 20)
    assert summary.outputs["a.y"] == pytest.approx(x1, rel=1e-12)
    assert summary.outputs["b.y"] == pytest.approx(x2, rel=1e-12)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_step_multiples_are_honoured_by_fmus(oscillator, algorithm):
    summary = run_scenario(load_scenario(oscillator(stop=1.2, step=0.01, algorithm=algorithm, multiple_b=4)),
                           record=False)
    assert (summary.outputs["a.steps"], summary.outputs["b.steps"]) == (120, 30)
    assert summary.outputs["b.t_end_s"] == pytest.approx(1.2, abs=1e-12)


def test_non_finite_outputs_are_warned_or_stop_the_run_through_the_cli(oscillator, tmp_path):
    """x0 = 1e308 and a = 10/s overflow a's exact step (e·1e308 = inf): a.y is inf after the first step, and
    b.y = −h·inf = −inf one Jacobi step later (through the connection)."""
    path = oscillator(stop=0.5, step=0.1, extra_a="a_per_s = 10.0")
    big = ("--set", "a.x0=1e308")
    warned = run_cli("run", path, "--no-record", "-q", *big)
    assert warned.returncode == 0, warned.stderr
    assert "warning: FMU 'a' output y = inf at t = 0.1 s" in warned.stderr
    assert "warning: FMU 'b' output y = -inf at t = 0.2 s" in warned.stderr
    stopped = run_cli("run", path, "--log", tmp_path / "inf.mcap", "-q", *big,
                      "--set", "simulation.on_nonfinite=stop")
    assert stopped.returncode == 1 and "Traceback" not in stopped.stderr
    assert "FMU 'a' output y = inf at simulated time t = 0.1 s (on_nonfinite = \"stop\")" in stopped.stderr
    assert "The log is complete and readable" in stopped.stderr
    refused = run_cli("validate", path, "--set", "simulation.on_nonfinite=explode")
    assert refused.returncode != 0 and "simulation.on_nonfinite: must be one of warn, stop, ignore" in refused.stderr
