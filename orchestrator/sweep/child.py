"""The case process: cases run in processes forked from a preloaded fork server, reused from case to case where
nothing of a case can stay behind in them.

pythonfmu FMUs run inside the host's interpreter and share its ``sys.modules`` (docs/architecture.md). Starting a
fresh interpreter per case costs about 0.2 s of imports; instead, a ``multiprocessing`` *forkserver* (one per
sweep process or Dask worker) imports the heavy modules once (orchestrator/sweep/preload.py: fmpy, mcap, numpy,
pythonfmu's runtime, the libraries the sweep's FMUs require, numba's compilation target — never an FMU's own
modules) and forks the case processes, which start in a few milliseconds with those modules ready. The server
itself never loads an FMU, so every case process starts clean. Its preload is chosen for the first case it
serves (one server per process).

A case process that ran a case well runs the next one of the same FMU files (``_fmu_files``: path, inode, size,
modification time) when every FMU it hosted itself is a built-in one (``reusable``): those are re-entrant
(orchestrator/hosting.py), and the process keeps their extracted folders (``slaves.fmu.keep_extracted_fmus``),
so the next case neither extracts an FMU, nor imports its modules, nor maps its library again: a case's set-up
falls from about 0.13 s to 0.02 s (docs/benchmarks.md). A case that ended otherwise (failed, interrupted, timed
out), or one that hosted a foreign FMU in the process (``isolation = "none"`` on an FMU given by path), leaves
its process, which ends; the next case gets a fresh one. An idle case process ends when its parent closes its
pipe (the runner's ``close``: ``end_idle_case_processes``), or after ``IDLE_EXIT_S`` without a case.

``run_in_child`` hands one case to a case process, waits for its result and reports a process that died without one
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

import multiprocessing
import multiprocessing.spawn
import os
import shutil
import signal
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path

from .. import internals
from ..archives import file_identity
from ..model import NS_PER_S, Scenario
from ..outcome import CaseOutcome, Status
from ..processes import die_with_parent
from .preload import preload

POLL_S = 0.25  # how often a waiting parent checks whether to stop
INTERRUPT_GRACE_S = 30.0  # after an interrupt, how long a case may take to finish its log before it is killed
TIMEOUT_GRACE_S = 10.0  # after its --case-timeout, how long a case may take to finish its log before it is killed
IDLE_EXIT_S = 30.0  # a case process waiting for another case that long without one ends
MAX_IDLE = 64  # case processes of one process kept waiting for another case at most (the rest end)
# Cases one process runs at most: each instantiation of a pythonfmu FMU leaves its slave class behind (pythonfmu
# re-executes the FMU's module and keeps a reference to the class), about 0.12 MB a case; a fresh process every
# 100 cases bounds that at about 12 MB, for one start (0.1–0.2 s) per 100 cases (docs/sweeps.md)
MAX_CASES_PER_PROCESS = 100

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
        internals.short_socket_folder()  # its socket's path must fit, whatever TMPDIR is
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


def case_process_main(conn: Connection, task: CaseTask, kept: str) -> None:
    """Entry point of a case process: run the case, send the result; then, while the process may be reused
    (``reusable``), wait for the next case on ``conn`` and run it, until the parent closes ``conn`` or
    ``IDLE_EXIT_S`` passes without one. The FMUs it hosts are extracted into ``kept`` (created by the parent,
    which removes it when the process has ended, however it ended).

    It ends with the sweep, however the sweep ends: it lets go of the fork server (which then ends with the
    sweep process: ``internals.forget_fork_server``) and gets SIGTERM when the server ends, which interrupts
    its run (the log is finished, a hanging isolated FMU's worker killed); a case whose FMUs run in its own
    process, where a hanging FMU never lets the run see the interrupt, is killed ``TIMEOUT_GRACE_S`` later
    by a watchdog thread."""
    from ..slaves.fmu import keep_extracted_fmus

    os.setpgid(0, 0)
    parent = os.getppid()
    internals.forget_fork_server()
    die_with_parent(signal.SIGTERM, parent)
    signal.signal(signal.SIGINT, _interrupt_once)
    signal.signal(signal.SIGTERM, _interrupt_once)
    keep_extracted_fmus(Path(kept))
    watched, cases = False, 0
    try:
        while task is not None:
            hosting = hosting_of(task.scenario)
            if not watched and _hosts_fmus(hosting):
                _kill_after_parent(parent, TIMEOUT_GRACE_S, kept)
                watched = True
            result = run_case(task)
            cases += 1
            again = result.status.ok and cases < MAX_CASES_PER_PROCESS and reusable(hosting)
            try:
                conn.send((result, again))
            except OSError:  # the sweep has gone: nobody to tell
                break
            task = _next_task(conn) if again else None
    except KeyboardInterrupt:  # an interrupt between two cases: nothing is running
        pass
    finally:
        conn.close()
        shutil.rmtree(kept, ignore_errors=True)


def _next_task(conn: Connection) -> CaseTask | None:
    """The next case sent on ``conn``; None when the parent has closed it or sent none for ``IDLE_EXIT_S``."""
    try:
        if not conn.poll(IDLE_EXIT_S):
            return None
        return conn.recv()
    except (EOFError, OSError):
        return None


def hosting_of(scenario: Scenario) -> dict | None:
    """Where the case's FMUs run (orchestrator/hosting.py: ``Hosting`` by FMU name), or None when that cannot be
    worked out (the process is then watched and not reused: the safe side of both)."""
    from ..hosting import scenario_hosting

    try:
        return scenario_hosting(scenario)
    except Exception:  # noqa: BLE001 - not knowing is never an exception in the case process
        return None


def reusable(hosting: dict | None) -> bool:
    """True when a process that ran a case hosted so (``hosting_of``) may run another: every FMU it hosted itself
    is one of the project's built-in FMUs, which are re-entrant (orchestrator/hosting.py; docs/architecture.md,
    "FMUs"). A foreign FMU hosted in the case's process may leave modules, state or a library behind; an FMU in
    a worker leaves nothing in it."""
    return hosting is not None and all(h.in_worker or h.builtin is not None for h in hosting.values())


def _hosts_fmus(hosting: dict | None) -> bool:
    """True when some FMU of the case runs in the case's own process: ``isolation = "none"``, or a built-in FMU
    under the default ``"auto"`` (or when the hosting is not known)."""
    return hosting is None or any(not h.in_worker for h in hosting.values())


def _kill_after_parent(parent: int, grace_s: float, kept: str) -> None:
    """A daemon thread that kills this process ``grace_s`` after its parent ended (the SIGTERM that came
    then asked the run to finish its log), removing the FMUs it extracted (``kept``: the parent that would
    remove them has gone). Only for cases that host FMUs themselves: a second thread makes the execution start
    its isolated FMUs' workers from the workers' fork server instead of forking them."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(POLL_S)
        time.sleep(grace_s)
        shutil.rmtree(kept, ignore_errors=True)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="end-with-the-sweep", daemon=True).start()


# ----------------------------------------------------------------------------------------------- in the parent


@dataclass
class _CaseProcess:
    """A case process, seen from its parent: the process, the parent's end of its pipe, and what it may run
    again (``fmus``: ``_fmu_files`` of the cases it ran) and the folder of the FMUs it extracted (``kept``)."""

    process: multiprocessing.Process
    conn: Connection
    fmus: tuple
    kept: str
    idle_since: float = 0.0  # time.monotonic() when it last became idle


_idle: list[_CaseProcess] = []  # case processes of this process waiting for another case
_idle_lock = threading.Lock()


def _fmu_files(scenario: Scenario) -> tuple:
    """Which FMU files a case loads, each by path, device, inode, size and modification time: a process is
    reused only for cases of the very same files (a rebuilt FMU gets a fresh process)."""
    files = []
    for instance in scenario.fmus.values():
        try:
            files.append((str(instance.model.path), *file_identity(instance.model.path)))
        except OSError:
            return (object(),)  # equal to nothing: such a case gets a process of its own
    return tuple(sorted(files))


def _start(task: CaseTask) -> _CaseProcess:
    """An idle case process that ran cases of the same FMU files, given ``task``; else a new one."""
    fmus = _fmu_files(task.scenario)
    while True:
        with _idle_lock:
            found = next((p for p in _idle if p.fmus == fmus), None)
            if found is None:
                break
            _idle.remove(found)
        if time.monotonic() - found.idle_since > IDLE_EXIT_S / 2:  # it may be ending (IDLE_EXIT_S): not sent
            _end(found)
            continue
        try:
            found.conn.send(task)
            return found
        except OSError:  # it has ended meanwhile (its parent gone): another
            _end(found)
        except BaseException:  # the task cannot be sent (pickled): the caller reports it, the process ends
            _end(found)
            raise
    ctx = context(task.scenario)
    receiver, sender = ctx.Pipe(duplex=True)
    kept = tempfile.mkdtemp(prefix="spacecosim-case-")
    process = ctx.Process(target=case_process_main, args=(sender, task, kept), name=f"case {task.case_id}",
                          daemon=True)
    try:
        with internals.starting_child_process():
            process.start()
    except BaseException:
        shutil.rmtree(kept, ignore_errors=True)
        raise
    finally:
        sender.close()  # the child holds the only other end: its exit shows as EOF here
    return _CaseProcess(process, receiver, fmus, kept)


def _end(case_process: _CaseProcess) -> None:
    """Close the pipe (an idle process then exits), reap the process, killing it if it does not end, and remove
    the FMUs it extracted."""
    case_process.conn.close()
    case_process.process.join(timeout=10)
    if case_process.process.exitcode is None:
        case_process.process.kill()
        case_process.process.join()
    shutil.rmtree(case_process.kept, ignore_errors=True)


def _keep_idle(case_process: _CaseProcess) -> None:
    case_process.idle_since = time.monotonic()
    with _idle_lock:
        _idle.append(case_process)
        surplus = _idle[:-MAX_IDLE] if len(_idle) > MAX_IDLE else []
        del _idle[:len(surplus)]
    for extra in surplus:
        _end(extra)


def end_idle_case_processes() -> None:
    """End every case process of this process that waits for another case (a sweep's runner, when it closes)."""
    with _idle_lock:
        idle = list(_idle)
        _idle.clear()
    for case_process in idle:
        _end(case_process)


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
    """Run ``task`` in a case process (an idle one that may run it, ``_start``; else a fresh one) and wait for
    its result.

    ``should_stop`` is polled every ``POLL_S``: when it turns true, the case is interrupted (SIGINT: its run
    finishes its log and reports ``interrupted``); a case not started yet is not started (``pending``).
    ``should_kill`` (or the grace period passing) kills it. A case still running ``task.timeout_s`` after its
    start is interrupted the same way and reported ``timed out``. Returns the case's outcome, with
    ``wall_time_s`` (the case handed over to its result) and, for a process that died, status ``died`` and its
    ``exit_code``.
    """
    if should_stop():
        return CaseOutcome(Status.PENDING, "not started: the sweep was interrupted")
    case_process = _start(task)  # the first start of a process also starts its fork server (seconds)
    process, receiver = case_process.process, case_process.conn
    started = time.perf_counter()  # the case's own time: --case-timeout counts from here (docs/sweeps.md)

    def wall_s() -> float:
        return time.perf_counter() - started

    interrupted_at = None
    timed_out = False
    grace_s = INTERRUPT_GRACE_S
    result, again = None, False
    try:
        while True:
            if wait([receiver], timeout=POLL_S):
                try:
                    result, again = receiver.recv()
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
        if again and interrupted_at is None and result is not None:
            _keep_idle(case_process)
        else:
            _end(case_process)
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
