"""FMUs in worker processes (``isolation = "process"``): faults end with a named error and a finished log, the
results are bit-identical to hosting the FMUs in the master, and workers never outlive the master.

The linear and native test FMUs are given by path, so the default policy (``isolation = "auto"``,
orchestrator/hosting.py) hosts them in workers as ``"process"`` does: the fault tests run with the default.

The faults are real: the linear test FMU (tests/fixtures/fmus/sc_test_linear.py) reads address 0, calls
``os._exit(7)`` or sleeps forever on request, the native C FMU (tests/fixtures/native_linear) never returns
from fmi2DoStep; a worker is SIGKILLed from outside, the master is SIGKILLed. Every log is read back with the
``mcap`` reader. The expected times come from the scenario: the oscillator steps 0.1 s, and a fault armed at
t = 0.5 s strikes in the step from 0.4 s, so the log holds t = 0, 0.1, …, 0.4 for each FMU.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO_ROOT, make_venv, read_log_messages, run_cli
from mcap.reader import make_reader

from orchestrator.errors import FmuError, FmuProcessError, RunFailed, ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.hosting import scenario_hosting
from orchestrator.model import DEFAULT_ISOLATION, HOSTINGS, ISOLATIONS
from orchestrator.scenario import load_scenario
from orchestrator.slaves import IsolatedSlave

PINNED = json.loads((Path(__file__).resolve().parents[1] / "fixtures" / "pinned" / "summaries.json").read_text())
COMPLETED_TIMES = [0.0, 0.1, 0.2, 0.3, 0.4]


def _scenario(oscillator, *, a="", b="", simulation="", fmu_a=None, **kwargs) -> Path:
    """The oscillator (tests/conftest.py) at 0.1 s steps with lines added to [simulation], a's and b's
    parameters."""
    path = oscillator(stop=kwargs.pop("stop", 2.0), step=0.1, extra_a=a, fmu_a=fmu_a, **kwargs)
    text = path.read_text().replace("[simulation]\n", f"[simulation]\n{simulation}\n", 1)
    path.write_text(text.replace("b_per_s = -1.0", f"b_per_s = -1.0\n{b}"))
    return path


def _finished_log(path) -> list[tuple[str, int, dict]]:
    """The log's messages, after checking that it was finished (the summary-indexed reader needs its footer)."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    messages = read_log_messages(path)
    assert summary is not None and summary.statistics.message_count == len(messages)
    return messages


def _times(messages, topic: str) -> list[float]:
    return [round(m["sim_time_s"], 9) for t, _, m in messages if t == topic]


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (from every process's /proc/PID/stat)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
                found.append(int(entry.name))
    return found


def _gone(pid: int) -> bool:
    """True when the process has ended (no /proc entry, or a zombie waiting for its new parent to reap it)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")


def _wait_until(condition, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            raise AssertionError("condition not reached in time")
        time.sleep(0.05)


def _hanging(pid: int) -> bool:
    """True once a process under ``pid`` sleeps in a step: the test FMUs hang in a sleep loop (the Python one in
    time.sleep, the native one in sleep(3)), and nothing else of a run sleeps (a waiting worker blocks in read, a
    master in poll). Read from each thread's kernel wait channel (/proc/PID/task/TID/wchan)."""
    found, todo = [], [pid]
    while todo:
        found += (more := [child for parent in todo for child in _children(parent)])
        todo = more
    for process in found:
        try:
            if any("nanosleep" in (task / "wchan").read_text() for task in Path(f"/proc/{process}/task").iterdir()):
                return True
        except (FileNotFoundError, ProcessLookupError):
            continue
    return False


def _wait_for_a_chunk(log: Path) -> None:
    """Until the run has stepped: its log holds a chunk of messages (more than 16 KiB: the header written at the
    start is under 2 KiB, one 256 KiB chunk of the oscillator's messages about 140 KiB zstd-compressed)."""
    _wait_until(lambda: log.exists() and log.stat().st_size > 16 * 1024)


# ----------------------------------------------------------------------------------------------- faults


@pytest.mark.parametrize(("fault", "ended", "printed"), [
    ("fail_segfault_at_s", "was killed by SIGSEGV (Segmentation fault)", "Fatal Python error: Segmentation fault"),
    ("fail_exit_at_s", "exited with code 7", None),
])
def test_a_worker_that_dies_ends_the_run_with_a_named_error_and_a_finished_log(oscillator, tmp_path, fault, ended,
                                                                               printed):
    path = _scenario(oscillator, a=f"{fault} = 0.5")
    log = tmp_path / "died.mcap"
    done = run_cli("run", path, "--log", log, "-q", timeout_s=120)
    assert done.returncode == 1, done.stderr  # not the signal's 139: the master did not crash
    assert f"FMU 'a' failed in fmi2DoStep at simulated time t = 0.4 s: its worker process {ended}." in done.stderr
    assert f"armed: will {fault.split('_')[1]} at t = 0.5 s" in done.stderr  # the FMU's own log, from the worker
    if printed:  # faulthandler's report, reduced to the crash and the FMU's own frame
        assert printed in done.stderr and "sc_test_linear.py" in done.stderr and "in do_step" in done.stderr
    assert "Traceback" not in done.stderr and "worker.py" not in done.stderr
    assert f"The log is complete and readable: {log}" in done.stderr
    messages = _finished_log(log)
    assert _times(messages, "/a") == _times(messages, "/b") == COMPLETED_TIMES
    last = [m for topic, _, m in messages if topic == "/events"][-1]
    assert last["level"] == 4 and f"its worker process {ended}" in last["message"]


@pytest.mark.parametrize("native", [False, True], ids=["python", "native"])
def test_a_hanging_fmu_is_killed_after_step_timeout(oscillator, native_fmu, tmp_path, native):
    path = _scenario(oscillator, simulation="step_timeout = 1.5",
                     a="hang_at_s = 0.5" if native else "fail_hang_at_s = 0.5", fmu_a=native_fmu if native else None)
    scenario = load_scenario(path)
    started = time.monotonic()
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "hung.mcap")
    assert time.monotonic() - started < 60  # it ended at all: without the limit it would hang forever
    error, summary = caught.value.error, caught.value.summary
    assert isinstance(error, FmuProcessError)
    assert (error.fmu, error.call, error.time_s, error.timed_out) == ("a", "fmi2DoStep", 0.4, True)
    assert "timed out after 1.5 s (step_timeout); its worker process was killed" in str(error)
    assert ("deliberate hang at t = 0.4 s" if native else "armed: will hang at t = 0.5 s") in str(error)
    assert summary.status == "failed" and summary.steps == 4
    messages = _finished_log(tmp_path / "hung.mcap")
    assert _times(messages, "/a") == _times(messages, "/b") == COMPLETED_TIMES


@pytest.mark.parametrize(("native", "signum"), [(False, signal.SIGINT), (True, signal.SIGTERM)],
                         ids=["python-sigint", "native-sigterm"])
def test_a_signal_interrupts_a_hanging_fmu_at_once_and_the_log_is_finished(oscillator, native_fmu, tmp_path,
                                                                          native, signum):
    """No step_timeout: only the stop request ends the hang (the master's wait polls its flag)."""
    path = _scenario(oscillator, a="hang_at_s = 0.5" if native else "fail_hang_at_s = 0.5",
                     fmu_a=native_fmu if native else None)
    log = tmp_path / "interrupted.mcap"
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--log", str(log), "-q"],
                               cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_until(lambda: len(_children(process.pid)) == 2)
    _wait_until(lambda: _hanging(process.pid))  # the run reaches the hanging step
    workers = _children(process.pid)
    sent = time.monotonic()
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert time.monotonic() - sent < 10  # "at once": the hanging worker gets a grace of 0.5 s, then is killed
    assert "interrupted at simulated time" in err and "Traceback" not in err
    messages = _finished_log(log)
    assert _times(messages, "/a") == _times(messages, "/b") == COMPLETED_TIMES
    assert messages[-1][2]["message"] == "interrupted by the user at t = 0.4 s"
    assert all(_gone(pid) for pid in workers)


def test_a_worker_killed_from_outside_is_reported_with_its_signal(oscillator, tmp_path):
    path = _scenario(oscillator, stop=1e6)
    log = tmp_path / "killed.mcap"
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--log", str(log), "-q"],
                               cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_until(lambda: len(_children(process.pid)) == 2)
    _wait_for_a_chunk(log)
    os.kill(_children(process.pid)[0], signal.SIGKILL)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 1, err
    assert "its worker process was killed by SIGKILL (Killed), from outside or by the kernel when memory ran out" in err
    assert "Traceback" not in err
    messages = _finished_log(log)
    steps_a, steps_b = (m["steps"] for m in (next(m for t, _, m in reversed(messages) if t == topic)
                                                for topic in ("/a", "/b")))
    assert steps_a == steps_b > 0  # every completed step is in the log, for both FMUs
    assert len(_times(messages, "/a")) == steps_a + 1  # t0, then one message per completed step


def test_workers_do_not_outlive_a_master_killed_by_sigkill(oscillator, tmp_path):
    path = _scenario(oscillator, a="fail_hang_at_s = 0.5")  # one worker hangs in fmi2DoStep, one waits
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--no-record", "-q"],
                               cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_until(lambda: len(_children(process.pid)) == 2)
    _wait_until(lambda: _hanging(process.pid))
    workers = _children(process.pid)
    process.kill()
    process.wait(timeout=30)
    _wait_until(lambda: all(_gone(pid) for pid in workers), timeout_s=10)


def test_when_one_fmu_fails_a_hanging_one_is_killed_after_a_short_grace(oscillator, tmp_path):
    """a crashes in the step from 0.4 s while b hangs in the same step: the run reports a, b is killed."""
    path = _scenario(oscillator, a="fail_segfault_at_s = 0.5", b="fail_hang_at_s = 0.5")
    started = time.monotonic()
    with pytest.raises(RunFailed, match="FMU 'a' failed in fmi2DoStep .* killed by SIGSEGV"):
        run_scenario(load_scenario(path), log_path=tmp_path / "both.mcap")
    assert time.monotonic() - started < 60
    messages = _finished_log(tmp_path / "both.mcap")
    assert _times(messages, "/a") == _times(messages, "/b") == COMPLETED_TIMES


def test_an_fmu_error_in_a_worker_reads_as_in_the_master(oscillator, tmp_path):
    """An FMI Error status is an FmuError with the FMU's own log, the same message whichever the hosting."""
    path = _scenario(oscillator, a="fail_raise_at_s = 0.5")
    messages = {}
    for isolation in HOSTINGS:
        done = run_cli("run", path, "--no-record", "-q", "--set", f"simulation.isolation={isolation}",
                       timeout_s=120)
        assert done.returncode == 1
        messages[isolation] = done.stderr
    assert messages["process"] == messages["none"]
    assert "FMU 'a' failed in fmi2DoStep at simulated time t = 0.4 s (status Fatal)" in messages["process"]


# ----------------------------------------------------------------------------------------------- results


@pytest.mark.parametrize(("algorithm", "multiple_b"), [("jacobi", 1), ("gauss-seidel", 1), ("jacobi", 3),
                                                       ("gauss-seidel", 2)])
def test_isolated_and_inline_runs_give_the_same_numbers_bit_for_bit(oscillator, tmp_path, algorithm, multiple_b):
    path = oscillator(stop=1.2, step=0.01, algorithm=algorithm, multiple_b=multiple_b)
    runs = {}
    for isolation in HOSTINGS:
        summary = run_scenario(load_scenario(path, {"simulation.isolation": isolation}),
                               log_path=tmp_path / f"{isolation}.mcap")
        runs[isolation] = (summary.outputs, [m for t, _, m in read_log_messages(summary.log_path) if t != "/events"])
    assert runs["process"] == runs["none"]  # floats compared exactly, every recorded message too


def test_a_native_fmus_strings_cross_the_process_boundary(native_fmu, tmp_path):
    """String input set through a port (sent with the step), String output read back with the step's answer."""
    scenario = load_scenario(_native_alone(native_fmu, tmp_path))
    slave = IsolatedSlave(scenario.fmus["n"])
    try:
        slave.instantiate()
        slave.initialize({}, 0.0, None)
        prefix = slave.port(["prefix"])["String"]
        outputs = slave.port(["label", "steps"], every_step=True)
        prefix.values[0] = b"tock"
        slave.set(prefix)
        for k in range(3):
            assert slave.do_step(0.1 * k, 0.1)
            slave.get(outputs["String"])
            slave.get(outputs["Integer"])
        assert outputs["String"].values[0] == b"tock 3" and outputs["Integer"].values[0] == 3
        assert slave.get_values(["label", "negative"]) == {"label": "tock 3", "negative": False}
        assert slave.worker["pid"] != os.getpid() and slave.worker["executable"] == sys.executable
    finally:
        slave.shutdown()


def _native_alone(native_fmu, tmp_path) -> Path:
    path = tmp_path / "native.toml"
    path.write_text(f'[simulation]\nname = "n"\nstop = 1.0\nstep = 0.1\n[fmus.n]\nfmu = "{native_fmu}"\n')
    return path


@pytest.mark.slow
@pytest.mark.parametrize("isolation", ["process"])
@pytest.mark.parametrize("case", sorted(PINNED))
def test_the_shipped_scenarios_give_the_pinned_results_with_the_other_isolation(case, isolation, tmp_path,
                                                                                 built_fmu):
    """tests/orchestrator/test_pinned_results.py checks the default hosting, which puts the shipped scenarios'
    built-in FMUs in the master (``"auto"``, as ``"none"`` would: tests/orchestrator/test_hosting.py); this one
    hosts them in workers, bit for bit."""
    for name in ("tether", "tps", "radiation", "helio"):
        built_fmu(name)
    pinned = PINNED[case]
    summary_file = tmp_path / "summary.json"
    sets = [arg for text in [*pinned["set"], f"simulation.isolation={isolation}"] for arg in ("--set", text)]
    done = run_cli("run", REPO_ROOT / pinned["scenario"], "--no-record", "-q", "--summary-json", summary_file,
                   *sets)
    assert done.returncode == 0, done.stderr
    summary = json.loads(summary_file.read_text())
    assert (summary["status"], summary["message"]) == (pinned["status"], pinned["message"])
    assert summary["statistics"]["steps"] == pinned["steps"]
    assert json.dumps(summary["outputs"], sort_keys=True) == json.dumps(pinned["outputs"], sort_keys=True)


# ----------------------------------------------------------------------------------------------- interpreters


def _other_pythons() -> list[Path]:
    """Python 3 interpreters of another minor version than this one, on PATH or beside this one (pyenv)."""
    mine = f"python3.{sys.version_info.minor}"
    names = [f"python3.{minor}" for minor in range(11, 20) if minor != sys.version_info.minor]
    found = [Path(p) for p in map(shutil.which, names) if p]
    base = Path(sys._base_executable).resolve()
    if len(base.parents) > 2:
        found += [p for p in sorted(base.parents[2].glob("*/bin/python3.1*")) if p.name in names]
    return [p for p in found if p.name != mine]


@pytest.fixture(scope="session")
def other_python() -> Path:
    """A virtual environment of another Python version with fmpy and pythonfmu (built once, kept in build/)."""
    for interpreter in _other_pythons():
        version = subprocess.run([str(interpreter), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                                 capture_output=True, text=True).stdout.strip()
        venv = REPO_ROOT / "build" / "test-venvs" / f"py{version}"
        python = venv / "bin" / "python"
        ready = venv / ".ready"
        if not ready.exists():
            if make_venv(interpreter, venv, ["fmpy>=0.3.20,<0.4", "pythonfmu>=0.7,<0.8"]).returncode != 0:
                continue
            ready.touch()
        return python
    pytest.skip("no other Python 3 version on this machine (or fmpy could not be installed into one)")


@pytest.mark.slow
def test_an_fmu_runs_in_another_python_version(oscillator, tmp_path, other_python):
    """b is hosted by another Python version; the run's numbers are those of the inline run, bit for bit."""
    path = oscillator(stop=0.5, step=0.01)
    path.write_text(path.read_text().replace("[fmus.b]\n", f'[fmus.b]\npython = "{other_python}"\n'))
    scenario = load_scenario(path)
    assert scenario.fmus["b"].python == str(other_python)
    slave = IsolatedSlave(scenario.fmus["b"], python=scenario.fmus["b"].python)
    try:
        slave.instantiate()
        slave.initialize({}, 0.0, None)
        assert slave.get_values(["y"]) == {"y": 0.0}
        version = subprocess.run([str(other_python), "-c", "import sys; print(sys.version.split()[0])"],
                                 capture_output=True, text=True).stdout.strip()
        assert slave.worker["version"] == version != sys.version.split()[0]
    finally:
        slave.shutdown()
    isolated = run_scenario(scenario, record=False)
    inline = run_scenario(load_scenario(oscillator(stop=0.5, step=0.01, name="inline.toml"),
                                        {"simulation.isolation": "none"}), record=False)
    assert isolated.outputs == inline.outputs


def test_an_interpreter_without_fmpy_is_a_clear_error_at_instantiation(oscillator, tmp_path):
    bare = tmp_path / "bare"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(bare)], check=True)
    path = oscillator(stop=0.5, step=0.1)
    path.write_text(path.read_text().replace("[fmus.b]\n", f'[fmus.b]\npython = "{bare / "bin" / "python"}"\n'))
    with pytest.raises(RunFailed) as caught:
        run_scenario(load_scenario(path), record=False)
    assert isinstance(caught.value.error, FmuProcessError)
    message = str(caught.value)
    assert message.startswith("FMU 'b' failed in fmi2Instantiate at simulated time t = 0 s: its worker process "
                              "exited with code 1 before it served a call")
    assert "needs fmpy and the FMU's own packages" in message and "No module named 'fmpy'" in message
    assert "Traceback" not in message


# ----------------------------------------------------------------------------------------------- the scenario


def test_isolation_keys_are_validated_with_file_and_key(oscillator, tmp_path):
    path = oscillator(stop=1.0, step=0.1)
    text = path.read_text().replace("[simulation]\n", '[simulation]\nisolation = "thread"\nstep_timeout = -1\n', 1)
    text = text.replace("[fmus.a]\n", '[fmus.a]\nisolation = "none"\npython = "no/such/python"\nstep_timeout = 2\n')
    text = text.replace("[fmus.b]\n", '[fmus.b]\nstep_timeout = "soon"\n')
    path.write_text(text)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    found = {(p.key, p.message) for p in caught.value.problems}
    assert all(p.file == str(path) for p in caught.value.problems)
    assert found == {
        ("simulation.isolation", "must be one of 'auto', 'process', 'none', got 'thread'"),
        ("simulation.step_timeout", "must be a positive number of seconds, got -1"),
        ("fmus.a.python", "no executable Python interpreter at 'no/such/python'"),
        ("fmus.a.step_timeout", "needs isolation = \"process\" (an FMU in the master's process cannot be stopped)"),
        ("fmus.b.step_timeout", "must be a positive number of seconds, got 'soon'"),
    }


def test_a_run_timeout_with_fmus_in_the_master_is_a_problem(oscillator):
    path = oscillator(stop=1.0, step=0.1)
    path.write_text(path.read_text().replace("[simulation]\n", '[simulation]\nstep_timeout = 5\n', 1))
    with pytest.raises(ScenarioError, match=r"simulation.step_timeout: needs isolation = \"process\" .*: a, b"):
        load_scenario(path, {"simulation.isolation": "none"})
    scenario = load_scenario(path)  # the default hosting can stop them: it puts them in workers
    assert scenario.simulation.step_timeout_s == 5.0 and scenario.simulation.isolation == DEFAULT_ISOLATION
    assert all(hosting.in_worker for hosting in scenario_hosting(scenario).values())


def test_a_per_fmu_isolation_overrides_the_runs(oscillator):
    path = oscillator(stop=0.3, step=0.1)
    path.write_text(path.read_text().replace("[fmus.a]\n", '[fmus.a]\nisolation = "none"\n'))
    from orchestrator.slaves import FmuSlave, make_slave

    scenario = load_scenario(path, {"simulation.isolation": "process"})
    a = make_slave(scenario.fmus["a"], scenario.simulation)
    b = make_slave(scenario.fmus["b"], scenario.simulation)
    try:
        assert type(a) is FmuSlave and type(b) is IsolatedSlave and b.steps_concurrently
    finally:
        a.close()
        b.close()
    assert run_scenario(scenario, record=False).ok


def test_an_isolated_slave_error_leaves_it_closable(oscillator):
    """After an FmuError, terminate/close/shutdown work and end the worker."""
    scenario = load_scenario(_scenario(oscillator, a="fail_raise_at_s = 0.25"))
    slave = IsolatedSlave(scenario.fmus["a"])
    slave.instantiate()
    slave.initialize(scenario.fmus["a"].parameters, 0.0, None)
    assert slave.do_step(0.0, 0.1) and slave.do_step(0.1, 0.1)
    with pytest.raises(FmuError, match="fmi2DoStep at simulated time t = 0.2 s"):
        slave.do_step(0.2, 0.1)
    pid = slave.worker["pid"]
    slave.shutdown()
    slave.close()  # idempotent
    _wait_until(lambda: _gone(pid), timeout_s=10)


# ----------------------------------------------------------------------------------------------- FMI 3.0


def _fmi3_oscillator(oscillator, native_fmu3, **kwargs) -> Path:
    """The oscillator with the native FMI 3.0 FMU (tests/fixtures/native_linear3) as x1 (``a``) beside the FMI 2.0
    linear FMU (``b``); an event sets a's Int16 input at t = 0.5 s (its String output then changes)."""
    path = oscillator(fmu_a=native_fmu3, extra_a='prefix = "tick"', **kwargs)
    path.write_text(path.read_text() + '\n[[events]]\nat = 0.5\nset = { "a.offset" = 1000 }\n')
    return path


def test_fmi3_fmus_are_isolated_like_fmi2_ones(oscillator, native_fmu3):
    """The default hosting, the isolation keys and their checks are those of an FMI 2.0 FMU."""
    from orchestrator.slaves import Fmu3Slave, make_slave

    path = _fmi3_oscillator(oscillator, native_fmu3, stop=1.0, step=0.1)
    scenario = load_scenario(path)
    assert scenario.fmus["a"].model.fmi_version == "3.0" and scenario.fmus["a"].isolation is None
    inline = load_scenario(path, {"simulation.isolation": "none"})
    for loaded, hosting in ((scenario, IsolatedSlave), (inline, Fmu3Slave)):
        slave = make_slave(loaded.fmus["a"], loaded.simulation)
        try:
            assert type(slave) is hosting
        finally:
            slave.close()
    text = path.read_text()
    path.write_text(text.replace("[fmus.a]\n", '[fmus.a]\nisolation = "process"\nstep_timeout = 5\n'))
    assert load_scenario(path, {"simulation.isolation": "none"}).fmus["a"].step_timeout_s == 5.0
    path.write_text(text.replace("[fmus.a]\n", '[fmus.a]\nisolation = "none"\nstep_timeout = 5\n'))
    with pytest.raises(ScenarioError, match=r"fmus.a.step_timeout: needs isolation = \"process\""):
        load_scenario(path)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "step-control"])
def test_isolated_fmi3_fmus_give_the_inline_numbers_bit_for_bit(oscillator, native_fmu3, tmp_path, algorithm):
    """Every recorded value (Float32, UInt64, Int8, Boolean and String outputs among them) and the outputs, for
    Jacobi, Gauss–Seidel and adaptive steps (which save and restore both FMUs' states in their workers)."""
    path = _fmi3_oscillator(oscillator, native_fmu3, stop=1.2, step=0.01,
                            algorithm="gauss-seidel" if algorithm == "gauss-seidel" else "jacobi")
    if algorithm == "step-control":
        path.write_text(path.read_text().replace("[fmus.a]\n", "[simulation.step_control]\ntolerance = 1e-5\n\n"
                                                 "[fmus.a]\n", 1))
    runs = {}
    for isolation in HOSTINGS:
        summary = run_scenario(load_scenario(path, {"simulation.isolation": isolation}),
                               log_path=tmp_path / f"{isolation}.mcap")
        assert summary.status == "completed"
        runs[isolation] = (summary.outputs, [m for t, _, m in read_log_messages(summary.log_path) if t != "/events"])
    assert runs["process"] == runs["none"]
    outputs, messages = runs["process"]
    assert outputs["a.label"] == f"tick {outputs['a.steps'] + 1000}" and outputs["a.big_steps"] > 2**32
    if algorithm == "step-control":
        assert len(messages) != 2 * 121  # the step size changed (a fixed 0.01 s would give 121 per FMU)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_an_isolated_fmi3_build_gives_the_inline_numbers_bit_for_bit(tmp_path, linear_fmu, algorithm):
    """tps@fmi3 (pythonfmu3) coupled both ways to the FMI 2.0 linear FMU: an entry-like altitude and speed from
    the linear FMU's decaying state, its heat flux back into the linear FMU's input. In subprocesses (a built
    physics FMU never loads in pytest); every recorded value compared. The default policy ("auto") hosts the two
    apart, tps in the master and the linear FMU (given by path) in a worker: the same numbers again."""
    path = tmp_path / "tps3.toml"
    path.write_text(f"""\
[simulation]
name = "tps3"
stop = 3.0
step = 0.05
algorithm = "{algorithm}"

[fmus.tps]
fmu = "tps@fmi3"

[fmus.lin]
fmu = "{linear_fmu}"
parameters = {{ a_per_s = -0.5, b_per_s = 1.0, x0 = 1.0 }}

[[connections]]
from = "lin.y"
to = "tps.altitude_km"
factor = 60.0
offset = 40.0

[[connections]]
from = "lin.y"
to = "tps.speed_m_per_s"
factor = 7000.0

[[connections]]
from = "tps.heat_flux_W_per_m2"
to = "lin.u"
factor = 1e-7

[record]
signals = ["*"]
""")
    runs = {}
    for isolation in ISOLATIONS:
        log, summary_file = tmp_path / f"{isolation}.mcap", tmp_path / f"{isolation}.json"
        done = run_cli("run", path, "--log", log, "-q", "--summary-json", summary_file,
                       "--set", f"simulation.isolation={isolation}", timeout_s=120)
        assert done.returncode == 0, done.stderr
        summary = json.loads(summary_file.read_text())
        assert summary["fmus"]["tps"]["path"].endswith("fmi3/tps.fmu")
        expected = {"auto": ("none", "process")}.get(isolation, (isolation, isolation))
        assert (summary["fmus"]["tps"]["hosting"], summary["fmus"]["lin"]["hosting"]) == expected
        runs[isolation] = (summary["outputs"], [m for t, _, m in read_log_messages(log) if t != "/events"])
    assert runs["process"] == runs["none"] == runs["auto"]
    assert runs["process"][0]["tps.peak_heat_flux_W_per_m2"] > 0 and runs["process"][0]["lin.y"] != math.exp(-1.5)


def _worker_with(library: str, workers: list[int]) -> int:
    """The worker process that has ``library`` mapped (the one hosting that FMU)."""
    return next(pid for pid in workers if library in Path(f"/proc/{pid}/maps").read_text())


def test_an_isolated_fmi3_fmu_whose_worker_is_killed_is_a_named_error_and_the_log_is_finished(oscillator, native_fmu3,
                                                                                            tmp_path):
    path = _fmi3_oscillator(oscillator, native_fmu3, stop=1e6, step=0.1)
    log = tmp_path / "killed.mcap"
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--log", str(log), "-q"],
                               cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_until(lambda: len(_children(process.pid)) == 2)
    _wait_for_a_chunk(log)
    os.kill(_worker_with("sc_native_linear3", _children(process.pid)), signal.SIGKILL)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 1, err
    # the call it was in: the step, or reading a's Int16 input for the log after it (not an every-step port)
    assert re.search(r"FMU 'a' failed in fmi3(DoStep|GetInt16) at simulated time t = [0-9.e+]+ s: its worker "
                     r"process was killed by SIGKILL \(Killed\), from outside or by the kernel when memory ran out",
                     err), err
    assert "Traceback" not in err
    messages = _finished_log(log)
    steps = [next(m for t, _, m in reversed(messages) if t == topic)["steps"] for topic in ("/a", "/b")]
    assert steps[0] == steps[1] > 0 and len(_times(messages, "/a")) == steps[0] + 1


def test_an_isolated_fmi3_slave_names_the_fmi3_calls_when_its_worker_dies(native_fmu3, tmp_path):
    """A worker killed between steps: the next step is an FmuProcessError naming fmi3DoStep, its time and how the
    process ended; an FMU error reads the same isolated as in the master."""
    scenario = load_scenario(_native_alone(native_fmu3, tmp_path))
    slave = IsolatedSlave(scenario.fmus["n"])
    try:
        slave.instantiate()
        slave.initialize({}, 0.0, None)
        assert slave.do_step(0.0, 0.1) and slave.get_values(["steps", "big_steps"]) == {"steps": 1,
                                                                                        "big_steps": 2**40 + 1}
        pid = slave.worker["pid"]
        os.kill(pid, signal.SIGKILL)
        _wait_until(lambda: _gone(pid), timeout_s=10)
        with pytest.raises(FmuProcessError) as caught:
            slave.do_step(0.1, 0.1)
    finally:
        slave.shutdown()
    error = caught.value
    assert (error.fmu, error.call, error.time_s) == ("n", "fmi3DoStep", 0.1)
    assert "its worker process was killed by SIGKILL" in str(error)
    errors = {}
    for isolation in HOSTINGS:
        path = _native_alone(native_fmu3, tmp_path)
        path.write_text(path.read_text() + "[fmus.n.parameters]\nfail_error_at_s = 0.5\n")
        with pytest.raises(RunFailed) as failed:
            run_scenario(load_scenario(path, {"simulation.isolation": isolation}), record=False)
        errors[isolation] = failed.value.error
    assert str(errors["process"]) == str(errors["none"]) and errors["process"].call == "fmi3DoStep"
    assert not isinstance(errors["process"], FmuProcessError)


def test_a_failing_set_names_its_call_why_and_variables_alike_in_both_hostings(native_fmu, tmp_path):
    """``set_values``' ``why`` is in the error whether the FMU is in the master's process or in a worker: the
    native FMU refuses to have its output y set (fmi2SetReal returns Error)."""
    from orchestrator.slaves import in_process_slave

    errors = {}
    for isolation in HOSTINGS:
        instance = load_scenario(_native_alone(native_fmu, tmp_path)).fmus["n"]
        slave = IsolatedSlave(instance) if isolation == "process" else in_process_slave(instance)
        try:
            slave.instantiate()
            slave.initialize({}, 0.0, None)
            with pytest.raises(FmuError) as caught:
                slave.set_values({"y": 2.0}, "scheduled event")
        finally:
            slave.shutdown()
        errors[isolation] = caught.value
    assert set(errors) == {"none", "process"}
    assert errors["process"].call == errors["none"].call == "fmi2SetReal (scheduled event: y)"
    assert str(errors["process"]) == str(errors["none"])
    assert "failed in fmi2SetReal (scheduled event: y) at simulated time t = 0 s (status Error)" in str(errors["none"])


def test_an_isolated_fmi3_slave_names_an_events_set_in_fmi3_terms(native_fmu3, tmp_path):
    """An event's set, to the worker of an FMI 3.0 FMU that has died by then, is named in FMI 3.0 terms, with why
    and what it sets (as the FMU's own error would be)."""
    slave = IsolatedSlave(load_scenario(_native_alone(native_fmu3, tmp_path)).fmus["n"])
    try:
        slave.instantiate()
        slave.initialize({}, 0.0, None)
        pid = slave.worker["pid"]
        os.kill(pid, signal.SIGKILL)
        _wait_until(lambda: _gone(pid), timeout_s=10)
        with pytest.raises(FmuProcessError) as caught:
            slave.set_values({"steps": 5}, "scheduled event")
    finally:
        slave.shutdown()
    assert caught.value.call == "fmi3SetInt32 (scheduled event: steps)"


# ----------------------------------------------------------------------------------------------- sweeps

SWEEP = """\
[simulation]
name = "faults"
stop = 2.0
step = 0.1

[fmus.lin]
fmu = "{fmu}"
parameters = {{ x0 = 1.0 }}

[sweep]
name = "faults"
outputs = ["lin.y"]
"""


def _sweep_files(tmp_path, linear_fmu, rows: str) -> tuple[Path, Path]:
    scenario = tmp_path / "faults.toml"
    scenario.write_text(SWEEP.format(fmu=linear_fmu))
    cases = tmp_path / "cases.csv"
    cases.write_text(rows)
    return scenario, cases


def _table(path: Path) -> dict[str, dict[str, str]]:
    import csv

    with open(path, newline="") as handle:
        return {row["case"]: row for row in csv.DictReader(handle)}


@pytest.mark.slow
def test_a_case_over_its_case_timeout_is_stopped_with_a_finished_log_and_the_sweep_goes_on(tmp_path, linear_fmu):
    """The limit (5 s) is generous for the case that does not hang (its FMU's worker starts, 100 steps: under a
    second); it counts from the case's own start, not the fork server's (docs/sweeps.md)."""
    scenario, cases = _sweep_files(tmp_path, linear_fmu, "case,lin.fail_hang_at_s\nhangs,0.5\nfine,-1\n")
    done = run_cli("sweep", scenario, "--cases", cases, "-o", tmp_path / "out", "--case-timeout", "5", "-q",
                   timeout_s=120)
    assert done.returncode == 1, done.stderr
    rows = _table(tmp_path / "out" / "results.csv")
    assert rows["fine"]["status"] == "completed" and float(rows["fine"]["lin.y"]) == 1.0
    assert rows["hangs"]["status"] == "timed out"
    assert rows["hangs"]["error"] == ("exceeded --case-timeout 5 s and finished its log: interrupted by the user "
                                      "at t = 0.4 s")
    assert "timed out hangs: exceeded --case-timeout 5 s" in done.stdout
    messages = _finished_log(rows["hangs"]["log"])
    assert _times(messages, "/lin") == COMPLETED_TIMES
    rerun = run_cli("sweep", scenario, "--cases", cases, "-o", tmp_path / "out", "--case-timeout", "1", "-q",
                    timeout_s=120)  # only the case that hangs runs again
    assert "1 already done, 1 run" in rerun.stdout  # a timed-out case is not finished: resume runs it again


def test_a_case_whose_fmu_process_dies_is_retried_once_and_recorded_as_died(tmp_path, linear_fmu):
    scenario, cases = _sweep_files(tmp_path, linear_fmu, "case,lin.fail_exit_at_s\nexits,0.5\nfine,-1\n")
    done = run_cli("sweep", scenario, "--cases", cases, "-o", tmp_path / "out", "-q", timeout_s=120)
    assert done.returncode == 1, done.stderr
    rows = _table(tmp_path / "out" / "results.csv")
    assert (rows["exits"]["status"], rows["exits"]["attempts"]) == ("died", "2")
    assert "FMU 'lin' failed in fmi2DoStep at simulated time t = 0.4 s: its worker process exited with code 7" in (
        rows["exits"]["error"])
    assert json.loads((tmp_path / "out" / "exits.json").read_text())["exit_codes"] == [7, 7]
    assert _times(_finished_log(rows["exits"]["log"]), "/lin") == COMPLETED_TIMES  # the case itself survived
    assert rows["fine"]["status"] == "completed"


@pytest.mark.slow  # a sweep process, its case hanging, then SIGTERM: 2–3 s
def test_sigterm_to_a_sweep_interrupts_a_hanging_case_which_finishes_its_log(tmp_path, linear_fmu):
    scenario, cases = _sweep_files(tmp_path, linear_fmu, "case,lin.fail_hang_at_s\nhangs,0.5\n")
    sweep = subprocess.Popen([sys.executable, "-m", "orchestrator", "sweep", str(scenario), "--cases", str(cases),
                              "-o", str(tmp_path / "out"), "-q"], cwd=REPO_ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    log = tmp_path / "out" / "hangs.mcap"
    _wait_until(lambda: log.exists() and log.stat().st_size > 0)
    _wait_until(lambda: _hanging(sweep.pid))  # the case reaches its hanging step
    sent = time.monotonic()
    sweep.send_signal(signal.SIGTERM)
    _, err = sweep.communicate(timeout=60)
    assert sweep.returncode == 130, err
    assert time.monotonic() - sent < 20
    row = _table(tmp_path / "out" / "results.csv")["hangs"]
    assert row["status"] == "interrupted"
    messages = _finished_log(log)
    assert _times(messages, "/lin") == COMPLETED_TIMES
    assert messages[-1][2]["message"] == "interrupted by the user at t = 0.4 s"
