"""The case process: every case runs in a fresh process, forked from a preloaded fork server.

pythonfmu FMUs run inside the host's interpreter and share its ``sys.modules`` (docs/architecture.md), so a
process that has loaded one FMU is never reused for another case. Starting a fresh interpreter per case costs
about 0.2 s of imports; instead, a ``multiprocessing`` *forkserver* (one per sweep process or Dask worker)
imports the heavy modules once (orchestrator/sweep/preload.py: fmpy, mcap, numpy, pythonfmu's runtime, the
libraries the sweep's FMUs require, numba's compilation target — never an FMU's own modules) and forks a child
per case, which starts in a few milliseconds with those modules ready. The server itself never loads an FMU,
so every child starts clean. Its preload is chosen for the first case it serves (one server per process).

``run_in_child`` starts one case process, waits for its result and reports a process that died without one
(segfault, ``os._exit``, out of memory) as a ``CaseOutcome`` with status ``died``, as it does a case whose FMU's worker
process died (``isolation = "process"``: the case itself survives and finishes its log). A case that exceeds
its ``timeout_s`` (``--case-timeout``) is interrupted (it finishes its log) and killed if it does not end
within ``TIMEOUT_GRACE_S``: status ``timed out``. It is used the same way by the local runner (one
thread per worker slot) and inside a Dask task, so that a Dask worker never loads an FMU itself.

A case process has a process group of its own, so that a terminal's Ctrl-C (sent to the whole foreground
group) reaches only the sweep, which interrupts each case once; and it is sent SIGTERM when its parent (the
fork server) ends, which it does when the sweep process ends, however it ends (``case_process_main``).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.spawn
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path

from .. import internals
from ..model import NS_PER_S, Scenario, effective_isolation
from ..outcome import CaseOutcome, Status
from ..processes import die_with_parent
from .preload import preload

POLL_S = 0.25  # how often a waiting parent checks whether to stop
INTERRUPT_GRACE_S = 30.0  # after an interrupt, how long a case may take to finish its log before it is killed
TIMEOUT_GRACE_S = 10.0  # after its --case-timeout, how long a case may take to finish its log before it is killed

_context = None


@dataclass(frozen=True)
class CaseTask:
    """What a case process needs: the validated scenario and where its log goes."""

    case_id: str
    scenario: Scenario
    log_path: str | None
    attempt: int = 1
    timeout_s: float | None = None  # wall time the case may take (--case-timeout); None: no limit
    checkpoint_every_ns: int | None = None  # --checkpoint-every: checkpoints in the log that often
    resume: bool = False  # continue from the last usable checkpoint in the case's logs (with checkpoint_every_ns)


def context(scenario: Scenario | None = None) -> multiprocessing.context.BaseContext:
    """The forkserver context, its preload chosen for ``scenario``'s cases (orchestrator/sweep/preload.py) when
    it is first asked for: one fork server per process."""
    global _context
    if _context is None:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(preload(scenario))
        _context = ctx
    return _context


# ----------------------------------------------------------------------------------------------- in the child


def _interrupt_once(signum, frame):  # noqa: ARG001 (signal handler signature)
    """First SIGINT/SIGTERM: raise KeyboardInterrupt (the run finishes its log); later ones are ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def run_case(task: CaseTask) -> CaseOutcome:
    """Run one case in this process; returns its outcome (never raises)."""
    from ..errors import CheckpointError, FmuProcessError, RunError, SpacecosimError
    from ..execution import run_scenario

    started = time.perf_counter()
    resumed = CaseOutcome(Status.PENDING)  # where a checkpointed run continued from, and its note
    try:
        if task.log_path:
            Path(task.log_path).parent.mkdir(parents=True, exist_ok=True)
        if task.checkpoint_every_ns is None:
            summary = run_scenario(task.scenario, log_path=task.log_path, record=task.log_path is not None,
                                   overwrite=True)  # the sweep's own folder: a case run again replaces its log
        else:
            summary = run_checkpointed(task, resumed)
        outcome = CaseOutcome.of_summary(summary)
    except RunError as exc:  # failed or interrupted: the summary says how far it got
        outcome = CaseOutcome.of_summary(exc.summary)
        outcome.message = str(exc) if exc.summary.status == Status.FAILED else exc.summary.message
        error = getattr(exc, "error", None)
        if isinstance(error, FmuProcessError) and not error.timed_out:
            # the FMU's worker process died: retried, as a case whose own process died
            outcome.status, outcome.exit_code = Status.DIED, error.exit_code
    except (CheckpointError, SpacecosimError) as exc:  # checkpoints cannot be written (the sweep checks this
        # before it starts), the log cannot be written (another run writes it)
        outcome = CaseOutcome(Status.FAILED, str(exc), log_path=task.log_path or "")
    except KeyboardInterrupt:
        outcome = CaseOutcome(Status.INTERRUPTED, "interrupted before the run started", log_path=task.log_path or "")
    except BaseException as exc:  # noqa: BLE001 - a case's bug is its result, not the sweep's crash
        outcome = CaseOutcome(Status.FAILED, f"{type(exc).__name__}: {exc} "
                                             f"({traceback.format_exc(limit=-3).strip()})",
                              log_path=task.log_path or "")
    outcome.pid = os.getpid()
    outcome.child_time_s = time.perf_counter() - started
    outcome.resumed_from_s, outcome.resumed_from_log = resumed.resumed_from_s, resumed.resumed_from_log
    outcome.note = resumed.note
    return outcome


def run_checkpointed(task: CaseTask, resumed: CaseOutcome):
    """Run a case with checkpoints (``--checkpoint-every``); with ``task.resume``, continue from the last
    usable checkpoint of the case's logs (``<case>.mcap``, ``<case>.resumed-<n>.mcap``, newest first) into
    ``<case>.resumed-<n+1>.mcap``. A log without a usable checkpoint (none yet, damaged, of another scenario,
    or one the FMUs cannot restore) is passed over; with none usable the case restarts into ``<case>.mcap``
    (its resumed logs, which continued the old one, are removed) and ``resumed.note`` says why. Sets
    ``resumed.resumed_from_s``/``resumed_from_log`` when it resumed; returns the run's summary."""
    from ..checkpoint import find_checkpoint, scenario_digest
    from ..errors import CheckpointError
    from ..execution import run_scenario
    from .results import log_chain, resumed_log

    log = Path(task.log_path)
    chain = log_chain(log) if task.resume else []
    notes = []
    digest = scenario_digest(task.scenario) if chain else ""
    for _, path in reversed(chain):
        try:
            checkpoint, damaged = find_checkpoint(path)
            if checkpoint.scenario_digest != digest:
                raise CheckpointError(f"{path}: its checkpoint is of another scenario (file, --set or FMUs differ)")
        except CheckpointError as exc:
            notes.append(str(exc))
            continue
        target = resumed_log(log, chain[-1][0] + 1)
        resumed.resumed_from_s, resumed.resumed_from_log = checkpoint.t_ns / NS_PER_S, str(path)
        resumed.note = "; ".join([*notes, *damaged])  # what was passed over to get here
        try:
            return run_scenario(task.scenario, log_path=target, checkpoint_every_ns=task.checkpoint_every_ns,
                                resume=checkpoint, overwrite=True)
        except CheckpointError as exc:  # the FMUs could not take the state back: nothing ran
            notes.extend([*damaged, f"{path}: {exc}"])
            resumed.resumed_from_s, resumed.resumed_from_log, resumed.note = None, "", ""
            target.unlink(missing_ok=True)
    if notes:
        resumed.note = f"restarted from the start: {'; '.join(notes)}"
    for n, path in chain:
        if n > 0:
            path.unlink(missing_ok=True)
    return run_scenario(task.scenario, log_path=log, checkpoint_every_ns=task.checkpoint_every_ns, overwrite=True)


def case_process_main(conn: Connection, task: CaseTask) -> None:
    """Entry point of a case process: run the case, send the result, exit.

    It ends with the sweep, however the sweep ends: it lets go of the fork server (which then ends with the
    sweep process: ``internals.forget_fork_server``) and gets SIGTERM when the server ends, which interrupts
    its run (the log is finished, a hanging isolated FMU's worker killed); a case whose FMUs run in its own
    process, where a hanging FMU never lets the run see the interrupt, is killed ``TIMEOUT_GRACE_S`` later
    by a watchdog thread."""
    os.setpgid(0, 0)
    parent = os.getppid()
    internals.forget_fork_server()
    die_with_parent(signal.SIGTERM, parent)
    signal.signal(signal.SIGINT, _interrupt_once)
    signal.signal(signal.SIGTERM, _interrupt_once)
    if _hosts_fmus(task.scenario):
        _kill_after_parent(parent, TIMEOUT_GRACE_S)
    try:
        result = run_case(task)
        with contextlib.suppress(OSError):  # the sweep has gone: nobody to tell
            conn.send(result)
    finally:
        conn.close()


def _hosts_fmus(scenario: Scenario) -> bool:
    """True when some FMU of the scenario runs in the case's own process (``isolation = "none"``)."""
    return any(effective_isolation(i, scenario.simulation.isolation) == "none" for i in scenario.fmus.values())


def _kill_after_parent(parent: int, grace_s: float) -> None:
    """A daemon thread that kills this process ``grace_s`` after its parent ended (the SIGTERM that came
    then asked the run to finish its log). Only for cases that host FMUs themselves: a second thread makes
    the execution start its isolated FMUs' workers as fresh interpreters instead of forks."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(POLL_S)
        time.sleep(grace_s)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="end-with-the-sweep", daemon=True).start()


# ----------------------------------------------------------------------------------------------- in the parent


def _start(task: CaseTask) -> tuple[multiprocessing.Process, Connection]:
    ctx = context(task.scenario)
    receiver, sender = ctx.Pipe(duplex=False)
    process = ctx.Process(target=case_process_main, args=(sender, task), name=f"case {task.case_id}", daemon=True)
    with internals.starting_child_process():
        process.start()
    sender.close()  # the child holds the only writing end: its exit shows as EOF here
    return process, receiver


def describe_exit(code: int | None) -> str:
    """``-11`` → "killed by SIGSEGV"; ``3`` → "exit code 3"."""
    if code is None:
        return "did not exit"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def run_in_child(task: CaseTask, should_stop: Callable[[], bool] = lambda: False,
                 should_kill: Callable[[], bool] = lambda: False) -> CaseOutcome:
    """Run ``task`` in a fresh case process and wait for its result.

    ``should_stop`` is polled every ``POLL_S``: when it turns true, the case is interrupted (SIGINT: its run
    finishes its log and reports ``interrupted``); a case not started yet is not started (``pending``).
    ``should_kill`` (or the grace period passing) kills it. A case still running ``task.timeout_s`` after its
    start is interrupted the same way and reported ``timed out``. Returns the case's outcome, with
    ``wall_time_s`` (process start to result) and, for a process that died, status ``died`` and its
    ``exit_code``.
    """
    if should_stop():
        return CaseOutcome(Status.PENDING, "not started: the sweep was interrupted")
    process, receiver = _start(task)  # the first start of a process also starts its fork server (seconds)
    started = time.perf_counter()  # the case's own time: --case-timeout counts from here (docs/sweeps.md)

    def wall_s() -> float:
        return time.perf_counter() - started

    interrupted_at = None
    timed_out = False
    grace_s = INTERRUPT_GRACE_S
    result = None
    try:
        while True:
            if wait([receiver], timeout=POLL_S):
                try:
                    result = receiver.recv()
                except (EOFError, OSError):
                    result = None
                break
            if interrupted_at is None and should_stop():
                interrupted_at = time.monotonic()
                _signal(process, signal.SIGINT)
            elif interrupted_at is None and task.timeout_s is not None and wall_s() > task.timeout_s:
                interrupted_at, timed_out, grace_s = time.monotonic(), True, TIMEOUT_GRACE_S
                _signal(process, signal.SIGINT)
            if should_kill() or (interrupted_at is not None and time.monotonic() - interrupted_at > grace_s):
                process.kill()
    finally:
        receiver.close()
        process.join(timeout=10)
        if process.exitcode is None:
            process.kill()
            process.join()
    wall = time.perf_counter() - started
    if timed_out and (result is None or result.status == Status.INTERRUPTED):  # not one that ended meanwhile
        how = f"finished its log: {result.message}" if result else f"was killed ({describe_exit(process.exitcode)})"
        outcome = result if result is not None else CaseOutcome(Status.TIMED_OUT, log_path=task.log_path or "")
        outcome.status, outcome.wall_time_s = Status.TIMED_OUT, wall
        outcome.message = f"exceeded --case-timeout {task.timeout_s:g} s and {how}"
        return outcome
    if result is None:
        code = process.exitcode
        if interrupted_at is not None:
            return CaseOutcome(Status.INTERRUPTED, f"killed after the interrupt ({describe_exit(code)})",
                               log_path=task.log_path or "", wall_time_s=wall, exit_code=code)
        return CaseOutcome(Status.DIED, f"the case's worker process died ({describe_exit(code)})",
                           log_path=task.log_path or "", wall_time_s=wall, exit_code=code)
    result.wall_time_s = wall
    return result


def _signal(process: multiprocessing.Process, signum: int) -> None:
    try:
        if process.pid is not None:
            os.kill(process.pid, signum)
    except ProcessLookupError:
        pass
