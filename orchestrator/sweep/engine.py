"""Run the cases of a sweep in case processes (never in this one): locally (a thread per worker slot) or on Dask.

The engine keeps the bookkeeping in one place for both runners: which cases are skipped (a finished record
with the same hash exists), which run, retrying a case once when its worker process died, recording each
result as it arrives (``<case>.json``), and writing the results table at the end — also after Ctrl-C, when
running cases are interrupted (their logs finished) and cases not started are left ``pending``.

A runner starts tasks and reports their outcomes:

* ``LocalRunner(workers)``: a thread per slot calls ``child.run_in_child`` (forkserver children, reused from case
  to case where nothing of a case can stay in them).
* ``DaskRunner(address)``: each case is a Dask task that itself calls ``child.run_in_child`` on the worker, so
  a Dask worker never loads an FMU; a distributed ``Event`` carries Ctrl-C to the running tasks.
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from ..errors import CheckpointError, SweepError
from ..outcome import CaseOutcome, Status
from .cases import ValidatedCase
from .child import CaseTask, end_idle_case_processes, run_in_child
from .progress import SweepProgress
from .results import CaseResult, ResultStore, case_hash, write_table
from .spec import SweepSpec

MAX_ATTEMPTS = 2  # a case whose worker process died is retried once
LOCK_FILE = ".spacecosim-sweep.lock"  # in the output folder, held while a sweep runs
WAIT_S = 0.5


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: its cases and where its logs, records and table go."""

    spec: SweepSpec
    cases: list[ValidatedCase]
    output_dir: Path
    results_path: Path
    record: bool = True


@dataclass
class SweepReport:
    """What a sweep did."""

    name: str
    results: list[CaseResult]
    results_path: Path
    ran: int = 0
    skipped: int = 0
    resumed: int = 0  # cases that continued from a checkpoint (--checkpoint-every)
    retried: list[tuple[str, str]] = field(default_factory=list)  # (case, how its worker died)
    interrupted: bool = False
    wall_time_s: float = 0.0
    runner: str = ""

    def count(self, *statuses: Status) -> int:
        return sum(1 for r in self.results if r.status in statuses)

    @property
    def ok(self) -> int:
        return sum(1 for r in self.results if r.ok)

    @property
    def failures(self) -> list[CaseResult]:
        """The cases that ran and did not end well (not the pending or interrupted ones)."""
        return [r for r in self.results if not r.ok and r.status not in (Status.PENDING, Status.INTERRUPTED)]

    @property
    def failed(self) -> int:
        return len(self.failures)


# ----------------------------------------------------------------------------------------------- runners


class Runner(Protocol):
    name: str
    slots: int  # how many tasks the engine keeps in flight

    def submit(self, task: CaseTask) -> Any: ...

    def wait(self, handles: list[Any], timeout: float) -> list[Any]: ...

    def outcome(self, handle: Any) -> CaseOutcome: ...

    def stop(self) -> None: ...

    def kill(self) -> None: ...

    def close(self) -> None: ...


def _failed_task(exc: BaseException) -> CaseOutcome:
    return CaseOutcome(Status.DIED, f"the task running the case failed: {type(exc).__name__}: {exc}")


class _Flags:
    """What both runners do alike: a future's result (a broken task is that case's outcome) and the stop and
    kill flags the case processes poll (``self._stop``/``self._kill``: threading or distributed Events)."""

    def outcome(self, handle: Any) -> CaseOutcome:
        try:
            return handle.result()
        except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: that case's outcome
            return _failed_task(exc)

    def stop(self) -> None:
        self._stop.set()

    def kill(self) -> None:
        self._kill.set()


class LocalRunner(_Flags):
    """Cases on this machine: ``workers`` threads, each waiting on one case process at a time."""

    def __init__(self, workers: int | None = None):
        self.slots = max(1, workers or os.cpu_count() or 1)
        self.name = f"local, {self.slots} worker{'s' if self.slots != 1 else ''}"
        self._stop, self._kill = threading.Event(), threading.Event()
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=self.slots, thread_name_prefix="case")

    def submit(self, task: CaseTask) -> concurrent.futures.Future:
        return self._pool.submit(run_in_child, task, self._stop.is_set, self._kill.is_set)

    def wait(self, handles: list, timeout: float) -> list:
        done, _ = concurrent.futures.wait(handles, timeout=timeout, return_when=concurrent.futures.FIRST_COMPLETED)
        return list(done)

    def close(self) -> None:
        self._stop.set()
        self._pool.shutdown(wait=True, cancel_futures=True)
        end_idle_case_processes()


def _throttled(check: Callable[[], bool], every_s: float) -> Callable[[], bool]:
    """``check`` called at most every ``every_s`` (a Dask Event check is a round trip to the scheduler)."""
    state = {"next": 0.0, "value": False}

    def throttled() -> bool:
        now = time.monotonic()
        if not state["value"] and now >= state["next"]:
            state["next"] = now + every_s
            try:
                state["value"] = bool(check())
            except Exception:  # noqa: BLE001 - a lost scheduler must not kill the case
                state["value"] = False
        return state["value"]

    return throttled


def dask_task(task: CaseTask, stop_event: str, kill_event: str) -> CaseOutcome:
    """A Dask task: run one case in a case process on this worker (never in the worker itself)."""
    from distributed import Event

    stop, kill = Event(stop_event), Event(kill_event)
    return run_in_child(task, _throttled(stop.is_set, 1.0), _throttled(kill.is_set, 1.0))


def scheduler_address_problem(address: object) -> str | None:
    """What is wrong with ``address`` as a Dask scheduler's (``tcp://HOST:PORT``, or another of distributed's
    protocols: ``tls://``, ``ws://``, …), parsed by distributed's own address parser; None when nothing is.
    Checked before connecting: distributed takes ``HOST`` alone as an address and fails deep in its event loop
    (a traceback, then 20 s to close the half-made client)."""
    if not isinstance(address, str) or not address.strip():
        return f"a Dask scheduler address 'tcp://HOST:PORT', got {address!r:.60}"
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location)
    except ValueError as exc:
        return f"{address!r:.80} is not a Dask scheduler address 'tcp://HOST:PORT' ({exc})"
    if scheme not in backends:
        return f"{address!r:.80}: unknown protocol {scheme!r} (distributed knows {', '.join(sorted(backends))})"
    if not host or not 0 < port < 65536:
        return f"{address!r:.80} is not a Dask scheduler address 'tcp://HOST:PORT' (a host and a port 1-65535)"
    return None


def make_runner(workers: int | None = None, scheduler: str | None = None) -> Runner:
    """The Dask cluster at ``scheduler`` (any string given, also an empty one, is taken as an address), else
    ``workers`` local processes (default: the cores)."""
    return DaskRunner(scheduler) if scheduler is not None else LocalRunner(workers)


class DaskRunner(_Flags):
    """Cases on a Dask ``distributed`` cluster (``tcp://HOST:PORT``); the scheduler does the queueing."""

    def __init__(self, address: str, connect_timeout_s: float = 10.0):
        problem = scheduler_address_problem(address)
        if problem is not None:
            raise SweepError(f"--scheduler: {problem}")
        from distributed import Client, Event

        try:
            self.client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
        token = uuid.uuid4().hex[:12]
        self._stop_name, self._kill_name = f"spacecosim-stop-{token}", f"spacecosim-kill-{token}"
        self._stop = Event(self._stop_name, client=self.client)
        self._kill = Event(self._kill_name, client=self.client)
        workers = self.client.scheduler_info().get("workers", {})
        threads = sum(w.get("nthreads", 1) for w in workers.values())
        self.name = f"Dask at {address}, {len(workers)} worker(s), {threads} thread(s)"
        self.slots = 1 << 30  # submit everything: the scheduler queues
        self._token = token

    def submit(self, task: CaseTask) -> Any:
        key = f"spacecosim-case-{task.case_id}-{task.attempt}-{self._token}"
        return self.client.submit(dask_task, task, self._stop_name, self._kill_name, key=key, pure=False)

    def wait(self, handles: list, timeout: float) -> list:
        from distributed import wait

        try:
            with self.client.as_current():
                done, _ = wait(handles, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        return list(done)

    def close(self) -> None:
        self.client.close()


# ----------------------------------------------------------------------------------------------- the sweep


def _finish(result: CaseResult, outcome: CaseOutcome, attempt: int) -> None:
    result.status = outcome.status
    result.error = "" if result.ok else outcome.message
    result.outputs = dict(outcome.outputs)
    result.wall_time_s = outcome.wall_time_s
    result.run_time_s = outcome.run_time_s
    result.setup_time_s = outcome.setup_time_s
    result.log_path = outcome.log_path
    result.attempts = 0 if result.status == Status.PENDING else attempt
    result.pid = outcome.pid
    result.resumed_from_s, result.resumed_from_log = outcome.resumed_from_s, outcome.resumed_from_log
    result.note = outcome.note
    result.sim_end_s, result.steps = outcome.sim_end_s, outcome.steps


def run_sweep(plan: SweepPlan, runner: Runner, *, force: bool = False, progress: bool = True,
              case_timeout_s: float | None = None, checkpoint_every_ns: int | None = None) -> SweepReport:
    """Run the plan's cases on ``runner`` (closed at the end); skip finished ones unless ``force``; a case
    running longer than ``case_timeout_s`` is stopped and recorded ``timed out``. With ``checkpoint_every_ns``
    every case writes checkpoints into its log, and a case that did not finish before continues from its last
    usable checkpoint (``child.run_checkpointed``; not with ``force``), as does a case retried after its worker
    died.

    On Ctrl-C (KeyboardInterrupt) running cases are interrupted and waited for, the table is written, and the
    report says ``interrupted``; a second Ctrl-C kills the running cases.
    """
    started = time.perf_counter()
    if checkpoint_every_ns is not None and not plan.record:
        raise CheckpointError("--checkpoint-every writes into the cases' logs: it cannot go with --no-record")
    try:
        folder_lock = lock_output_folder(plan.output_dir)  # one sweep at a time in a folder: records and logs
    except SweepError:
        runner.close()
        raise
    try:
        return _run_sweep(plan, runner, force, progress, case_timeout_s, checkpoint_every_ns, started)
    finally:
        os.close(folder_lock)


def lock_output_folder(folder: Path) -> int:
    """Create the output folder and take its lock (``.spacecosim-sweep.lock``, an exclusive ``flock`` held
    while the sweep runs, released by the kernel however it ends); the lock's descriptor. ``SweepError``
    naming the sweep that holds it, or why the folder cannot be written."""
    from ..logfile import lock_exclusively, os_error_text, writer_of

    path = Path(folder) / LOCK_FILE
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as exc:
        raise SweepError(f"cannot write into the output folder {folder}: {os_error_text(exc)}") from None
    if not lock_exclusively(fd):
        os.close(fd)
        raise SweepError(f"{folder} is the output folder of another sweep running now ({writer_of(path)}); give "
                         "this one another folder (-o), or wait for it")
    return fd


def _run_sweep(plan: SweepPlan, runner: Runner, force: bool, progress: bool, case_timeout_s: float | None,
               checkpoint_every_ns: int | None, started: float) -> SweepReport:
    store = ResultStore(plan.output_dir)
    finished = {} if force else store.finished()
    report = SweepReport(plan.spec.name, [], plan.results_path, runner=runner.name)
    queue: deque[tuple[CaseResult, CaseTask]] = deque()
    for validated in plan.cases:
        case = validated.case
        digest = case_hash(validated.scenario)
        prior = finished.get(digest)
        if prior is not None:
            result = replace(prior, case=case.id, parameters=dict(case.overrides))
            if prior.case != case.id:
                store.save(result)
            report.skipped += 1
        else:
            result = CaseResult(case.id, digest, dict(case.overrides))
            log = str(store.log_path(case.id).resolve()) if plan.record else None
            queue.append((result, CaseTask(case.id, validated.scenario, log, timeout_s=case_timeout_s,
                                           checkpoint_every_ns=checkpoint_every_ns,
                                           resume=checkpoint_every_ns is not None and not force)))
        report.results.append(result)

    meter = SweepProgress(plan.spec.name, len(queue), enabled=progress)
    inflight: dict[Any, tuple[CaseResult, CaseTask]] = {}

    def settle(handle: Any, retry: bool) -> None:
        result, task = inflight.pop(handle)
        outcome = runner.outcome(handle)
        if outcome.status == Status.DIED:
            result.exit_codes.append(outcome.exit_code)
            if retry and task.attempt < MAX_ATTEMPTS:
                meter.note(f"case {task.case_id}: {outcome.message}; retrying it once")
                report.retried.append((task.case_id, outcome.message))
                again = replace(task, attempt=task.attempt + 1, resume=task.checkpoint_every_ns is not None)
                inflight[runner.submit(again)] = (result, again)
                return
            outcome = replace(outcome, message=f"{outcome.message} on each of {task.attempt} attempt(s)")
            meter.note(f"case {task.case_id}: {outcome.message}")
        _finish(result, outcome, task.attempt)
        if outcome.note:
            meter.note(f"case {task.case_id}: {outcome.note}")
        if outcome.resumed_from_s is not None:
            report.resumed += 1
        if result.status != Status.PENDING:
            store.save(result)
            report.ran += 1
        meter.update(result)

    try:
        while queue or inflight:
            while queue and len(inflight) < runner.slots:
                result, task = queue.popleft()
                inflight[runner.submit(task)] = (result, task)
            for handle in runner.wait(list(inflight), WAIT_S):
                settle(handle, retry=True)
    except KeyboardInterrupt:
        report.interrupted = True
        meter.note(f"interrupted: stopping {len(inflight)} running case(s) (their logs are finished); "
                   "Ctrl-C again to kill them")
        runner.stop()
        queue.clear()
        while inflight:
            try:
                for handle in runner.wait(list(inflight), WAIT_S):
                    settle(handle, retry=False)
            except KeyboardInterrupt:
                runner.kill()
    finally:
        meter.close()
        report.wall_time_s = time.perf_counter() - started
        write_table(plan.results_path, report.results, plan.spec.outputs, checkpoint_every_ns is not None)
        runner.close()
    return report
