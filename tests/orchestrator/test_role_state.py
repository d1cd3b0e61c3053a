"""Every role exports and imports its own state (libcosim's ``export_current_state``/``import_state``): what a
checkpoint keeps of the algorithm, the manipulators, the observers and the step controller, round-tripped into
fresh roles of the same scenario, and JSON as the checkpoint stores it."""

from __future__ import annotations

import json

from mock_systems import RING, ring

from orchestrator.algorithms import link_slaves, make_algorithm
from orchestrator.manipulators import ScheduledEvents, TriggeredEvents
from orchestrator.model import Event, SignalRef, TriggeredEvent
from orchestrator.observers import CheckpointWriter, NonFiniteCheck, Observer
from orchestrator.stepcontrol import AdaptiveStepper

NS = 1_000_000_000


def _linked():
    slaves = ring()
    for slave in slaves.values():
        slave.instantiate()
        slave.initialize({}, 0.0, None)
    links = link_slaves(slaves, RING)
    return slaves, links, make_algorithm("jacobi", links, list(slaves), RING, NS // 20)


def test_each_role_takes_back_what_it_exported():
    slaves, links, algorithm = _linked()
    algorithm.initialize()
    for k in range(3):
        algorithm.step(k, k * 0.05)
    events = [Event(k * NS, ((SignalRef("a", "u"), float(k)),)) for k in (1, 2, 3)]
    flag = (links["a"].outputs[0].values, 0)
    triggered = [TriggeredEvent(SignalRef("a", "y"), ((SignalRef("b", "u"), 1.0),)) for _ in range(3)]
    scheduled, when = ScheduledEvents(events, slaves), TriggeredEvents(triggered, [flag] * 3, slaves)
    scheduled.step_starting(0, NS)  # the first event applied
    when.waiting.pop(1)
    nonfinite = NonFiniteCheck(links, slaves, "warn", lambda *_: None)
    nonfinite.warned.add(("a", "y"))
    stepper = AdaptiveStepper(algorithm, slaves, links, NS // 20, None)
    stepper.h_ns, stepper.rejected = 12_345, 6
    roles = (algorithm, scheduled, when, nonfinite, stepper)
    state: dict = {}
    for role in roles:
        state.update(role.export_state())
    state = json.loads(json.dumps(state))  # as a checkpoint stores it
    assert state["pending_events"] == 2 and state["waiting_triggers"] == [0, 2] and state["warned"] == [["a", "y"]]

    fresh_slaves, fresh_links, fresh_algorithm = _linked()
    fresh = (fresh_algorithm, ScheduledEvents(events, fresh_slaves),
             TriggeredEvents(triggered, [(fresh_links["a"].outputs[0].values, 0)] * 3, fresh_slaves),
             NonFiniteCheck(fresh_links, fresh_slaves, "warn", lambda *_: None),
             AdaptiveStepper(fresh_algorithm, fresh_slaves, fresh_links, NS // 20, None))
    for role in fresh:
        role.import_state(state)
    assert [p.values[:] for p in fresh_algorithm.ports] == [p.values[:] for p in algorithm.ports]
    assert fresh[1].pending == events[1:] and fresh[1].next_time_ns() == 2 * NS
    assert [i for i, _, _ in fresh[2].waiting] == [0, 2]
    assert fresh[3].warned == {("a", "y")}
    assert (fresh[4].h_ns, fresh[4].rejected) == (12_345, 6)


def test_observers_hear_that_the_state_was_restored():
    writer = CheckpointWriter(None, lambda k, t: None, 0, NS)
    writer.state_restored(30, round(2.5 * NS))
    assert writer.next_ns == 3 * NS  # the next checkpoint on the run's grid, after the restored time
    assert Observer().export_state() == {} and Observer().state_restored(0, 0) is None

