"""Adaptive communication steps (step doubling or bounded difference, with rollback) and events located by
bisection.

The coupled oscillator of tests/mock_systems.py has the closed form x1 = cos t, x2 = −sin t; its discrete
answers are first order in the step, so with the error per unit step held to the tolerance the global error is
proportional to the tolerance (orchestrator/stepcontrol.py). The FMU tests use the linear test FMU (built with
state support), whose step is the same arithmetic as the mock's, so both give the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from helpers import read_log_messages, run_cli
from mock_systems import RING, ring, scenario_of

from orchestrator.algorithms import link_slaves, make_algorithm
from orchestrator.errors import ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.model import Connection, SignalRef, StepControl
from orchestrator.outcome import Status
from orchestrator.scenario import load_scenario
from orchestrator.slaves import MockSlave

NS = 1_000_000_000


def controlled(slaves, tolerance: float, *, algorithm="jacobi", stop_s=2.0, step_s=0.01, event_tolerance_ns=None,
               stop_when=None, log_rejected=False):
    scenario = scenario_of(slaves, RING if "b" in slaves else (), step_s=step_s, stop_s=stop_s, algorithm=algorithm,
                           stop_when=stop_when)
    control = None if tolerance is None else StepControl(tolerance, tolerance, 10_000, NS, log_rejected)
    return replace(scenario, simulation=replace(scenario.simulation, step_control=control,
                                                event_tolerance_ns=event_tolerance_ns))


def run(scenario, slaves, log=None):
    return run_scenario(scenario, log_path=log, record=log is not None, make_slave=lambda i: slaves[i.name])


@pytest.mark.slow  # four tolerances down to 1e-7: thousands of steps and rollbacks (4-9 s)
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_the_global_error_is_proportional_to_the_tolerance_over_three_decades(algorithm):
    errors, steps = [], []
    for tolerance in (1e-4, 1e-5, 1e-6, 1e-7):
        slaves = ring()
        summary = run(controlled(slaves, tolerance, algorithm=algorithm), slaves)
        assert summary.status == Status.COMPLETED and summary.sim_end_s == 2.0  # the last step lands on stop
        errors.append(abs(summary.outputs["a.y"] - math.cos(2.0)))
        steps.append(summary.steps)
    slopes = [math.log10(errors[i] / errors[i + 1]) for i in range(3)]
    assert all(0.8 < slope < 1.2 for slope in slopes), (errors, slopes)
    assert errors[-1] < 1e-7 * 500  # and the constant is moderate
    assert steps == sorted(steps) and steps[-1] > 50 * steps[0]  # smaller tolerance, smaller steps


def test_rejected_steps_leave_no_trace(tmp_path):
    """The accepted steps, read from the log and replayed on a fixed schedule (each as its two halves, from
    the start, no rollback), give the run's values to the bit."""
    slaves = ring()
    start_h = 0.5  # far too large: the first steps are rejected
    scenario = controlled(slaves, 1e-5, step_s=start_h, stop_s=1.0)
    scenario = replace(scenario, simulation=replace(scenario.simulation, step_control=StepControl(
        1e-5, 1e-5, 10_000, NS)))
    summary = run(scenario, slaves, tmp_path / "adaptive.mcap")
    assert summary.steps_rejected > 0
    epoch_ns = scenario.simulation.epoch_ns
    times = [log_time - epoch_ns for topic, log_time, _ in read_log_messages(tmp_path / "adaptive.mcap")
             if topic == "/a"]
    assert times[0] == 0 and times[-1] == NS and len(times) == summary.steps + 1
    fresh = ring()
    for slave in fresh.values():
        slave.instantiate()
        slave.initialize({}, 0.0, None)
    links = link_slaves(fresh, RING)
    master = make_algorithm("jacobi", links, list(fresh), RING, round(start_h * NS))
    master.initialize()
    for t0, t1 in zip(times, times[1:], strict=False):
        half = (t1 - t0) // 2
        master.step_by(t0 / NS, half / NS)
        master.step_by((t0 + half) / NS, (t1 - t0 - half) / NS)
    replayed = {f"{n}.{k}": v for n, s in fresh.items() for k, v in s.get_values(["y", "steps"]).items()}
    assert replayed == {key: summary.outputs[key] for key in replayed}


def test_rejected_steps_can_be_logged_as_debug_events(tmp_path):
    slaves = ring()
    scenario = controlled(slaves, 1e-5, step_s=0.5, stop_s=1.0, log_rejected=True)
    summary = run(scenario, slaves, tmp_path / "debug.mcap")
    debug = [v for topic, _, v in read_log_messages(tmp_path / "debug.mcap") if topic == "/events" and v["level"] == 1]
    assert len(debug) == summary.steps_rejected > 0
    assert "step of 0.5 s from t = 0 s rejected" in debug[0]["message"]


def flag_at(t_event_s: float) -> MockSlave:
    return MockSlave("flag", outputs={"up": lambda t, v: t >= t_event_s}, output_types={"up": "Boolean"})


@pytest.mark.parametrize("tolerance", [None, 1e-4])
def test_bisection_finds_a_known_crossing_to_the_event_tolerance(tolerance):
    """The flag rises at t = 0.123456789 s; steps of 0.1 s; located to 1 µs (with fixed steps, or adaptive)."""
    crossing_ns = 123_456_789
    slaves = {**ring(), "flag": flag_at(crossing_ns / NS)}
    scenario = controlled(slaves, tolerance, step_s=0.1, stop_s=None, event_tolerance_ns=1_000,
                          stop_when=SignalRef("flag", "up"))
    summary = run(scenario, slaves)
    assert summary.status == Status.STOPPED
    end_ns = round(summary.sim_end_s * NS)
    assert crossing_ns <= end_ns <= crossing_ns + 1_000, end_ns
    assert summary.message == f"flag.up became true at t = {end_ns / NS:.10g} s"


def test_without_rollback_the_stop_is_at_the_end_of_the_step():
    slaves = {**ring(), "flag": flag_at(0.123456789)}
    summary = run(controlled(slaves, None, step_s=0.1, stop_s=None, stop_when=SignalRef("flag", "up")), slaves)
    assert summary.sim_end_s == pytest.approx(0.2)


# ----------------------------------------------------------------------------------------------- with FMUs

STEP_CONTROL = """
[simulation.step_control]
tolerance = 1e-5
min_step = 1e-5
max_step = 1.0
"""


def with_step_control(path, text=STEP_CONTROL):
    document = path.read_text().replace("[fmus.a]", text + "\n[fmus.a]", 1)
    path.write_text(document)
    return path


@pytest.mark.parametrize("isolation", ["process", "none"])
def test_fmus_with_step_control_match_the_mock_system_to_the_bit(oscillator, isolation):
    """The linear test FMU steps x + h·b·u as the mock does: the same accepted steps and values, whether the
    FMUs (and their saved states) live in worker processes or in this one."""
    scenario = load_scenario(with_step_control(oscillator(stop=2.0, step=0.01)), {"simulation.isolation": isolation})
    summary = run_scenario(scenario, record=False)
    slaves = ring()
    mocked = run(controlled(slaves, 1e-5, step_s=0.01, stop_s=2.0), slaves)
    assert (summary.steps, summary.steps_rejected) == (mocked.steps, mocked.steps_rejected)
    assert summary.outputs["a.y"] == mocked.outputs["a.y"] and summary.outputs["b.y"] == mocked.outputs["b.y"]


def test_step_control_refuses_fmus_without_state_and_step_multiples(oscillator, native_fmu):
    path = with_step_control(oscillator(stop=2.0, step=0.01, multiple_b=2, fmu_a=native_fmu))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    problems = {(p.key, p.message.split(":")[0]) for p in caught.value.problems}
    keys = {key for key, _ in problems}
    assert "fmus.a.fmu" in keys and "fmus.b.step_multiple" in keys
    assert any("cannot save its state" in p.message for p in caught.value.problems)


@pytest.mark.parametrize(("text", "key"), [
    ("[simulation.step_control]\ntolerance = 2.0\n", "simulation.step_control.tolerance"),
    ("[simulation.step_control]\ntolerance = 1e-4\nmin_step = 0.1\n", "simulation.step_control"),
    ("[simulation.step_control]\ntolerance = 1e-4\nbogus = 1\n", "simulation.step_control.bogus"),
    ("[simulation.step_control]\ntolerance = 1e-4\nerror_test = \"richardson\"\n",
     "simulation.step_control.error_test"),
    ("[simulation.step_control]\ntolerance = 1e-4\npeak_tolerance = 1e-3\n",  # needs bounded difference
     "simulation.step_control.peak_tolerance"),
    ("[simulation.step_control]\ntolerance = 1e-4\nerror_test = \"bounded-difference\"\npeak_tolerance = 2\n",
     "simulation.step_control.peak_tolerance"),
])
def test_bad_step_control_is_a_problem_with_its_key(oscillator, text, key):
    with pytest.raises(ScenarioError) as caught:
        load_scenario(with_step_control(oscillator(stop=2.0, step=0.01), text))
    assert key in [p.key for p in caught.value.problems]


# ----------------------------------------------------------------------------------------------- 'when' events


def triggered_run(tmp_path, event_tolerance_ns):
    from orchestrator.model import TriggeredEvent

    slaves = {**ring(), "flag": flag_at(0.123456789),
              "c": MockSlave("c", inputs={"u": 0.0}, outputs={"y": lambda t, v: v["u"]})}
    scenario = controlled(slaves, None, step_s=0.1, stop_s=0.5, event_tolerance_ns=event_tolerance_ns)
    event = TriggeredEvent(SignalRef("flag", "up"), ((SignalRef("c", "u"), 5.0),))
    scenario = replace(scenario, triggered=(event,))
    summary = run(scenario, slaves, tmp_path / "when.mcap")
    lines = [(t - scenario.simulation.epoch_ns, v["message"]) for topic, t, v in
             read_log_messages(tmp_path / "when.mcap") if topic == "/events" and v["message"].startswith("event")]
    return summary, lines


def test_a_when_event_applies_before_the_step_after_its_flag_rose(tmp_path):
    summary, lines = triggered_run(tmp_path, None)
    assert lines == [(200_000_000, "event (when flag.up): c.u = 5.0")]  # the flag rose during [0.1, 0.2]
    assert summary.outputs["c.y"] == 5.0 and summary.sim_end_s == 0.5


def test_with_an_event_tolerance_a_when_event_is_located_by_bisection(tmp_path):
    summary, lines = triggered_run(tmp_path, 1_000)
    ((t_ns, message),) = lines
    assert 123_456_789 <= t_ns <= 123_456_789 + 1_000 and message == "event (when flag.up): c.u = 5.0"
    assert summary.outputs["c.y"] == 5.0 and summary.sim_end_s == 0.5  # the last step still ends on stop


WHEN_EVENTS = """
[[events]]
when = "a.y"
set = {{ "a.b_per_s" = 2.0 }}
[[events]]
at = 0.5
when = "{flag}"
set = {{ "a.b_per_s" = 2.0 }}
"""


def test_when_must_name_a_boolean_output_and_excludes_at(oscillator):
    path = oscillator(stop=1.0, step=0.1)
    path.write_text(path.read_text() + WHEN_EVENTS.format(flag="b.y"))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    problems = {p.key: p.message for p in caught.value.problems}
    assert problems["events[0].when"].startswith("'a.y' must be a Boolean output, it is a Real output")
    assert "needs 'at' (s) or 'when'" in problems["events[1]"]


def test_signals_add_downstream_outputs_to_the_error_test():
    """A one-way chain: s.y = sin t (a function of time alone) feeds k, which integrates it with the input held
    (k.y = ∫ u dt, exact per step). The connected output s.y is the same after one step or two half steps, so
    alone it never rejects a step; naming k.y puts the coupling error (k.y against 1 − cos t) under control."""
    def chain():
        def integrate(t_s, h_s, v):
            v["x"] += h_s * v["u"]

        return {"s": MockSlave("s", outputs={"y": lambda t, v: math.sin(t)}),
                "k": MockSlave("k", inputs={"u": 0.0}, state={"x": 0.0}, outputs={"y": lambda t, v: v["x"]},
                               on_step=integrate)}

    link = (Connection(SignalRef("s", "y"), SignalRef("k", "u")),)
    results = {}
    for signals in ((), ("k.y",)):
        slaves = chain()
        scenario = scenario_of(slaves, link, step_s=0.01, stop_s=3.0)
        control = StepControl(1e-5, 1e-5, 10_000, NS, signals=signals)
        scenario = replace(scenario, simulation=replace(scenario.simulation, step_control=control))
        summary = run(scenario, slaves)
        results[signals] = (summary.steps, abs(summary.outputs["k.y"] - (1 - math.cos(3.0))))
    (coarse_steps, coarse_error), (fine_steps, fine_error) = results[()], results[("k.y",)]
    assert coarse_steps < 10 and fine_steps > 10 * coarse_steps
    assert fine_error < coarse_error / 10


# ----------------------------------------------------------------------------------------------- bounded difference


def pulse_system(centre_s: float = 5.0):
    """s.y: a Gaussian pulse of 1e5 at t = ``centre_s`` (5 s), width 0.5 s (a function of time alone, like a heat
    flux of a trajectory that needs no input); k samples it at the communication points and keeps the largest
    sample."""
    def keep_peak(t_s, h_s, v):
        v["peak"] = max(v["peak"], v["u"])

    return {"s": MockSlave("s", outputs={"y": lambda t, v: 1e5 * math.exp(-(((t - centre_s) / 0.5) ** 2))}),
            "k": MockSlave("k", inputs={"u": 0.0}, state={"peak": 0.0}, outputs={"peak": lambda t, v: v["peak"]},
                           on_step=keep_peak)}


PULSE_LINK = (Connection(SignalRef("s", "y"), SignalRef("k", "u")),)


def pulse_run(error_test, tmp_path=None, *, tolerance=0.02, peak_tolerance=None, centre_s=5.0):
    slaves = pulse_system(centre_s)
    scenario = scenario_of(slaves, PULSE_LINK, step_s=0.1, stop_s=10.0)
    control = StepControl(tolerance, 1.0, 1_000_000, 2 * NS, signals=("s.y",), error_test=error_test,
                          peak_tolerance=peak_tolerance)
    scenario = replace(scenario, simulation=replace(scenario.simulation, step_control=control))
    return scenario, run(scenario, slaves, None if tmp_path is None else tmp_path / "pulse.mcap")


def test_bounded_difference_bounds_every_accepted_change_where_step_doubling_sees_nothing(tmp_path):
    """Step doubling: s.y is the same after one step or two (it depends on time only), so no step is rejected
    and the steps grow to max_step across the pulse. Bounded difference: every accepted step moves s.y by at
    most absolute_tolerance + tolerance·max(|y|) (read back from the log), and the pulse is resolved: its
    sampled peak within 1 % of the closed form's 1e5, in some 10² steps where step doubling takes 10. (It bounds
    changes, not the error of a sampled peak: near a flat top the steps grow again; docs/orchestrator.md.)"""
    _, doubled = pulse_run("step-doubling")
    assert doubled.steps_rejected == 0 and doubled.steps <= 10

    scenario, bounded = pulse_run("bounded-difference", tmp_path)
    assert bounded.steps_rejected > 0 and 50 < bounded.steps < 1000
    epoch_ns = scenario.simulation.epoch_ns
    samples = [(t - epoch_ns, value["y"]) for topic, t, value in read_log_messages(tmp_path / "pulse.mcap")
               if topic == "/s"]
    assert len(samples) == bounded.steps + 1 and samples[-1][0] == 10 * NS
    for (_, y0), (_, y1) in zip(samples, samples[1:], strict=False):
        assert abs(y1 - y0) <= 1.0 + 0.02 * max(abs(y0), abs(y1)), (y0, y1)
    assert 0.99e5 < bounded.outputs["k.peak"] <= 1e5


@pytest.mark.parametrize("peak_tolerance", [1e-4, 3e-5])
def test_peak_tolerance_bounds_the_sampled_peak_wherever_the_pulse_falls(peak_tolerance):
    """The Gaussian's maximum is 1e5 (closed form). With the change bound alone the sampled peak falls short by
    up to ~0.2 %, depending on where the steps fall against the pulse (its centre moved in 0.0137 s steps); with
    ``peak_tolerance`` every sampled peak is within it of 1e5 (the |ÿ|h²/8 bound of stepcontrol.py, to
    leading order: 1.5× its value allowed for the curvature estimate's lag), at a cost of ~1/√tolerance steps."""
    shortfalls, plain = [], []
    for k in range(6):
        centre = 5.0 + 0.0137 * k
        _, summary = pulse_run("bounded-difference", peak_tolerance=peak_tolerance, centre_s=centre)
        shortfalls.append(1.0 - summary.outputs["k.peak"] / 1e5)
        _, unbounded = pulse_run("bounded-difference", centre_s=centre)
        plain.append(1.0 - unbounded.outputs["k.peak"] / 1e5)
        assert summary.steps < 20 * unbounded.steps
    assert max(plain) > 10 * peak_tolerance  # the change bound alone does not bound the peak
    assert min(shortfalls) >= 0.0 and max(shortfalls) <= 1.5 * peak_tolerance, shortfalls


def test_bounded_difference_rejected_steps_leave_no_trace(tmp_path):
    """The accepted steps, replayed on a fixed schedule (one step each, no rollback), give the run's values."""
    scenario, summary = pulse_run("bounded-difference", tmp_path)
    epoch_ns = scenario.simulation.epoch_ns
    times = [t - epoch_ns for topic, t, _ in read_log_messages(tmp_path / "pulse.mcap") if topic == "/k"]
    fresh = pulse_system()
    for slave in fresh.values():
        slave.instantiate()
        slave.initialize({}, 0.0, None)
    master = make_algorithm("jacobi", link_slaves(fresh, PULSE_LINK), list(fresh), PULSE_LINK, NS // 10)
    master.initialize()
    for t0, t1 in zip(times, times[1:], strict=False):
        master.step_by(t0 / NS, (t1 - t0) / NS)
    assert fresh["k"].get_values(["peak"])["peak"] == summary.outputs["k.peak"]


def test_step_control_keys_can_be_set_from_the_command_line(oscillator):
    path = with_step_control(oscillator(stop=2.0, step=0.01))
    control = load_scenario(path, {"simulation.step_control.tolerance": 1e-3,
                                   "simulation.step_control.error_test": "bounded-difference"}).simulation.step_control
    assert (control.tolerance, control.error_test) == (1e-3, "bounded-difference")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, {"simulation.step.tolerance": 1e-3})
    assert [(p.file, p.key) for p in caught.value.problems] == [("(command line)", "--set simulation.step.tolerance")]


def test_bounded_difference_locates_a_known_crossing_after_steps_taken_since_the_last_save():
    """Bounded difference saves the states every SAVE_EVERY-th step only: going back to the start of a later
    step re-takes the steps since the save. The flag rises at t = 5.123456789 s, in the pulse, many steps after
    the first save; it is located to 1 µs, and the run's values are those of the same run saving at every step."""
    from orchestrator import execution

    crossing_ns = 5_123_456_789
    results = []
    for save_every in (execution.SAVE_EVERY, 1):
        slaves = {**pulse_system(), "flag": flag_at(crossing_ns / NS)}
        scenario = scenario_of(slaves, PULSE_LINK, step_s=0.1, stop_s=None, stop_when=SignalRef("flag", "up"))
        control = StepControl(0.02, 1.0, 1_000_000, 2 * NS, signals=("s.y",), error_test="bounded-difference")
        scenario = replace(scenario, simulation=replace(scenario.simulation, step_control=control,
                                                        event_tolerance_ns=1_000))
        original, execution.SAVE_EVERY = execution.SAVE_EVERY, save_every
        try:
            summary = run(scenario, slaves)
        finally:
            execution.SAVE_EVERY = original
        end_ns = round(summary.sim_end_s * NS)
        assert summary.status == Status.STOPPED and crossing_ns <= end_ns <= crossing_ns + 1_000, end_ns
        results.append((summary.steps, summary.steps_rejected, summary.sim_end_s, summary.outputs))
    assert results[0][0] > 2 * execution.SAVE_EVERY and results[0] == results[1]


def test_validate_says_how_steps_are_controlled(oscillator):
    path = with_step_control(oscillator(stop=2.0, step=0.01))
    done = run_cli("validate", path, "--set", "simulation.step_control.error_test=bounded-difference",
                   "--set", "simulation.event_tolerance=0.001")
    assert done.returncode == 0, done.stderr
    assert ("  step control: bounded-difference on the connected outputs (tolerance 1e-05, absolute 1e-05), "
            "steps 1e-05–1 s\n  events and stop_when located by bisection to 0.001 s\n") in done.stdout
