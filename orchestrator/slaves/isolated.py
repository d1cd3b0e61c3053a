"""The isolated slave: an FMU hosted in a worker process that the master starts and owns (``isolation = "process"``).

A model that crashes, exits or hangs takes its worker down, not the master: the master reports an
``FmuProcessError`` naming the FMU, the call, the simulated time, how the process ended and the tail of the
FMU's log (which the worker keeps in shared memory as the FMU writes it), and the run ends as after any FMU
error, its log finished. ``step_timeout_s`` bounds the wall time of every call: a worker that exceeds it is
killed. While it waits the master polls ``should_stop`` a few times a second (its Ctrl-C/SIGTERM flag) and
raises ``KeyboardInterrupt`` when it is set, also while an FMU hangs.

A macro step is one round trip (orchestrator/slaves/transport.py): ``set`` writes the input values into shared
memory and marks their port dirty; ``start_step`` wakes the worker with one byte; the worker sets the dirty
ports, steps, reads every port marked ``every_step`` into shared memory and answers with one byte; ``get`` on
such a port then reads nothing. Because ``start_step`` returns at once (``steps_concurrently``), the algorithms
start every due isolated FMU before waiting for any: they compute at the same time.

Set-up calls go as pickles over the same pipe. ``instantiate`` and ``port`` do not wait for their answer
(the instantiations of several FMUs overlap: their workers load and import at the same time); the next call
that needs an answer collects them, raising the first error (``initialize`` waits for the instantiation and
itself). Every call the master waits for flushes the inputs set before it, so the FMU sees the master's calls
in their order.

A worker of the master's own interpreter is forked from the master when that is safe (one thread, no FMU
loaded in the master): it starts in milliseconds with fmpy imported. Otherwise (another ``python``, a master
with threads) it is a fresh interpreter running ``python -m orchestrator.slaves.worker``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from .. import internals
from ..errors import FmuError, FmuProcessError
from ..model import FmuInstance, Value, Variable
from . import transport as t
from .base import Port, Slave, c_types_of, variables_by_type

POLL_S = 0.1  # how often a waiting master checks for a stop request and the time limit
POLL_MS = int(POLL_S * 1000)
INTERRUPT_GRACE_S = 0.5  # after a stop request (or an error elsewhere): how long a busy worker may take to finish
CLOSE_TIMEOUT_S = 30.0  # fmi2Terminate / fmi2FreeInstance without a step_timeout
EXIT_WAIT_S = 5.0  # a worker that closed, or whose pipe ended, has this long to exit before it is killed
# Set-up calls (instantiation imports the FMU's code, which takes seconds on a loaded machine) get at least this
# long whatever step_timeout says: step_timeout is for the calls of the run.
SETUP_TIMEOUT_S = 120.0
SETUP_CALLS = frozenset(names[call] for names in (t.CALL_NAMES, t.FMI3_CALL_NAMES)
                        for call in ("instantiate", "initialize", "port"))
OUTPUT_TAIL_LINES = 12
REPOSITORY = Path(__file__).resolve().parents[2]  # the folder holding the ``orchestrator`` package



class SharedPort(Port):
    """A port whose numeric values live in the memory shared with the worker (String values are copied), in the
    C types ``c_types`` of the FMU's FMI version."""

    __slots__ = ("index", "every_step", "offset")

    def __init__(self, fmi_type: str, variables: Sequence[Variable], index: int, every_step: bool,
                 memory: t.SharedMemory, c_types: Mapping[str, type]):
        super().__init__(fmi_type, variables, c_types)
        self.index = index
        self.every_step = every_step
        self.offset = -1
        if self.kind != "String":
            ctype = c_types[self.fmi_type]
            self.offset = memory.allocate(ctypes.sizeof(ctype) * self.count)
            self.values = memory.array(ctype, self.count, self.offset)


class IsolatedSlave(Slave):
    """One FMU in a worker process of its own (the lifecycle of ``Slave``); see the module docstring.

    ``python``: the interpreter of the worker (default: the master's). ``step_timeout_s``: the wall time one
    call may take (None: no limit). ``should_stop``: polled while waiting; True raises ``KeyboardInterrupt``.
    """

    steps_concurrently = True

    def __init__(self, instance: FmuInstance, *, python: str | None = None, step_timeout_s: float | None = None,
                 should_stop: Callable[[], bool] | None = None):
        self.name = instance.name
        self.step_multiple = instance.step_multiple
        self.instance = instance
        self.variables: Mapping[str, Variable] = instance.model.variables
        self.can_save_state = instance.model.can_get_and_set_state
        self.can_serialize_state = instance.model.can_get_and_set_state and instance.model.can_serialize_state
        self.python = python or sys.executable
        self._c_types = c_types_of(instance.model)
        self._calls = t.FMI3_CALL_NAMES if instance.model.is_fmi3 else t.CALL_NAMES  # FMI calls, for errors
        self._step_call = self._calls["step"]
        self.step_timeout_s = step_timeout_s
        self.time_s = 0.0
        self.worker: dict[str, object] = {}  # pid, executable and version of the worker, once it answered
        self._should_stop = should_stop or (lambda: False)
        self._memory = t.SharedMemory()
        self._times = self._memory.times
        self._dirty = self._memory.dirty
        self._ports: list[SharedPort] = []
        self._every_step_strings: list[SharedPort] = []
        self._strings_set: dict[int, SharedPort] = {}
        self._fresh = False  # the every-step ports hold the FMU's current values
        self._owed: list[str] = []  # the calls whose answers have not been read yet, in order
        self._save_ahead = b""  # a save into a kept state, sent ahead of the next command (save_state)
        self._step_start_s = 0.0
        self._deadline: float | None = None
        self._process: subprocess.Popen | _ForkedWorker | None = None
        self._ended_how: str | None = None  # how the worker process ended, once it has
        self._state = "created"
        self._scratch = Path(tempfile.mkdtemp(prefix=f"spacecosim-{self.name}-"))
        self._output = open(self._scratch / "worker-output.txt", "w+b")  # noqa: SIM115 (closed in close)
        self._output_reported = False  # an error quoted it: not printed again at close

    @property
    def ended(self) -> bool:
        return self._state == "ended"

    # ------------------------------------------------------------------ set-up
    def instantiate(self) -> None:
        """Start the worker and ask it to load and instantiate the FMU (answered at the next call)."""
        command_read, self._command_fd = os.pipe()
        self._reply_fd, reply_write = os.pipe()
        try:
            if self.python == sys.executable and _fork_is_safe():
                self._process = self._fork(command_read, reply_write)
            else:
                environment = dict(os.environ)
                environment["PYTHONPATH"] = os.pathsep.join(
                    filter(None, [str(REPOSITORY), environment.get("PYTHONPATH", "")]))
                self._process = subprocess.Popen(
                    [self.python, "-m", "orchestrator.slaves.worker", str(command_read), str(reply_write),
                     str(self._memory.fd), str(os.getpid())],
                    pass_fds=(command_read, reply_write, self._memory.fd), stdin=subprocess.DEVNULL,
                    stdout=self._output, stderr=subprocess.STDOUT, env=environment)
        except OSError as exc:
            self._state = "failed"
            raise FmuProcessError(self.name, self._calls["instantiate"], self.time_s,
                                  f"could not be started ({self.python}: {exc.strerror or exc})") from None
        finally:
            os.close(command_read)
            os.close(reply_write)
        self._poller = select.poll()
        self._poller.register(self._reply_fd, select.POLLIN)
        self._state = "instantiated"
        self._send(t.frame(t.CALL, ("instantiate", (self.instance, str(self._scratch)))), self._calls["instantiate"])

    def _fork(self, command_read: int, reply_write: int) -> _ForkedWorker:
        """The worker as a child forked from this process (see ``_fork_is_safe``)."""
        master_pid = os.getpid()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            try:
                from .worker import serve_forked

                serve_forked(command_read, reply_write, self._memory.fd, master_pid, self._output.fileno())
            finally:
                os._exit(1)
        return _ForkedWorker(pid)

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Set up the experiment; waits for it and for the instantiation (which overlaps the other FMUs')."""
        self.time_s = start_s
        self._send(t.frame(t.CALL, ("initialize", (dict(parameters), start_s, stop_s))), self._calls["initialize"])
        self._state = "stepping"
        self._collect()

    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, SharedPort]:
        """Ports whose values live in shared memory; ``every_step`` ones come back with every step's answer."""
        ports = {}
        for fmi_type, members in variables_by_type(self.variables, names).items():
            port = SharedPort(fmi_type, members, len(self._ports), every_step, self._memory, self._c_types)
            if port.index >= t.MAX_PORTS:
                raise ValueError(f"more than {t.MAX_PORTS} ports for FMU {self.name}")
            self._ports.append(port)
            if every_step:
                self._fresh = False  # the new port holds nothing yet
                if port.kind == "String":
                    self._every_step_strings.append(port)
            self._send(t.frame(t.CALL, ("port", (port.index, port.fmi_type, port.names, port.offset, every_step))),
                       self._calls["port"])
            ports[fmi_type] = port
        return ports

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:
        self._fresh = False
        call = self._calls["set_values"]  # fmi2Set* or fmi3Set*, for errors
        self._call("set_values", dict(values), why, name=f"{call} ({why})" if why else call)

    def get_values(self, names: Sequence[str]) -> dict[str, Value]:
        return self._call("get_values", list(names))

    # ------------------------------------------------------------------ the stepping loop
    def do_step(self, time_s: float, step_s: float) -> bool:
        self.start_step(time_s, step_s)
        return self.finish_step()

    def start_step(self, time_s: float, step_s: float) -> None:
        if self._owed:
            self._collect()
        times = self._times
        times[0] = time_s
        times[1] = step_s
        self._step_start_s = time_s
        if self._strings_set or self._ended_how is not None or self.step_timeout_s is not None:
            self._send(self._strings_frame() + t.STEP if self._strings_set else t.STEP, self._step_call)
            return
        ahead = self._save_ahead
        if ahead:  # a rollback's save goes with the step: one write, no round trip of its own
            self._save_ahead = b""
            self._owed.append(self._calls["save_state"])
        self._owed.append(self._step_call)  # the common case, in short: one byte, no time limit
        try:
            os.write(self._command_fd, ahead + t.STEP if ahead else t.STEP)
        except BrokenPipeError:
            raise self._died(self._owed[0]) from None

    def finish_step(self) -> bool:
        if len(self._owed) > 1:  # the answer to a save sent ahead of the step comes first
            op, payload = self._receive()
            if op is t.FAILED:
                with contextlib.suppress(FmuError):  # the step's own answer (the save's error is the one)
                    self._collect()
                raise self._failure(payload)
        if self._deadline is None and self._poller.poll(POLL_MS) and not self._every_step_strings:
            op = os.read(self._reply_fd, 1)  # the common case, in short: answered within POLL_S, OK
            if op == t.OK and len(self._owed) == 1:
                self._owed.pop()
                self._fresh = True
                self.time_s = self._step_start_s + self._times[1]
                return True
            op, payload = self._received(op)
        else:
            op, payload = self._receive()
        if op is t.OK:
            self._fresh = True
            self.time_s = self._step_start_s + self._times[1]
            if self._every_step_strings:
                self._take_strings(self._every_step_strings, payload)
            return True
        if op is t.ENDED:
            self._state = "ended"
            self._fresh = True
            if self._every_step_strings:
                self._take_strings(self._every_step_strings, payload)
            return False
        raise self._failure(payload)

    def get(self, port: SharedPort) -> None:
        if port.every_step and self._fresh:
            return  # the step's answer brought it
        if self._owed:
            self._collect()
        if port.every_step:
            self._send(self._strings_frame() + t.REFRESH if self._strings_set else t.REFRESH,
                       f"{self._calls['get']}{port.fmi_type}")
            ports = self._every_step_strings
        else:
            self._send((self._strings_frame() if self._strings_set else b"") + t.GET + t.port_index(port.index),
                       f"{self._calls['get']}{port.fmi_type}")
            ports = [port] if port.kind == "String" else []
        op, payload = self._receive()
        if op is not t.OK:
            raise self._failure(payload)
        if port.every_step:
            self._fresh = True
        if ports:
            self._take_strings(ports, payload)

    def set(self, port: SharedPort) -> None:
        self._dirty[port.index] = 1
        self._fresh = False
        if port.kind == "String":
            self._strings_set[port.index] = port

    # ------------------------------------------------------------------ state (kept in the worker)
    def save_state(self, into: _WorkerState | None = None) -> _WorkerState:
        """fmi2GetFMUstate (fmi3GetFMUState) in the worker; the handle names the state the worker keeps.

        Saving into a kept state (``into``, what a rollback does before every step) is sent ahead of the next
        command, in the same write (the worker serves commands in order, so it saves before it steps); its
        answer is read with that command's, and an error is raised there, naming the save."""
        if not self.can_save_state:
            raise self._no_state(self._calls["save_state"])
        if into is not None and self._ended_how is None and not self._save_ahead:
            self._save_ahead = t.SAVE + t.state_key(into.key)
            into.time_s, into.phase = self.time_s, self._state
            return into
        key, time_s, phase = self._call("save_state", None if into is None else into.key)
        return _WorkerState(key, time_s, phase)

    def restore_state(self, state: _WorkerState) -> None:
        self._call("restore_state", state.key)
        self.time_s, self._state, self._fresh = state.time_s, state.phase, False

    def release_state(self, state: _WorkerState) -> None:
        if self._process is not None and self._ended_how is None and self._state != "closed":
            self._call("release_state", state.key)

    def serialize_state(self, state: _WorkerState) -> bytes:
        if not self.can_serialize_state:
            raise self._no_state(self._calls["serialize_state"])
        return self._call("serialize_state", state.key)

    def deserialize_state(self, data: bytes) -> _WorkerState:
        key, time_s, phase = self._call("deserialize_state", bytes(data))
        return _WorkerState(key, time_s, phase)

    # ------------------------------------------------------------------ the end
    def terminate(self) -> None:
        """fmi2Terminate in the worker (whose FMU slave knows whether its FMU may still be terminated)."""
        if self._state not in ("created", "terminated", "closed") and self._settled():
            self._state = "terminated"
            self._call("terminate", timeout_s=self._closing_timeout(), interruptible=False)

    def close(self) -> None:
        """Free the FMU and end the worker (killed if it does not answer in time); release everything."""
        if self._state == "closed":
            return
        freed = False
        try:
            if self._process is not None and self._settled():
                with contextlib.suppress(FmuError):
                    self._call("close", timeout_s=self._closing_timeout(), interruptible=False)
                    freed = True
        finally:
            self._state = "closed"
            self._end_process(EXIT_WAIT_S if freed else 0.0)  # a worker that did not free its FMU is killed now
            for fd in (getattr(self, "_command_fd", None), getattr(self, "_reply_fd", None)):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._forward_output()
            self._memory.close()
            shutil.rmtree(self._scratch, ignore_errors=True)

    # ------------------------------------------------------------------ the channel
    def _send(self, data: bytes, call: str) -> None:
        """Write one command (after a save sent ahead of it) and note the answers it is owed (with the deadline
        of the first when there is a time limit)."""
        if self._ended_how is not None:
            raise FmuProcessError(self.name, call, self.time_s, self._ended_how, self._log_tail())
        if self.step_timeout_s is not None and not self._owed:
            self._deadline = time.monotonic() + self._limit(self._calls["save_state"] if self._save_ahead else call)
        if self._save_ahead:
            data, self._save_ahead = self._save_ahead + data, b""
            self._owed.append(self._calls["save_state"])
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
                self._end_process(0.0, f"was killed by the master after {limit:g} s (step_timeout)")
                self._state = "failed"
                raise FmuProcessError(self.name, call, self._call_time(call), self._ended_how,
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
        if op == t.RESULT and call == self._calls["instantiate"]:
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
        """A slow call: flush, send, wait for its answer (and those owed before it)."""
        if self._owed:
            self._collect(interruptible=interruptible, timeout_s=timeout_s)
        data = (self._strings_frame() if self._strings_set else b"") + t.frame(t.CALL, (method, args))
        self._send(data, name or self._calls[method])
        return self._collect(interruptible=interruptible, timeout_s=timeout_s)

    def _strings_frame(self) -> bytes:
        values = {index: list(port.values) for index, port in self._strings_set.items()}
        self._strings_set.clear()
        return t.frame(t.STRINGS, values)

    def _take_strings(self, ports: Sequence[SharedPort], overflow: object) -> None:
        count = sum(port.count for port in ports)
        values = overflow if overflow is not None else self._memory.read_strings(count)
        position = 0
        for port in ports:
            port.values[:] = values[position:position + port.count]
            position += port.count

    # ------------------------------------------------------------------ faults
    def _failure(self, payload: object) -> FmuError:
        """The worker's FmuError, raised here."""
        fmu, call, time_s, status, log_tail = payload
        if status == "Fatal" or self._state in ("stepping", "ended"):
            self._state = "failed"
        return FmuError(fmu, call, time_s, status, log_tail)

    def _died(self, call: str) -> FmuProcessError:
        """The worker ended without answering: how it ended, and the tail of its log and output."""
        self._end_process(EXIT_WAIT_S)
        self._state = "failed"
        how = self._ended_how or "ended"
        if not self.worker and self.python != sys.executable:
            how += f" before it served a call (the interpreter {self.python} needs fmpy and the FMU's own packages)"
        return FmuProcessError(self.name, call, self._call_time(call), how, self._log_tail(),
                               exit_code=self._process.returncode if self._process is not None else None)

    def _call_time(self, call: str) -> float:
        return self._step_start_s if call == self._step_call else self.time_s

    def _log_tail(self) -> list[str]:
        """The FMU's last log lines, then the last lines the worker printed (e.g. faulthandler's report of a
        crash: its kind and the FMU's frames, without the worker's own)."""
        lines = self._memory.read_log()
        with contextlib.suppress(OSError, ValueError):
            self._output.flush()
            self._output.seek(0)
            printed = _quoted_output(self._output.read().decode("utf-8", "replace"))
            lines += [f"[output] {line}" for line in printed[-OUTPUT_TAIL_LINES:]]
            self._output_reported = True
        return lines

    def _settled(self) -> bool:
        """Wait briefly for owed answers (a step still running when another FMU failed or the user stopped);
        True when the worker can take a call, False when it is gone (it is killed if it does not answer)."""
        if self._ended_how is not None or self._process is None:
            return False
        if self._owed:
            try:
                self._collect(interruptible=False, timeout_s=INTERRUPT_GRACE_S)
            except FmuProcessError:
                return False
            except FmuError:
                pass
        return self._ended_how is None

    def _closing_timeout(self) -> float:
        if self._should_stop():
            return INTERRUPT_GRACE_S
        return self.step_timeout_s if self.step_timeout_s is not None else CLOSE_TIMEOUT_S

    def _end_process(self, wait_s: float, killed: str | None = None) -> None:
        """Wait up to ``wait_s`` for the worker to exit, then kill it; note how it ended (``killed``: why the
        master kills it, when it does)."""
        process = self._process
        if process is None or self._ended_how is not None:
            return
        try:
            process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            if killed is not None:
                self._ended_how = killed
                return
        code = process.returncode
        if code < 0:
            name = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
            self._ended_how = f"was killed by {name} ({signal.strsignal(-code) or 'signal'})"
            if -code == signal.SIGKILL:
                self._ended_how += ", from outside or by the kernel when memory ran out"
        else:
            self._ended_how = f"exited with code {code}"

    def _forward_output(self) -> None:
        """What the worker printed goes to the master's standard error (as an FMU in the master's process would)."""
        with contextlib.suppress(OSError, ValueError):
            self._output.flush()
            self._output.seek(0)
            printed = self._output.read()
            self._output.close()
            if printed.strip() and not self._output_reported:
                sys.stderr.write(printed.decode("utf-8", "replace"))


class _WorkerState:
    """A saved FMU state that the worker keeps (``key``), with the slave's time and phase at that point."""

    __slots__ = ("key", "time_s", "phase")

    def __init__(self, key: int, time_s: float, phase: str):
        self.key, self.time_s, self.phase = key, time_s, phase


def _fork_is_safe() -> bool:
    """A worker of the master's own interpreter is forked from the master (it starts in milliseconds, with
    fmpy imported) when that is safe: only one thread (a fork copies the calling thread alone, and a lock
    another one holds would stay locked in the child) and no FMU loaded here yet (its embedded state would be
    copied too). Otherwise it is started as a fresh interpreter (``python -m orchestrator.slaves.worker``)."""
    return hasattr(os, "fork") and threading.active_count() == 1 and not internals.fmus_were_loaded()


class _ForkedWorker:
    """What the slave needs of ``subprocess.Popen`` for a forked worker: pid, wait, kill, returncode."""

    def __init__(self, pid: int):
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        pause = 0.0005
        while self.poll() is None:
            if end is not None and time.monotonic() >= end:
                raise subprocess.TimeoutExpired("worker", timeout)
            time.sleep(pause)
            pause = min(pause * 2, 0.05)
        return self.returncode

    def kill(self) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)


def _quoted_output(text: str) -> list[str]:
    """The lines of a worker's output worth quoting in an error: a Python traceback reduced to its exception,
    faulthandler's report of a crash to its kind and the FMU's own frames (not the worker's)."""
    quoted, in_traceback = [], False
    for line in text.splitlines():
        if line.startswith("Traceback (most recent call last):"):
            in_traceback = True
            continue
        if in_traceback and line[:1].isspace():
            continue
        in_traceback = False
        line = line.strip()
        if (line and str(REPOSITORY / "orchestrator") not in line and "<frozen " not in line
                and not line.startswith(("Current thread ", "Thread 0x", "Extension modules:"))):
            quoted.append(line)
    return quoted
