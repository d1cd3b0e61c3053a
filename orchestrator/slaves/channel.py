"""The master's end of the channel to an isolated FMU's worker (orchestrator/slaves/transport.py): commands
sent in order, the answers each is owed, the time limit of each, stop requests while waiting.

``WorkerChannel`` is a part of ``IsolatedSlave`` (orchestrator/slaves/isolated.py; a mixin, so that the
stepping loop reaches the pipes, the owed answers and the deadline as the slave's own attributes, without a
lookup more per step). It needs of the slave: ``name``, ``time_s``, ``fmi`` (the FMU's FMI version table, for
call names), ``step_timeout_s``, ``_should_stop``, ``_memory`` (transport.SharedMemory), ``_worker``
(supervision.WorkerProcess) and the lifecycle phase ``_state``, which a failure sets to ``"failed"``.

Set-up calls (``instantiate``, ``port``) do not wait for their answer: the next call that needs one collects
them all, raising the first error once every answer is read, so the channel stays in step. While it waits, the
master polls ``_should_stop`` a few times a second (its Ctrl-C/SIGTERM flag) and raises ``KeyboardInterrupt``
when it is set, also while an FMU hangs; a call that outlives ``step_timeout_s`` has its worker killed.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import time
from collections.abc import Callable, Sequence

from ..errors import FmuError, FmuProcessError
from . import transport as t
from .fmi import FMI2, FMI3, SETUP_OPERATIONS, FmiVersion
from .supervision import EXIT_WAIT_S, WorkerProcess

POLL_S = 0.1  # how often a waiting master checks for a stop request and the time limit
POLL_MS = int(POLL_S * 1000)
INTERRUPT_GRACE_S = 0.5  # after a stop request (or an error elsewhere): how long a busy worker may take to finish
# Set-up calls (instantiation imports the FMU's code, which takes seconds on a loaded machine) get at least this
# long whatever step_timeout says: step_timeout is for the calls of the run.
SETUP_TIMEOUT_S = 120.0
SETUP_CALLS = frozenset(version.calls[operation] for version in (FMI2, FMI3) for operation in SETUP_OPERATIONS)


class WorkerChannel:
    """The channel client of an ``IsolatedSlave`` (see the module docstring for what it needs of the slave)."""

    name: str
    time_s: float
    worker: dict[str, object]  # pid, executable and version of the worker, once it answered its instantiation
    fmi: FmiVersion
    step_timeout_s: float | None
    _should_stop: Callable[[], bool]
    _memory: t.SharedMemory
    _worker: WorkerProcess
    _state: str

    def _init_channel(self) -> None:
        """The channel's bookkeeping, before the pipes exist (``_open_pipes``)."""
        self._owed: list[str] = []  # the calls whose answers have not been read yet, in order
        self._deadline: float | None = None
        self._save_ahead = b""  # a save into a kept state, sent ahead of the next command (save_state)
        self._strings_set: dict[int, object] = {}  # String ports set since the last command
        self._step_start_s = 0.0

    def _open_pipes(self) -> tuple[int, int]:
        """Create the two pipes; the master keeps its ends; returns the worker's (command read, reply write)."""
        command_read, self._command_fd = os.pipe()
        self._reply_fd, reply_write = os.pipe()
        self._poller = select.poll()
        self._poller.register(self._reply_fd, select.POLLIN)
        return command_read, reply_write

    def _close_channel(self) -> None:
        for fd in (getattr(self, "_command_fd", None), getattr(self, "_reply_fd", None)):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def _send(self, data: bytes, call: str) -> None:
        """Write one command (after a save sent ahead of it) and note the answers it is owed (with the deadline
        of the first when there is a time limit)."""
        if self._worker.ended_how is not None:
            raise FmuProcessError(self.name, call, self.time_s, self._worker.ended_how, self._log_tail())
        if self.step_timeout_s is not None and not self._owed:
            self._deadline = time.monotonic() + self._limit(self.fmi.calls["save_state"] if self._save_ahead else call)
        if self._save_ahead:
            data, self._save_ahead = self._save_ahead + data, b""
            self._owed.append(self.fmi.calls["save_state"])
        self._owed.append(call)
        try:
            t.write_all(self._command_fd, data)
        except BrokenPipeError:
            raise self._died(self._owed[0]) from None  # the oldest call it did not answer

    def _limit(self, call: str) -> float | None:
        """The wall time [s] the worker may take for ``call`` (None: no step_timeout, no limit)."""
        if self.step_timeout_s is None or call not in SETUP_CALLS:
            return self.step_timeout_s
        return max(self.step_timeout_s, SETUP_TIMEOUT_S)

    def _receive(self, *, interruptible: bool = True, timeout_s: float | None = None) -> tuple[bytes, object]:
        """The next answer: (op, payload). Waits in slices of ``POLL_S``, checking for a stop request
        (``interruptible``) and the time limit; a worker that ends or is killed is an ``FmuProcessError``."""
        call = self._owed[0]
        poll = self._poller.poll
        deadline = self._deadline if timeout_s is None else time.monotonic() + timeout_s
        limit = self._limit(call) if timeout_s is None else timeout_s
        while not poll(POLL_MS if deadline is None else max(0.0, min(POLL_S, deadline - time.monotonic())) * 1000):
            if interruptible and self._should_stop():
                raise KeyboardInterrupt
            if deadline is not None and time.monotonic() >= deadline:
                self._worker.end(0.0, f"was killed by the master after {limit:g} s (step_timeout)")
                self._state = "failed"
                raise FmuProcessError(self.name, call, self._call_time(call), self._worker.ended_how,
                                      self._log_tail(), timeout_s=limit)
        return self._received(os.read(self._reply_fd, 1))

    def _received(self, op: bytes) -> tuple[bytes, object]:
        """The answer that begins with ``op`` (read by the caller), for the first owed call."""
        call = self._owed[0]
        if not op:
            raise self._died(call)
        payload = None
        if op == t.OK:
            op = t.OK
        elif op == t.ENDED:
            op = t.ENDED
        else:
            try:
                payload = t.read_payload(self._reply_fd)
            except EOFError:
                raise self._died(self._owed[0]) from None  # the oldest call it did not answer
            if op == t.OVERFLOW:
                op = t.OK
            elif op == t.OVERFLOW_ENDED:
                op = t.ENDED
        self._owed.pop(0)
        if self._owed and self.step_timeout_s is not None:
            self._deadline = time.monotonic() + self._limit(self._owed[0])
        elif not self._owed:
            self._deadline = None
        if op == t.RESULT and call == self.fmi.calls["instantiate"]:
            self.worker = payload
        return op, payload

    def _collect(self, **wait) -> object:
        """Read every owed answer; raise the first error once all are read (the channel stays in step)."""
        error, result = None, None
        while self._owed:
            op, payload = self._receive(**wait)
            if op == t.FAILED:
                error = error or payload
            else:
                result = payload
        if error is not None:
            raise self._failure(error)
        return result

    def _call(self, method: str, *args: object, name: str | None = None, timeout_s: float | None = None,
              interruptible: bool = True) -> object:
        """A slow call: flush, send, wait for its answer (and those owed before it). ``name``: the FMI call it
        is, for errors (default: its operation's, ``fmi.calls[method]``)."""
        if self._owed:
            self._collect(interruptible=interruptible, timeout_s=timeout_s)
        data = (self._strings_frame() if self._strings_set else b"") + t.frame(t.CALL, (method, args))
        self._send(data, name or self.fmi.calls[method])
        return self._collect(interruptible=interruptible, timeout_s=timeout_s)

    def _strings_frame(self) -> bytes:
        values = {index: list(port.values) for index, port in self._strings_set.items()}
        self._strings_set.clear()
        return t.frame(t.STRINGS, values)

    def _take_strings(self, ports: Sequence, overflow: object) -> None:
        count = sum(port.count for port in ports)
        values = overflow if overflow is not None else self._memory.read_strings(count)
        position = 0
        for port in ports:
            port.values[:] = values[position:position + port.count]
            position += port.count

    def _settled(self) -> bool:
        """Wait briefly for owed answers (a step still running when another FMU failed or the user stopped);
        True when the worker can take a call, False when it is gone (it is killed if it does not answer)."""
        if self._worker.ended_how is not None or self._worker.process is None:
            return False
        if self._owed:
            try:
                self._collect(interruptible=False, timeout_s=INTERRUPT_GRACE_S)
            except FmuProcessError:
                return False
            except FmuError:
                pass
        return self._worker.ended_how is None

    # ------------------------------------------------------------------ faults
    def _failure(self, payload: object) -> FmuError:
        """The worker's FmuError, raised here."""
        fmu, call, time_s, status, log_tail = payload
        if status == "Fatal" or self._state in ("stepping", "ended"):
            self._state = "failed"
        return FmuError(fmu, call, time_s, status, log_tail)

    def _died(self, call: str) -> FmuProcessError:
        """The worker ended without answering: how it ended, and the tail of its log and output."""
        worker = self._worker
        worker.end(EXIT_WAIT_S)
        self._state = "failed"
        how = worker.ended_how or "ended"
        if not self.worker and worker.python != sys.executable:
            how += f" before it served a call (the interpreter {worker.python} needs fmpy and the FMU's own packages)"
        return FmuProcessError(self.name, call, self._call_time(call), how, self._log_tail(),
                               exit_code=worker.exit_code)

    def _call_time(self, call: str) -> float:
        return self._step_start_s if call == self.fmi.calls["step"] else self.time_s

    def _log_tail(self) -> list[str]:
        """The FMU's last log lines, then the last lines the worker printed."""
        return self._memory.read_log() + self._worker.output_lines()

