"""The execution: owns simulated time and the lifecycle of one run (libcosim's *execution*).

Time is an integer count of nanoseconds on the grid t_k = t0 + k·dt (never accumulated). A run is::

    set up:   open the log, instantiate and initialize every slave, link them (the algorithm), observers
    loop:     manipulators (scheduled events due at t_k) → algorithm.step(k) → observers (record, progress, …)
    until     t_k = stop, or an observer asks to stop (stop_when), or an FMU ends the run (Discard + Terminated)
    end:      observers see the outcome; every slave is terminated and freed; the log is finished

Whatever ends the run — normal end, an FMU error, Ctrl-C, a bug — the slaves are shut down and the MCAP log is
finished (an ``ExitStack``), so the log is always complete and readable.
"""

from __future__ import annotations

import contextlib
import os
import platform
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from functools import cache
from importlib import metadata
from pathlib import Path

from . import provenance
from .algorithms import Algorithm, link_slaves, make_algorithm
from .build import REPO_ROOT
from .checkpoint import Checkpoint, scenario_digest
from .errors import CheckpointError, FmuError, LogWriteError, RunFailed, RunInterrupted
from .hosting import scenario_hosting
from .logformat import format_utc
from .manipulators import Manipulator, ScheduledEvents, TriggeredEvents
from .model import NS_PER_S, FmuInstance, Scenario, error_signals
from .observers import (
    CheckpointWriter,
    NonFiniteCheck,
    Observer,
    ProgressBar,
    RecordingObserver,
    StopCondition,
    SummaryObserver,
    held_output,
    published_outputs,
)
from .outcome import RunOutcome, RunSummary, Status
from .recorder import McapRecorder
from .slaves import Slave, make_slave
from .stepcontrol import SAVE_EVERY, AdaptiveStepper

SlaveFactory = Callable[[FmuInstance], Slave]


def default_log_path(scenario: Scenario, output_dir: Path | None) -> Path:
    """``<output_dir or ./logs>/<name>-<UTC stamp>[-n].mcap``, reserved (created empty, exclusively) so that two
    runs started in the same second never write the same file."""
    folder = Path(output_dir) if output_dir is not None else Path.cwd() / "logs"
    folder.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    n = 1
    while True:
        path = folder / f"{scenario.simulation.name}-{stamp}{'' if n == 1 else f'-{n}'}.mcap"
        try:
            path.open("xb").close()
            return path
        except FileExistsError:
            n += 1


def git_revision() -> str:
    """The repository's ``git rev-parse HEAD``, or "unknown" outside a checkout."""
    try:
        done = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5)
        return done.stdout.strip() if done.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@cache
def software_versions() -> dict[str, str]:
    """What this process runs: the versions of spacecosim, fmpy, pythonfmu and Python, the git revision and the
    host, for every run's log (docs/logs.md). Found once per process, when its code is loaded (a sweep's fork
    server finds them for all its cases, orchestrator/sweep/warmup.py: a case does not start git)."""
    return {
        "package_version": metadata.version("spacecosim"),
        "fmpy_version": metadata.version("fmpy"),
        "pythonfmu_version": metadata.version("pythonfmu"),
        "python_version": platform.python_version(),
        "git_revision": git_revision(),
        "host": platform.node(),
    }


class _StopRequests:
    """Ctrl-C and SIGTERM during a run set a flag that the loop reads after each step.

    A KeyboardInterrupt raised at an arbitrary point would land inside an FMU's Python code (pythonfmu FMUs
    run in this interpreter) and turn into an FMI Fatal error; a flag ends the run between steps instead.
    A second Ctrl-C raises KeyboardInterrupt at once. Outside the main thread (e.g. a Dask worker thread)
    signals cannot be caught and nothing is installed.
    """

    def __init__(self):
        self.requested = False
        self.failure: LogWriteError | None = None  # the log's write error that stops the run (``fail``)
        self._previous: dict[int, object] = {}

    def fail(self, error: LogWriteError) -> None:
        """The log cannot be written any more: stop the run after this step, as a failure."""
        self.failure = self.failure or error
        self.requested = True

    def stop(self) -> BaseException:
        """What ends the run once a stop was requested: the log's write error, or the user's interrupt."""
        return self.failure if self.failure is not None else KeyboardInterrupt()

    def _handle(self, signum, frame):  # noqa: ARG002 (signal handler signature)
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> _StopRequests:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def _write_run_metadata(recorder: McapRecorder, scenario: Scenario) -> None:
    """The run's metadata records and attachments (layout: orchestrator/logformat.py), with the versions of
    this process and the provenance of its numerics (orchestrator/provenance.py)."""
    recorder.write_run_metadata(scenario, {
        **software_versions(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
    })
    record = provenance.gather()
    recorder.add_metadata(record.record_name, record.to_metadata())


def run_scenario(scenario: Scenario, output_dir: Path | None = None, *, log_path: Path | None = None,
                 record: bool = True, progress: bool = False, make_slave: SlaveFactory | None = None,
                 checkpoint_every_ns: int | None = None, resume: Checkpoint | None = None,
                 overwrite: bool = False) -> RunSummary:
    """Run a validated scenario to its end; return its summary.

    ``make_slave(instance)`` creates each FMU instance's slave (default: ``slaves.make_slave``, in a worker
    process or in this one as the scenario says). With
    ``checkpoint_every_ns`` the log gets a checkpoint that often; ``resume`` continues from one
    (orchestrator/checkpoint.py). ``log_path`` must not exist unless ``overwrite`` (orchestrator/logfile.py),
    and is never the log ``resume`` was read from. Raises ``RunFailed`` when an FMU fails or the log cannot be
    written (``LogWriteError``: the run stops at once) and ``RunInterrupted`` on Ctrl-C/SIGTERM, both with the
    ``summary``; the MCAP log is finished in every case but the one where it cannot be written (it then ends
    at its last complete chunk).
    """
    if log_path is not None:
        path = Path(log_path)
        if resume is not None and resume.source is not None and _same_file(path, resume.source):
            raise CheckpointError(f"{path} is the log the run resumes from: a resumed run writes a new log and "
                                  "keeps the old one (give another log)")
    else:
        path = default_log_path(scenario, output_dir) if record else None
        overwrite = True  # reserved for this run (created empty)
    run = Execution(scenario, path, checkpoint_every_ns, resume, overwrite)
    with _StopRequests() as stop_requests, contextlib.ExitStack() as resources:
        try:
            run.set_up(resources, make_slave, progress, lambda: stop_requests.requested, stop_requests.fail)
            run.end(*run.loop(stop_requests))
            run.finish_log()
        except FmuError as error:
            run.end_badly(Status.FAILED, str(error), "error", error.fmu)
            raise RunFailed(run.summary, error) from error
        except LogWriteError as error:
            raise run.log_failed(error) from None
        except KeyboardInterrupt:
            if stop_requests.failure is not None:  # the log failed while an FMU's call was being waited for
                raise run.log_failed(stop_requests.failure) from None
            run.end_badly(Status.INTERRUPTED, f"interrupted by the user at t = {run.t_ns / NS_PER_S:g} s", "warning")
            raise RunInterrupted(run.summary) from None
        except BaseException as exc:
            run.end_badly(Status.FAILED, f"{type(exc).__name__}: {exc}", "fatal")
            raise
    return run.summary


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except (OSError, ValueError, RuntimeError):
        return False


class Execution:
    """The state of one run: its slaves, algorithm, observers and manipulators, and where time is (k, t_k)."""

    def __init__(self, scenario: Scenario, log_path: Path | None, checkpoint_every_ns: int | None = None,
                 resume: Checkpoint | None = None, overwrite: bool = False):
        sim = scenario.simulation
        self.scenario = scenario
        self.log_path = log_path
        self.overwrite = overwrite
        self.checkpoint_every_ns = checkpoint_every_ns
        self.resume = resume
        self.k, self.t_ns = 0, sim.start_ns
        self.wall_start = time.perf_counter()
        self.summary = RunSummary(sim.name, str(scenario.file), Status.FAILED, "", 0, sim.start_ns / NS_PER_S,
                                  sim.start_ns / NS_PER_S, 0.0, str(log_path) if log_path else None,
                                  fmus={n: {"guid": i.model.guid, "path": str(i.model.path),
                                            "model_name": i.model.model_name} for n, i in scenario.fmus.items()})
        self.slaves: dict[str, Slave] = {}
        self.algorithm: Algorithm | None = None
        self.observers: list[Observer] = []
        self.manipulators: list[Manipulator] = []
        self.recorder: McapRecorder | None = None
        self.stop_condition: StopCondition | None = None
        self.stepper: AdaptiveStepper | None = None  # with step control or exact events
        self._told = 0  # how many observers have seen the end of the run

    def set_up(self, resources: contextlib.ExitStack, slave_factory: SlaveFactory | None, progress: bool,
               should_stop: Callable[[], bool] = lambda: False,
               on_log_failure: Callable[[LogWriteError], None] | None = None) -> None:
        """Open the log, start the slaves, link them, create observers and manipulators; record t0.
        ``on_log_failure(error)`` is told of the first error writing the log (the run then stops)."""
        scenario, sim = self.scenario, self.scenario.simulation
        recorder = None
        if self.log_path is not None:
            recorder = self.recorder = resources.enter_context(McapRecorder(
                self.log_path, sim.epoch_ns, compression=scenario.record.compression,
                chunk_size_bytes=scenario.record.chunk_size_bytes, overwrite=self.overwrite,
                on_failure=on_log_failure))
            _write_run_metadata(recorder, scenario)
            recorder.log(self.t_ns, f"run of {sim.name} started ({sim.algorithm}, step {sim.step_s:g} s)")
        # the summary first: it reads the last outputs, and if that fails the log must say so, not "completed"
        self.observers += [SummaryObserver(self.summary, self.slaves), ProgressBar(scenario, progress)]
        resources.callback(_shutdown, self.slaves)
        self._start_slaves(slave_factory, should_stop)
        stop_s = None if sim.stop_ns is None else sim.stop_ns / NS_PER_S
        for name, instance in scenario.fmus.items():
            self.slaves[name].initialize(instance.parameters, sim.start_ns / NS_PER_S, stop_s)
        links = link_slaves(self.slaves, scenario.connections, published_outputs(scenario, recorder is not None))
        self.algorithm = make_algorithm(sim.algorithm, links, list(self.slaves), scenario.connections, sim.step_ns)
        self.algorithm.initialize()
        if sim.rollback:
            log = (lambda t_ns, text: recorder.log(t_ns, text, level="debug")) if recorder is not None else None
            self.stepper = AdaptiveStepper(self.algorithm, self.slaves, links, sim.step_ns, sim.step_control,
                                           log if sim.step_control and sim.step_control.log_rejected else None,
                                           [held_output(links, signal) for signal in error_signals(scenario)],
                                           save_every=1 if scenario.events or scenario.triggered else SAVE_EVERY)
            resources.callback(self.stepper.close)
        if sim.stop_when is not None:
            self.stop_condition = StopCondition(sim.stop_when, links)
            self.observers.append(self.stop_condition)
        if recorder is not None:
            self.observers.append(RecordingObserver(recorder, self.slaves, scenario, links))
        if sim.on_nonfinite != "ignore":  # last: a step with a NaN is in the log before a "stop" ends the run
            self.observers.append(NonFiniteCheck(links, self.slaves, sim.on_nonfinite, self.warn))
        if self.checkpoint_every_ns is not None or self.resume is not None:
            self._check_serializable()
        if self.checkpoint_every_ns is not None:
            if recorder is None:
                raise CheckpointError("checkpoints are written into the run's log: --checkpoint-every needs one")
            self.observers.append(CheckpointWriter(recorder, self.capture, sim.start_ns, self.checkpoint_every_ns))
        log = (lambda t_ns, text: recorder.log(t_ns, text, name="events")) if recorder is not None else None
        if scenario.events:
            self.manipulators.append(ScheduledEvents(scenario.events, self.slaves, log))
        if scenario.triggered:
            flags = [held_output(links, event.when) for event in scenario.triggered]
            self.manipulators.append(TriggeredEvents(scenario.triggered, flags, self.slaves, log))
        if self.resume is not None:  # every role exists: each takes its own state back
            try:
                self.restore(self.resume)
            except (FmuError, LookupError, TypeError, ValueError) as error:  # e.g. a state the FMU cannot read
                raise CheckpointError(f"the FMUs cannot take the checkpoint's state back: {error}") from error
        for observer in self.observers:
            observer.simulation_initialized(self.k, self.t_ns)
        self.summary.setup_time_s = time.perf_counter() - self.wall_start

    def _start_slaves(self, slave_factory: SlaveFactory | None, should_stop: Callable[[], bool]) -> None:
        """Create and instantiate every slave (``self.slaves`` in scenario order), hosted as
        ``orchestrator.hosting`` plans: the workers first, so that they are forked before an FMU is loaded into
        this process (a fork after that starts a fresh interpreter instead, orchestrator/slaves/supervision.py)."""
        fmus = self.scenario.fmus
        if slave_factory is not None:
            for name, instance in fmus.items():
                self.slaves[name] = slave_factory(instance)
                self.slaves[name].instantiate()
            return
        plan = scenario_hosting(self.scenario)
        self.slaves.update(dict.fromkeys(fmus))  # scenario order, whatever order they start in
        for name in sorted(fmus, key=lambda n: not plan[n].in_worker):
            self.summary.fmus[name]["hosting"] = plan[name].isolation
            self.slaves[name] = make_slave(fmus[name], self.scenario.simulation, should_stop, plan[name])
            self.slaves[name].instantiate()

    # ------------------------------------------------------------------ checkpoints
    def _check_serializable(self) -> None:
        unable = [name for name, slave in self.slaves.items() if not slave.can_serialize_state]
        if unable:
            raise CheckpointError(f"checkpoints need slaves that can serialize their state: {', '.join(unable)}")

    def _roles(self) -> list:
        """Every role that keeps state of its own between steps: the algorithm, the step controller, the
        manipulators and the observers (each exports and imports it: ``export_state``/``import_state``)."""
        return [role for role in (self.algorithm, self.stepper, *self.manipulators, *self.observers)
                if role is not None]

    def _role(self, kind: type):
        return next((role for role in (*self.manipulators, *self.observers) if isinstance(role, kind)), None)

    def capture(self, k: int, t_ns: int) -> Checkpoint:
        """The whole state of the run now (after step ``k``, at ``t_ns``): every slave's serialized state, what
        every role exports, and the run's warnings so far."""
        states = {}
        for name, slave in self.slaves.items():
            state = slave.save_state()
            try:
                states[name] = slave.serialize_state(state)
            finally:
                slave.release_state(state)
        roles: dict[str, object] = {}
        for role in self._roles():
            roles.update(role.export_state())
        return Checkpoint(scenario_digest(self.scenario), k, t_ns, states, warnings=list(self.summary.warnings),
                          **roles)

    def restore(self, checkpoint: Checkpoint) -> None:
        """Put the run where ``checkpoint`` was taken (the slaves are initialized, every role created), each
        role importing its own state; then tell the observers (``state_restored``)."""
        if checkpoint.scenario_digest != scenario_digest(self.scenario):
            raise CheckpointError("the checkpoint is of another scenario (its file, overrides or FMUs differ)")
        for name, slave in self.slaves.items():
            state = slave.deserialize_state(checkpoint.slaves[name])
            slave.restore_state(state)
            slave.release_state(state)
        roles = checkpoint.role_states()
        for role in self._roles():
            role.import_state(roles)
        self.k, self.t_ns = checkpoint.k, checkpoint.t_ns
        self.summary.warnings = list(checkpoint.warnings)
        for observer in self.observers:
            observer.state_restored(self.k, self.t_ns)
        if self.recorder is not None:
            self.recorder.log(self.t_ns, f"resumed from a checkpoint at t = {self.t_ns / NS_PER_S:.10g} s "
                                         f"(step {self.k})")

    def warn(self, source: str, message: str, t_ns: int) -> None:
        """A warning of the run: in the summary, and as an /events line when there is a log."""
        self.summary.warnings.append(message)
        if self.recorder is not None:
            self.recorder.log(t_ns, message, level="warning", name=source)

    def loop(self, stop_requests: _StopRequests) -> tuple[Status, str]:
        """Step until the stop time, a stop request of an observer, an FMU ending the run, or Ctrl-C."""
        sim = self.scenario.simulation
        if self.stepper is not None:
            advance = self._rollback_advance()
        else:
            step, start_ns, step_ns = self.algorithm.step, sim.start_ns, sim.step_ns

            def advance(k: int, t_ns: int) -> tuple[bool, int]:
                return step(k, t_ns / NS_PER_S), start_ns + (k + 1) * step_ns

        end_ns = sim.end_ns  # stop, or without one the last step whose log time MCAP can hold
        manipulators = tuple(m.step_starting for m in self.manipulators)
        observers = tuple(o.step_complete for o in self.observers if o.watches_steps)
        k, t_ns = self.k, self.t_ns
        try:
            while t_ns < end_ns:
                for manipulate in manipulators:
                    manipulate(k, t_ns)
                alive, t_ns = advance(k, t_ns)
                k += 1
                stop_message = None
                for observe in observers:
                    stop_message = observe(k, t_ns) or stop_message
                if not alive:
                    ended = ", ".join(name for name, slave in self.slaves.items() if slave.ended)
                    return Status.TERMINATED, f"ended by FMU {ended} at t = {t_ns / NS_PER_S:.10g} s"
                if stop_message:
                    return Status.STOPPED, stop_message
                if stop_requests.requested:
                    raise stop_requests.stop()
        finally:
            self.k, self.t_ns = k, t_ns
            if self.stepper is not None:
                self.summary.steps_rejected = self.stepper.rejected
        if sim.stop_ns is None:
            return Status.COMPLETED, (f"{sim.stop_when} did not become true before t = {t_ns / NS_PER_S:.10g} s, "
                                      f"the last step whose log time ({format_utc(sim.epoch_ns + t_ns)}) an MCAP "
                                      "log can hold (unsigned 64-bit nanoseconds from 1970): the run ends there")
        return Status.COMPLETED, f"reached stop time {t_ns / NS_PER_S:.10g} s"

    def _rollback_advance(self):
        """``advance(k, t_ns)`` for runs that save states: adaptive steps, never past the stop time or a
        manipulator's next action; the rise of the stop_when flag or of an event's ``when`` flag located by
        bisection to event_tolerance (orchestrator/stepcontrol.py)."""
        sim, stepper = self.scenario.simulation, self.stepper
        next_times = tuple(m.next_time_ns for m in self.manipulators)
        tolerance_ns = sim.event_tolerance_ns
        triggered = self._role(TriggeredEvents)

        def watched() -> list[tuple[object, int]]:
            flags = [] if triggered is None else triggered.armed()
            if self.stop_condition is not None:
                flags.append((self.stop_condition.values, self.stop_condition.index))
            return flags

        def advance(k: int, t_ns: int) -> tuple[bool, int]:  # noqa: ARG001 (the fixed loop's signature)
            limits = [n for n in (sim.end_ns, *(next_time() for next_time in next_times)) if n is not None]
            unset = [] if tolerance_ns is None else [f for f in watched() if not f[0][f[1]]]  # false at t
            alive, end_ns = stepper.advance(t_ns, min(limits) if limits else None)
            if alive and any(values[index] for values, index in unset):
                def risen() -> bool:
                    return any(values[index] for values, index in unset)

                alive, end_ns = stepper.locate(t_ns, end_ns, risen, tolerance_ns)
            return alive, end_ns

        return advance

    def end(self, status: Status, message: str, level: str = "info", source: str = "spacecosim") -> None:
        """Tell every observer how the run ended (the summary observer fills the summary)."""
        self.summary.wall_time_s = time.perf_counter() - self.wall_start
        outcome = RunOutcome(status, message, self.k, self.t_ns, level, source)
        for observer in self.observers:
            observer.simulation_ended(outcome)
            self._told += 1
        self._count_messages()

    def end_badly(self, status: Status, message: str, level: str, source: str = "spacecosim") -> None:
        """``end`` after an error: the observers that have not seen the end yet are told, as far as they still
        can be (their own errors are suppressed: the run's error is what the user must see)."""
        self.summary.wall_time_s = time.perf_counter() - self.wall_start
        outcome = RunOutcome(status, message, self.k, self.t_ns, level, source)
        self.summary.status, self.summary.message = status, message
        self.summary.steps, self.summary.sim_end_s = self.k, self.t_ns / NS_PER_S
        for observer in self.observers[self._told:]:
            with contextlib.suppress(Exception):
                observer.simulation_ended(outcome)
        self._count_messages()

    def finish_log(self) -> None:
        """Finish the log after a run's end (``LogWriteError`` when that cannot be written)."""
        if self.recorder is not None:
            self.recorder.close()

    def log_failed(self, error: LogWriteError) -> RunFailed:
        """End the run as failed because its log cannot be written; the ``RunFailed`` to raise."""
        where = f"at simulated time t = {self.t_ns / NS_PER_S:g} s"
        message = (f"{error} {where}; the run was stopped there. The log ends at its last complete chunk "
                   "(spacecosim replay reads it as cut short).")
        error.args = (message,)
        self.end_badly(Status.FAILED, message, "error")
        return RunFailed(self.summary, error)

    def _count_messages(self) -> None:
        if self.recorder is not None:
            self.summary.messages_recorded = self.recorder.messages


def _shutdown(slaves: dict[str, Slave]) -> None:
    """Terminate and free every slave; one failing does not keep the others from being freed."""
    for slave in slaves.values():
        if slave is None:  # set-up failed before this one was created
            continue
        with contextlib.suppress(Exception):  # the run's own error (if any) is what the user must see
            slave.shutdown()
