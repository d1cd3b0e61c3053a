"""Observers: what watches a run without changing it (libcosim's ``observer.hpp``).

The execution calls every observer at these points::

    state_restored(k, t_ns)              a resumed run: the run's state was put back to step k at t_ns
    simulation_initialized(k, t_ns)      once, after the algorithm has published the outputs at t_k (k = 0,
                                         or where a resumed run starts)
    step_complete(k, t_ns)               after each macro step (k steps done, at t_k)
    simulation_ended(outcome)            once, however the run ended (``RunOutcome``)

An observer that keeps state a resumed run needs (the non-finite check: which outputs it has warned of) exports
and imports it itself, ``export_state``/``import_state`` (libcosim's ``export_current_state``/``import_state``).

``step_complete`` may return a message: a request to end the run as *stopped* with that message (the
``stop_when`` condition does so). It is called at every step, so implementations keep it to a test and array
reads: no lookups by name, no allocation. Observers of this module: the ``stop_when`` condition
(``StopCondition``), the progress bar, the run summary (``SummaryObserver``), the non-finite check, the
checkpoints (``CheckpointWriter``: attachments in the log) and the MCAP recording (``RecordingObserver``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypedDict

from .algorithms import SlaveLinks
from .errors import NonFiniteOutput
from .logformat import CHECKPOINT_MEDIA_TYPE, CHECKPOINT_PREFIX
from .model import NS_PER_S, Scenario, SignalRef, Value, Variable, error_signals, recorded_signals
from .outcome import RunOutcome, RunSummary
from .progress import Progress
from .recorder import McapRecorder, Tap
from .slaves import Port, Slave

PROGRESS_EVERY = 16  # steps between progress checks (each check is one clock read)


class Observer:
    """An observer that does nothing; subclasses override what they need."""

    def simulation_initialized(self, k: int, t_ns: int) -> None:
        """The slaves are initialized and their outputs at t0 = ``t_ns`` [ns] published."""

    def state_restored(self, k: int, t_ns: int) -> None:
        """The run's state was put back to where it was after step ``k``, at ``t_ns`` [ns] (a resumed run:
        before ``simulation_initialized`` there)."""

    def export_state(self) -> Mapping[str, Any]:
        """What a checkpoint keeps of this observer, as JSON values under names of its own (none here)."""
        return {}

    def import_state(self, state: Mapping[str, Any]) -> None:  # noqa: B027 (nothing to import by default)
        """Take back what ``export_state`` gave (``state`` holds every role's names: it picks its own)."""

    def step_complete(self, k: int, t_ns: int) -> str | None:
        """Macro step ``k`` has ended at ``t_ns`` [ns]; a message asks the execution to stop the run."""
        return None

    @property
    def watches_steps(self) -> bool:
        """The observer does something at ``step_complete`` (the execution calls only those at every step)."""
        return type(self).step_complete is not Observer.step_complete

    def simulation_ended(self, outcome: RunOutcome) -> None:
        """The run has ended (any way: also failed or interrupted); the slaves are not yet shut down."""


class StopCondition(Observer):
    """``stop_when``: stops the run after the first step at whose end the Boolean output is true."""

    def __init__(self, signal: SignalRef, links: Mapping[str, SlaveLinks]):
        self.signal = signal
        self.values, self.index = held_output(links, signal)

    def step_complete(self, k: int, t_ns: int) -> str | None:
        if self.values[self.index]:
            return f"{self.signal} became true at t = {t_ns / NS_PER_S:.10g} s"
        return None


class ProgressBar(Observer):
    """The terminal progress bar (tqdm) over simulated time; silent when stderr is not a terminal."""

    def __init__(self, scenario: Scenario, enabled: bool):
        sim = scenario.simulation
        self.meter = Progress(sim.name, sim.start_ns, sim.stop_ns, enabled=enabled)

    def step_complete(self, k: int, t_ns: int) -> None:
        if not k % PROGRESS_EVERY:
            self.meter.tick(t_ns)

    @property
    def watches_steps(self) -> bool:
        return self.meter.enabled  # no bar (not a terminal, or -q): nothing to do at a step

    def simulation_ended(self, outcome: RunOutcome) -> None:
        self.meter.close(outcome.time_ns)


class SummaryObserver(Observer):
    """Fills the run's ``RunSummary``: its end, and after a normal end the last value of every output."""

    def __init__(self, summary: RunSummary, slaves: Mapping[str, Slave]):
        self.summary = summary
        self.slaves = slaves

    def simulation_ended(self, outcome: RunOutcome) -> None:
        summary = self.summary
        summary.status, summary.message = outcome.status, outcome.message
        summary.steps, summary.sim_end_s = outcome.steps, outcome.time_ns / NS_PER_S
        if outcome.status.ok:
            summary.outputs = _last_outputs(self.slaves)


class NonFiniteState(TypedDict):
    """The outputs already warned of, [fmu, variable] sorted (a checkpoint's ``warned``)."""

    warned: list[list[str]]


class NonFiniteCheck(Observer):
    """``on_nonfinite``: the first NaN or infinite value of each output is a warning (``warn``: an ``/events``
    line and a line of the summary's ``warnings``) or ends the run as failed (``stop``: ``NonFiniteOutput``).

    Checked are the Real outputs the algorithm reads after every step (connected outputs, the ``stop_when``
    flag, and with ``[record] every = 1`` every recorded output), at t0 and after every step. One test per
    port and step: the sum of its values (over a memoryview, in C) is finite unless a value is NaN or infinite
    (or finite values overflow the sum, which the look at the values one by one that follows then clears):
    0.1 µs for a few values, 0.4 µs for 30.
    """

    def __init__(self, links: Mapping[str, SlaveLinks], slaves: Mapping[str, Slave], mode: str,
                 warn: Callable[[str, str, int], None]):
        self.mode = mode
        self.slaves = slaves
        self.warn = warn  # (fmu, message, t_ns)
        self.checks = [(memoryview(port.values).cast("B").cast(port.values._type_._type_), name, port)
                       for name, link in links.items() for port in link.outputs if port.kind == "Real" and port.count]
        self.warned: set[tuple[str, str]] = set()

    def simulation_initialized(self, k: int, t_ns: int) -> None:
        self.step_complete(k, t_ns)

    def export_state(self) -> NonFiniteState:
        return {"warned": sorted(list(pair) for pair in self.warned)}

    def import_state(self, state: NonFiniteState) -> None:
        self.warned = {tuple(pair) for pair in state["warned"]}

    def step_complete(self, k: int, t_ns: int, isfinite=math.isfinite, total=sum) -> None:  # (locals: faster)
        for values, name, port in self.checks:
            if not isfinite(total(values)):
                self._report(name, port, t_ns)

    def _report(self, fmu: str, port: Port, t_ns: int) -> None:
        for variable, value in zip(port.names, port.values, strict=True):
            if math.isfinite(value) or (fmu, variable) in self.warned:
                continue
            self.warned.add((fmu, variable))
            if self.mode == "stop":
                slave = self.slaves[fmu]
                raise NonFiniteOutput(fmu, variable, value, t_ns / NS_PER_S, list(slave.log),
                                      slave.port_call_name(port, False))
            self.warn(fmu, f"FMU '{fmu}' output {variable} = {value} at t = {t_ns / NS_PER_S:.10g} s "
                           "(first non-finite value of this output)", t_ns)


class CheckpointWriter(Observer):
    """``--checkpoint-every``: a checkpoint (orchestrator/checkpoint.py) in the log at the first step end at
    or after every multiple of ``every_ns`` of simulated time from the start."""

    def __init__(self, recorder: McapRecorder, capture: Callable[[int, int], Any], start_ns: int, every_ns: int):
        self.recorder = recorder
        self.capture = capture  # (k, t_ns) -> Checkpoint
        self.start_ns, self.every_ns = start_ns, every_ns
        self.next_ns = start_ns + every_ns

    def simulation_initialized(self, k: int, t_ns: int) -> None:
        self.next_ns = self.start_ns + ((t_ns - self.start_ns) // self.every_ns + 1) * self.every_ns

    def state_restored(self, k: int, t_ns: int) -> None:
        """A resumed run: the next checkpoint is the next one after ``t_ns`` on the same grid."""
        self.simulation_initialized(k, t_ns)

    def step_complete(self, k: int, t_ns: int) -> None:
        if t_ns >= self.next_ns:
            self.recorder.add_attachment(f"{CHECKPOINT_PREFIX}{t_ns}", self.capture(k, t_ns).to_bytes(),
                                         CHECKPOINT_MEDIA_TYPE)
            self.simulation_initialized(k, t_ns)


class RecordingObserver(Observer):
    """The MCAP recording: per FMU, taps on the values of its recorded signals, written every N steps.

    An FMU with step multiple m is recorded at its own communication points only (every m steps, and at the
    end of the run): in between its outputs do not change, and its inputs are only used at those points.

    At ``every = 1`` the algorithm is asked to read every recorded output after each step anyway
    (``published_outputs``), and the taps point into the algorithm's own output and input arrays: no value is
    read twice. Signals that no port holds (or every recorded signal when ``every > 1``) are read into the
    recorder's own ports at record steps only. The run's last ``/events`` line says how it ended.
    """

    def __init__(self, recorder: McapRecorder, slaves: Mapping[str, Slave], scenario: Scenario,
                 links: Mapping[str, SlaveLinks]):
        self.recorder = recorder
        self.entries: list[tuple[Callable[[int], None], int]] = []  # (write(t_ns), step multiple) per FMU
        shared = links if scenario.record.every == 1 else None
        for name, variables in recorded_signals(scenario).items():
            if variables:
                self.entries.append((self._writer(name, variables, slaves[name], scenario, shared),
                                     scenario.fmus[name].step_multiple))
        self.every = scenario.record.every
        # at every record step: the FMUs stepping at every communication step (no test per FMU and step)
        self.each_step = tuple(write for write, multiple in self.entries if multiple == 1)
        self.multi_rate = tuple((write, multiple) for write, multiple in self.entries if multiple > 1)

    def _writer(self, name: str, variables: list[Variable], slave: Slave, scenario: Scenario,
                links: Mapping[str, SlaveLinks] | None) -> Callable[[int], None]:
        held: dict[str, tuple[Port, int]] = {}
        if links is not None:
            for port in (*links[name].outputs, *links[name].inputs):
                for i, variable in enumerate(port.names):
                    held.setdefault(variable, (port, i))
        own = slave.port([v.name for v in variables if v.name not in held])
        for port in own.values():
            for i, variable in enumerate(port.names):
                held[variable] = (port, i)
        model = scenario.fmus[name].model
        self.recorder.add_fmu(name, variables, _taps_in_port_order(variables, held),
                              {"model_name": model.model_name, "guid": model.guid})
        write = self.recorder.writer(name)
        ports = tuple(own.values())
        return _reading_first(slave, ports, write) if ports else write

    def record(self, t_ns: int, k: int) -> None:
        """Record every FMU due at step ``k`` (``k`` a multiple of ``every``)."""
        for write in self.each_step:
            write(t_ns)
        for write, multiple in self.multi_rate:
            if not k % multiple:
                write(t_ns)

    def simulation_initialized(self, k: int, t_ns: int) -> None:
        self.record(t_ns, k)

    def step_complete(self, k: int, t_ns: int) -> None:
        if not k % self.every:
            self.record(t_ns, k)

    def simulation_ended(self, outcome: RunOutcome) -> None:
        if outcome.status.ok:  # the final state is always in the log; after an error the FMUs may not be read
            k = outcome.steps
            for write, multiple in self.entries:
                if k % self.every or k % multiple:  # not recorded at t_k by step_complete
                    write(outcome.time_ns)
        text = f"run {outcome.status}: {outcome.message}" if outcome.status.ok else outcome.message
        self.recorder.log(outcome.time_ns, text, level=outcome.level, name=outcome.source)


def _reading_first(slave: Slave, ports: Sequence[Port], write: Callable[[int], None]) -> Callable[[int], None]:
    def read_and_write(t_ns: int) -> None:
        for port in ports:
            slave.get(port)
        write(t_ns)

    return read_and_write


def _taps_in_port_order(variables: list[Variable], held: dict[str, tuple[Port, int]]) -> list[Tap]:
    """One tap per port holding recorded variables, its values in the port's own order (often the whole
    array, which the recorder copies in one go)."""
    by_port: dict[int, tuple[Port, list[int]]] = {}
    for variable in variables:
        port, index = held[variable.name]
        by_port.setdefault(id(port), (port, []))[1].append(index)
    taps = []
    for port, indices in by_port.values():
        indices.sort()
        taps.append(Tap(port.kind, [port.names[i] for i in indices], port.values, indices))
    return taps


def published_outputs(scenario: Scenario, recording: bool) -> dict[str, list[str]]:
    """Outputs the algorithm must read after every step besides the connected ones (stop_when; recording)."""
    extra: dict[str, list[str]] = {}
    sim = scenario.simulation
    for flag in (sim.stop_when, *(event.when for event in scenario.triggered), *error_signals(scenario)):
        if flag is not None:
            extra.setdefault(flag.fmu, []).append(flag.variable)
    if recording and scenario.record.every == 1:
        for name, variables in recorded_signals(scenario).items():
            extra.setdefault(name, []).extend(v.name for v in variables if v.causality == "output")
    return extra


def held_output(links: Mapping[str, SlaveLinks], signal: SignalRef) -> tuple[Any, int]:
    """The array and index in which the algorithm publishes an output after every step."""
    for port in links[signal.fmu].outputs:
        if signal.variable in port.names:
            return port.values, port.names.index(signal.variable)
    raise KeyError(str(signal))


def _last_outputs(slaves: Mapping[str, Slave]) -> dict[str, Value]:
    outputs: dict[str, Value] = {}
    for name, slave in slaves.items():
        names = [v.name for v in slave.variables.values() if v.causality == "output"]
        for variable, value in slave.get_values(names).items():
            outputs[f"{name}.{variable}"] = value
    return outputs
