"""The execution's roles — observers, manipulators, outcomes, the time grid — with pure-Python slaves
(``MockSlave``): no FMU is built or loaded here. The slaves and closed forms are those of test_algorithms.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from helpers import read_log_messages
from mock_systems import jacobi_closed_form, linear, ring, run_mocks, scenario_of

from orchestrator.errors import NonFiniteOutput, RunFailed, RunInterrupted
from orchestrator.execution import run_scenario
from orchestrator.manipulators import Manipulator
from orchestrator.model import NS_PER_S, Connection, Event, SignalRef
from orchestrator.observers import Observer
from orchestrator.outcome import Status
from orchestrator.slaves import MockSlave


def test_a_run_of_mock_slaves_matches_the_closed_form_and_records_every_step(tmp_path):
    slaves = ring()
    summary = run_mocks(slaves, tmp_path, step_s=0.05, stop_s=1.0)
    assert summary.status == Status.COMPLETED and summary.steps == 20
    assert (summary.outputs["a.y"], summary.outputs["b.y"]) == jacobi_closed_form(0.05, 20)
    messages = read_log_messages(summary.log_path)
    a_times = [values["sim_time_s"] for topic, _, values in messages if topic == "/a"]
    assert a_times == [pytest.approx(k * 0.05, abs=1e-12) for k in range(21)]
    assert [call for call, _ in slaves["a"].calls[:2]] == ["instantiate", "initialize"]
    assert [call for call, _ in slaves["a"].calls[-2:]] == ["terminate", "close"]


def test_a_failing_slave_gives_run_failed_with_the_summary_and_a_finished_log(tmp_path):
    slaves = ring(b={"fail_at_s": 0.52})
    with pytest.raises(RunFailed) as caught:
        run_mocks(slaves, tmp_path, step_s=0.1, stop_s=1.0)
    failure = caught.value
    assert (failure.error.fmu, failure.error.call) == ("b", "fmi2DoStep")
    assert failure.summary.status == Status.FAILED and failure.summary.sim_end_s == pytest.approx(0.5)
    events = [values for topic, _, values in read_log_messages(tmp_path / "mock.mcap") if topic == "/events"]
    assert "FMU 'b' failed in fmi2DoStep" in events[-1]["message"] and events[-1]["name"] == "b"
    assert [call for call, _ in slaves["a"].calls[-2:]] == ["terminate", "close"]  # the others shut down too


def test_a_slave_that_ends_the_run_terminates_it_normally():
    slaves = ring()
    slaves["c"] = MockSlave("c", outputs={}, on_step=lambda t, h, v: t + h < 0.3 - 1e-9)
    summary = run_mocks(slaves, stop_s=1.0, step_s=0.1)
    assert summary.status == Status.TERMINATED and "ended by FMU c" in summary.message
    assert summary.sim_end_s == pytest.approx(0.3)


def test_stop_when_is_an_observer_that_stops_the_run_after_the_step_the_flag_rose():
    slaves = ring()
    slaves["flag"] = MockSlave("flag", outputs={"up": lambda t, v: t >= 0.25 - 1e-9},
                               output_types={"up": "Boolean"})
    summary = run_mocks(slaves, stop_s=None, step_s=0.1, stop_when=SignalRef("flag", "up"))
    assert summary.status == Status.STOPPED and summary.sim_end_s == pytest.approx(0.3)
    assert summary.message == "flag.up became true at t = 0.3 s"


def test_observers_and_manipulators_are_called_at_their_points(monkeypatch):
    """A counting observer sees initialization, every step and the end; a scheduled event changes an input."""
    seen: list = []

    class Counting(Observer):
        def simulation_initialized(self, k, t_ns):
            seen.append(("initialized", k, t_ns))

        def step_complete(self, k, t_ns):
            seen.append(("step", k, t_ns))

        def simulation_ended(self, outcome):
            seen.append(("ended", outcome.status, outcome.steps, outcome.time_ns))

    import orchestrator.execution as execution

    original = execution.Execution.set_up

    def set_up(self, *args):
        original(self, *args)
        self.observers.append(Counting())
        self.observers[-1].simulation_initialized(self.k, self.t_ns)

    monkeypatch.setattr(execution.Execution, "set_up", set_up)
    slaves = {"c": MockSlave("c", inputs={"u": 0.0}, outputs={"y": lambda t, v: v["u"]})}
    event = Event(round(0.2 * NS_PER_S), ((SignalRef("c", "u"), 5.0),))
    summary = run_mocks(slaves, connections=(), stop_s=0.4, step_s=0.1, events=[event])
    assert seen[0] == ("initialized", 0, 0)
    assert [entry[1] for entry in seen if entry[0] == "step"] == [1, 2, 3, 4]
    assert seen[-1] == ("ended", Status.COMPLETED, 4, 400_000_000)
    assert summary.outputs["c.y"] == 5.0
    assert ("fmi2Set* (scheduled event)", pytest.approx(0.2)) in slaves["c"].calls
    assert issubclass(execution.ScheduledEvents, Manipulator)


def test_an_interrupted_run_reports_the_time_it_reached(tmp_path):
    """Ctrl-C is a flag read between steps: the run ends at the step it had reached, its log finished."""
    def interrupt_at_half(t_s, h_s, v):
        if t_s + h_s >= 0.5 - 1e-9:
            raise KeyboardInterrupt  # as the flag's second Ctrl-C would, from inside the loop
        return None

    slaves = ring()
    slaves["c"] = MockSlave("c", outputs={}, on_step=interrupt_at_half)
    with pytest.raises(RunInterrupted) as caught:
        run_mocks(slaves, tmp_path, stop_s=1.0, step_s=0.1)
    assert caught.value.summary.sim_end_s == pytest.approx(0.4)
    assert "interrupted at simulated time 0.4 s" in str(caught.value)
    events = [values for topic, _, values in read_log_messages(tmp_path / "mock.mcap") if topic == "/events"]
    assert events[-1]["message"] == "interrupted by the user at t = 0.4 s"


def test_the_time_grid_is_integer_nanoseconds():
    """1e5 steps of 0.1 s end at exactly 1e4 s (accumulating 0.1 in floats would not)."""
    slaves = {"a": linear("a", 0.0, 0.0)}
    summary = run_mocks(slaves, connections=(), stop_s=10_000.0, step_s=0.1)
    assert summary.steps == 100_000 and summary.outputs["a.t_end_s"] == 10_000.0
    assert sum([0.1] * 100_000) != 10_000.0  # the drift the integer grid avoids exists


def nan_after(t_nan_s: float) -> MockSlave:
    """An output that is 1.0, then NaN from ``t_nan_s`` on; a second output that stays finite."""
    return MockSlave("src", outputs={"y": lambda t, v: math.nan if t >= t_nan_s - 1e-9 else 1.0,
                                     "ok": lambda t, v: 2.0})


def consumer() -> MockSlave:
    return MockSlave("dst", inputs={"u": 0.0}, outputs={"y": lambda t, v: v["u"]})


NAN_LINK = (Connection(SignalRef("src", "y"), SignalRef("dst", "u")),)


def test_a_nan_output_is_warned_once_with_fmu_variable_and_time(tmp_path):
    slaves = {"src": nan_after(0.3), "dst": consumer()}
    summary = run_mocks(slaves, tmp_path, connections=NAN_LINK, stop_s=1.0, step_s=0.1)
    assert summary.status == Status.COMPLETED  # warn: the run goes on
    # the source at the step it turned NaN, the consumer (recorded, so checked) one Jacobi step later; once each
    assert summary.warnings == ["FMU 'src' output y = nan at t = 0.3 s (first non-finite value of this output)",
                                "FMU 'dst' output y = nan at t = 0.4 s (first non-finite value of this output)"]
    events = [values for topic, _, values in read_log_messages(tmp_path / "mock.mcap") if topic == "/events"]
    warnings = [e for e in events if e["level"] == 3]
    assert [(e["name"], e["message"]) for e in warnings] == [("src", summary.warnings[0]),
                                                            ("dst", summary.warnings[1])]


def test_on_nonfinite_stop_fails_the_run_at_the_first_nan_with_a_finished_log(tmp_path):
    slaves = {"src": nan_after(0.3), "dst": consumer()}
    scenario = scenario_of(slaves, NAN_LINK, stop_s=1.0, step_s=0.1)
    scenario = replace(scenario, simulation=replace(scenario.simulation, on_nonfinite="stop"))
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "stop.mcap", make_slave=lambda i: slaves[i.name])
    error = caught.value.error
    assert isinstance(error, NonFiniteOutput) and (error.fmu, error.variable) == ("src", "y")
    assert error.call == "fmi2GetReal"  # the slave's get call of the port (a mock names FMI 2.0's)
    assert error.time_s == pytest.approx(0.3) and caught.value.summary.sim_end_s == pytest.approx(0.3)
    messages = read_log_messages(tmp_path / "stop.mcap")
    assert [round(v["sim_time_s"], 9) for topic, _, v in messages if topic == "/src"][-1] == 0.3  # the NaN step
    assert "output y = nan" in [v for topic, _, v in messages if topic == "/events"][-1]["message"]


def test_on_nonfinite_ignore_says_nothing():
    slaves = {"src": nan_after(0.3), "dst": consumer()}
    scenario = scenario_of(slaves, NAN_LINK, stop_s=1.0, step_s=0.1)
    scenario = replace(scenario, simulation=replace(scenario.simulation, on_nonfinite="ignore"))
    summary = run_scenario(scenario, record=False, make_slave=lambda i: slaves[i.name])
    assert summary.warnings == [] and math.isnan(summary.outputs["dst.y"])


def test_finite_outputs_whose_sum_overflows_are_not_warned(tmp_path):
    """The per-port test sums the values (1e308 + 1e308 = inf); the values themselves are all finite. (Recorded
    at every step, so checked; the same port with an inf in it is warned.)"""
    slaves = {"big": MockSlave("big", outputs={"p": lambda t, v: 1e308, "q": lambda t, v: 1e308})}
    summary = run_mocks(slaves, tmp_path, connections=(), stop_s=0.3, step_s=0.1)
    assert summary.status == Status.COMPLETED and summary.warnings == []
    slaves = {"big": MockSlave("big", outputs={"p": lambda t, v: 1e308, "q": lambda t, v: math.inf})}
    assert run_mocks(slaves, tmp_path, connections=(), stop_s=0.3, step_s=0.1).warnings == [
        "FMU 'big' output q = inf at t = 0 s (first non-finite value of this output)"]


def test_stop_when_without_stop_ends_at_the_last_log_time_mcap_can_hold(tmp_path):
    """No stop and a flag that never rises: the run ends at the last step of the grid whose log time fits an
    unsigned 64-bit count of nanoseconds (2554-07-21T23:34:33.709551615Z), completed, with a message saying
    so; the log is finished and holds every step up to there."""
    from datetime import UTC, datetime

    from helpers import read_log_messages as read

    from orchestrator.replay.reader import open_log

    slaves = ring()
    slaves["flag"] = MockSlave("flag", outputs={"up": lambda t, v: False}, output_types={"up": "Boolean"})
    scenario = scenario_of(slaves, stop_s=None, step_s=0.5, stop_when=SignalRef("flag", "up"))
    sim = replace(scenario.simulation, epoch=datetime(2554, 7, 21, 23, 34, 30, tzinfo=UTC))  # 3.7 s before
    assert sim.end_ns == 3_500_000_000 and sim.epoch_ns + sim.end_ns + sim.step_ns >= 2**64
    log = tmp_path / "limit.mcap"
    summary = run_scenario(replace(scenario, simulation=sim), log_path=log, make_slave=lambda i: slaves[i.name])
    assert summary.status == Status.COMPLETED and summary.steps == 7 and summary.sim_end_s == 3.5
    assert summary.message == ("flag.up did not become true before t = 3.5 s, the last step whose log time "
                               "(2554-07-21T23:34:33.500000000Z) an MCAP log can hold (unsigned 64-bit nanoseconds "
                               "from 1970): the run ends there")
    with open_log(log) as opened:
        assert opened.status == "finished" and opened.end_ns == sim.epoch_ns + 3_500_000_000 < 2**64
    assert max(t for _, t, _ in read(log)) == sim.epoch_ns + 3_500_000_000


def test_a_non_finite_output_names_the_get_call_of_its_fmi_version(tmp_path):
    """An FMI 3.0 FMU's Float64 output is read by fmi3GetFloat64 (the slave's version table names it)."""
    from orchestrator.slaves.fmi import FMI3

    slaves = {"src": nan_after(0.3), "dst": consumer()}
    slaves["src"].fmi = FMI3
    for port in slaves["src"].port(["y"]).values():
        assert slaves["src"].port_call_name(port, False) == "fmi3GetReal"  # a mock's port is of kind Real
    slaves["src"].port_call_name = lambda port, writing: FMI3.port_call("Float64", writing)
    scenario = scenario_of(slaves, NAN_LINK, stop_s=1.0, step_s=0.1)
    scenario = replace(scenario, simulation=replace(scenario.simulation, on_nonfinite="stop"))
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, record=False, make_slave=lambda i: slaves[i.name])
    assert caught.value.error.call == "fmi3GetFloat64"
    assert "failed in" not in str(caught.value.error)  # its headline names the output and its value
