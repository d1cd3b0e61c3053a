"""A master with threads has its isolated FMUs' workers forked by its fork server (orchestrator/slaves/forkserver.py)
instead of started as fresh interpreters: the same numbers as a worker forked from a one-thread master, the same
containment of crashes and hangs, and nothing outlives the master.

``threaded`` runs a thread beside the test, so that forking from the pytest process is unsafe
(``supervision.fork_is_safe``) whether or not pytest-xdist already runs threads in it. The faults are the linear
test FMU's (tests/fixtures/fmus/sc_test_linear.py), armed at t = 0.5 s: they strike in the step from 0.4 s.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from helpers import REPO_ROOT, read_log_messages, run_cli
from test_isolation import COMPLETED_TIMES, _children, _finished_log, _gone, _hanging, _scenario, _times, _wait_until

from orchestrator.errors import FmuProcessError, RunFailed
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.slaves import IsolatedSlave
from orchestrator.slaves.forkserver import WorkerForkServer
from orchestrator.slaves.supervision import fork_is_safe


@pytest.fixture
def threaded():
    """A second thread in this process for the test's duration."""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, name="test-second-thread", daemon=True)
    thread.start()
    assert not fork_is_safe()
    yield
    stop.set()
    thread.join()


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def test_a_master_with_threads_gets_workers_from_its_fork_server_with_the_numbers_of_forked_ones(
        oscillator, tmp_path, threaded):
    path = oscillator(stop=1.2, step=0.01, algorithm="gauss-seidel", multiple_b=2)
    scenario = load_scenario(path, {"simulation.isolation": "process"})
    slave = IsolatedSlave(scenario.fmus["a"])
    try:
        slave.instantiate()
        slave.initialize(scenario.fmus["a"].parameters, 0.0, None)
        server = WorkerForkServer.of_this_process()
        assert server is not None and _parent(slave.worker["pid"]) == server.pid != os.getpid()
        assert slave.worker["executable"] == sys.executable
    finally:
        slave.shutdown()
    summary = run_scenario(scenario, log_path=tmp_path / "served.mcap")
    assert WorkerForkServer.of_this_process() is server  # one server for the process's runs
    # the same run by a master of one thread (the CLI's process), whose workers it forks itself
    done = run_cli("run", path, "--set", "simulation.isolation=process", "--log", tmp_path / "forked.mcap", "-q",
                   timeout_s=120)
    assert done.returncode == 0, done.stderr
    messages = {name: [m for t, _, m in read_log_messages(tmp_path / f"{name}.mcap") if t != "/events"]
                for name in ("served", "forked")}
    assert messages["served"] == messages["forked"] and len(messages["served"]) > 100  # floats compared exactly
    assert summary.status == "completed"


@pytest.mark.parametrize(("fault", "ended"), [
    ("fail_segfault_at_s", "was killed by SIGSEGV (Segmentation fault)"),
    ("fail_exit_at_s", "exited with code 7"),
])
def test_a_served_worker_that_dies_is_named_with_how_it_ended(oscillator, tmp_path, threaded, fault, ended):
    scenario = load_scenario(_scenario(oscillator, a=f"{fault} = 0.5"))
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "died.mcap")
    error = caught.value.error
    assert isinstance(error, FmuProcessError) and (error.fmu, error.call, error.time_s) == ("a", "fmi2DoStep", 0.4)
    assert f"its worker process {ended}" in str(error)
    if "SIGSEGV" in ended:  # faulthandler's report, from the worker's output
        assert "Fatal Python error: Segmentation fault" in str(error) and "sc_test_linear.py" in str(error)
    messages = _finished_log(tmp_path / "died.mcap")
    assert _times(messages, "/a") == _times(messages, "/b") == COMPLETED_TIMES


def test_a_hanging_served_worker_is_killed_after_step_timeout(oscillator, tmp_path, threaded):
    scenario = load_scenario(_scenario(oscillator, simulation="step_timeout = 1.0", a="fail_hang_at_s = 0.5"))
    started = time.monotonic()
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "hung.mcap")
    assert time.monotonic() - started < 30
    error = caught.value.error
    assert isinstance(error, FmuProcessError) and error.timed_out and (error.fmu, error.time_s) == ("a", 0.4)
    assert "timed out after 1 s (step_timeout); its worker process was killed" in str(error)
    assert _times(_finished_log(tmp_path / "hung.mcap"), "/a") == COMPLETED_TIMES


def test_a_fork_server_killed_mid_run_fails_that_run_by_name_and_the_next_run_gets_a_new_one(oscillator, tmp_path,
                                                                                            threaded):
    """The server's workers die with it (SIGKILL): the run ends with the FMU named and a finished log; the next
    run starts another server."""
    scenario = load_scenario(_scenario(oscillator, stop=1e6))
    killed = WorkerForkServer.of_this_process()
    assert killed is not None

    def kill_once_stepping() -> None:
        _wait_until(lambda: (tmp_path / "cut.mcap").exists() and (tmp_path / "cut.mcap").stat().st_size > 16 * 1024)
        os.kill(killed.pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_once_stepping)
    killer.start()
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "cut.mcap")
    killer.join()
    assert isinstance(caught.value.error, FmuProcessError)
    assert "its worker process was killed by SIGKILL" in str(caught.value.error)
    _finished_log(tmp_path / "cut.mcap")
    summary = run_scenario(load_scenario(_scenario(oscillator, stop=0.5)), log_path=tmp_path / "next.mcap")
    replacement = WorkerForkServer.of_this_process()
    assert summary.status == "completed" and replacement is not killed and replacement.pid != killed.pid


def test_the_server_outlives_the_thread_that_started_it_and_dies_with_the_master(oscillator, tmp_path):
    """``PR_SET_PDEATHSIG`` would end the server with the thread that started it: the server is started by a
    thread that ends at once, and still serves the master's next run; the master SIGKILLed with a worker hanging
    in its step, the server and the workers end within seconds (the server checks its parent every second)."""
    path = _scenario(oscillator, a="fail_hang_at_s = 0.5")
    script = textwrap.dedent(f"""
        import threading
        from orchestrator.execution import run_scenario
        from orchestrator.scenario import load_scenario
        from orchestrator.slaves.forkserver import WorkerForkServer
        starter = threading.Thread(target=WorkerForkServer.of_this_process)
        starter.start()
        starter.join()
        threading.Thread(target=threading.Event().wait, daemon=True).start()  # forking from here is unsafe
        print(WorkerForkServer.of_this_process().pid, flush=True)
        run_scenario(load_scenario({str(path)!r}), record=False)
    """)
    master = subprocess.Popen([sys.executable, "-c", script], cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True)
    server = int(master.stdout.readline())
    _wait_until(lambda: _hanging(master.pid))
    assert _children(master.pid) == [server]  # the workers are the server's, not the master's
    workers = _children(server)
    assert len(workers) == 2
    master.kill()
    master.wait(timeout=30)
    _wait_until(lambda: all(_gone(pid) for pid in [server, *workers]), timeout_s=10)


def test_without_a_fork_server_the_workers_are_fresh_interpreters_with_the_same_numbers(oscillator, tmp_path,
                                                                                      threaded, monkeypatch,
                                                                                      capfd):
    """A server that cannot be started (here: its start fails at once) leaves this process without one; each
    worker is then a fresh interpreter, as before the server, and nothing is printed."""
    path = oscillator(stop=0.5, step=0.01)
    served = run_scenario(load_scenario(path, {"simulation.isolation": "process"}), log_path=tmp_path / "a.mcap")

    def cannot_start(self) -> None:
        raise OSError("no fork server here")

    monkeypatch.setattr(WorkerForkServer, "_current", None)
    monkeypatch.setattr(WorkerForkServer, "__init__", cannot_start)
    scenario = load_scenario(path, {"simulation.isolation": "process"})
    slave = IsolatedSlave(scenario.fmus["a"])
    try:
        slave.instantiate()
        slave.initialize(scenario.fmus["a"].parameters, 0.0, None)
        assert _parent(slave.worker["pid"]) == os.getpid()  # a child of this process: a fresh interpreter
    finally:
        slave.shutdown()
    fresh = run_scenario(scenario, log_path=tmp_path / "b.mcap")
    assert fresh.outputs == served.outputs and fresh.status == served.status == "completed"
    assert [m for t, _, m in read_log_messages(tmp_path / "a.mcap") if t != "/events"] == \
           [m for t, _, m in read_log_messages(tmp_path / "b.mcap") if t != "/events"]
    assert capfd.readouterr().err == ""
