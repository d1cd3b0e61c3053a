"""Manipulators: what changes a run from outside the models (libcosim's ``manipulator.hpp``).

The execution calls each manipulator before every macro step, ``step_starting(k, t_ns)``; between steps it
may set inputs and tunable parameters of the slaves. The scenario's scheduled ``[[events]]`` are one, its
``when`` events another. Each exports and imports its own state (what a checkpoint keeps of it: libcosim's
``export_current_state``/``import_state``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypedDict

from .model import Event, TriggeredEvent, Value
from .slaves import Slave

EventLog = Callable[[int, str], None]  # (t_ns, text): an /events line


class Manipulator:
    """A manipulator that does nothing; subclasses override ``step_starting``."""

    def step_starting(self, k: int, t_ns: int) -> None:
        """Macro step ``k`` is about to start at ``t_ns`` [ns]."""

    def next_time_ns(self) -> int | None:
        """When this manipulator acts next [ns] (None: never): variable steps end there, never step over it."""
        return None

    def export_state(self) -> Mapping[str, Any]:
        """What a checkpoint keeps of this manipulator, as JSON values under names of its own (none here)."""
        return {}

    def import_state(self, state: Mapping[str, Any]) -> None:  # noqa: B027 (nothing to import by default)
        """Take back what ``export_state`` gave (``state`` holds every role's names: it picks its own)."""


class ScheduledState(TypedDict):
    """How many of the scheduled events are still to come (a checkpoint's ``pending_events``)."""

    pending_events: int


class TriggeredState(TypedDict):
    """The indices of the ``when`` events not applied yet (a checkpoint's ``waiting_triggers``)."""

    waiting_triggers: list[int]


class ScheduledEvents(Manipulator):
    """The scenario's ``[[events]]``: each applied before the first step that starts at or after its time."""

    def __init__(self, events: Sequence[Event], slaves: Mapping[str, Slave], log: EventLog | None = None):
        self.pending = sorted(events, key=lambda event: event.at_ns)
        self.next_ns = self.pending[0].at_ns if self.pending else None
        self.slaves = slaves
        self.log = log

    def step_starting(self, k: int, t_ns: int) -> None:
        while self.next_ns is not None and self.next_ns <= t_ns:
            self.apply(self.pending.pop(0), t_ns)
            self.next_ns = self.pending[0].at_ns if self.pending else None

    def next_time_ns(self) -> int | None:
        return self.next_ns

    def export_state(self) -> ScheduledState:
        return {"pending_events": len(self.pending)}

    def import_state(self, state: ScheduledState) -> None:
        """The events applied before the checkpoint are not applied again."""
        self.pending = self.pending[len(self.pending) - state["pending_events"]:]
        self.next_ns = self.pending[0].at_ns if self.pending else None

    def apply(self, event: Event, t_ns: int) -> None:
        _apply(event.changes, self.slaves)
        if self.log is not None:
            self.log(t_ns, "event: " + ", ".join(f"{ref} = {value!r}" for ref, value in event.changes))


def _apply(changes, slaves: Mapping[str, Slave]) -> None:
    by_fmu: dict[str, dict[str, Value]] = {}
    for ref, value in changes:
        by_fmu.setdefault(ref.fmu, {})[ref.variable] = value
    for fmu, values in by_fmu.items():
        slaves[fmu].set_values(values, "scheduled event")


class TriggeredEvents(Manipulator):
    """``[[events]]`` with ``when``: each applied once, before the first step that starts with its Boolean
    output true. ``flags`` holds, per event, the (values array, index) where the algorithm publishes it."""

    def __init__(self, events: Sequence[TriggeredEvent], flags: Sequence[tuple[object, int]],
                 slaves: Mapping[str, Slave], log: EventLog | None = None):
        self.waiting = [(i, event, flag) for i, (event, flag) in enumerate(zip(events, flags, strict=True))]
        self.slaves = slaves
        self.log = log

    def export_state(self) -> TriggeredState:
        return {"waiting_triggers": [i for i, _, _ in self.waiting]}

    def import_state(self, state: TriggeredState) -> None:
        waiting = set(state["waiting_triggers"])
        self.waiting = [entry for entry in self.waiting if entry[0] in waiting]

    def armed(self) -> list[tuple[object, int]]:
        """The flags of the events not applied yet."""
        return [flag for _, _, flag in self.waiting]

    def step_starting(self, k: int, t_ns: int) -> None:
        if not self.waiting:
            return
        for entry in [entry for entry in self.waiting if entry[2][0][entry[2][1]]]:
            event = entry[1]
            _apply(event.changes, self.slaves)
            self.waiting.remove(entry)
            if self.log is not None:
                self.log(t_ns, f"event (when {event.when}): " + ", ".join(f"{ref} = {value!r}"
                                                                       for ref, value in event.changes))

