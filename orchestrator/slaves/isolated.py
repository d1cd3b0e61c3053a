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

This module is the slave adapter (the ``Slave`` interface over the channel); the channel client is
orchestrator/slaves/channel.py's ``WorkerChannel``, the worker process's start, end and output
orchestrator/slaves/supervision.py's ``WorkerProcess``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Callable, Mapping, Sequence

from ..errors import FmuError, FmuProcessError
from ..model import FmuInstance, Value, Variable
from . import transport as t
from .base import Port, Slave, fmi_of, variables_by_type
from .channel import INTERRUPT_GRACE_S, POLL_MS, WorkerChannel
from .fmi import values_call
from .supervision import EXIT_WAIT_S, WorkerProcess

CLOSE_TIMEOUT_S = 30.0  # fmi2Terminate / fmi2FreeInstance without a step_timeout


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


class IsolatedSlave(WorkerChannel, Slave):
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
        self.fmi = fmi_of(instance.model)  # the FMU's FMI version: its C types and call names
        self._step_call = self.fmi.calls["step"]
        self.step_timeout_s = step_timeout_s
        self.time_s = 0.0
        self.worker: dict[str, object] = {}  # pid, executable and version of the worker, once it answered
        self._should_stop = should_stop or (lambda: False)
        self._memory = t.SharedMemory()
        self._times = self._memory.times
        self._dirty = self._memory.dirty
        self._ports: list[SharedPort] = []
        self._every_step_strings: list[SharedPort] = []
        self._fresh = False  # the every-step ports hold the FMU's current values
        self._worker = WorkerProcess(self.name, self.python)
        self._init_channel()
        self._state = "created"

    @property
    def ended(self) -> bool:
        return self._state == "ended"

    # ------------------------------------------------------------------ set-up
    def instantiate(self) -> None:
        """Start the worker and ask it to load and instantiate the FMU (answered at the next call)."""
        command_read, reply_write = self._open_pipes()
        try:
            self._worker.start(command_read, reply_write, self._memory.fd, str(self.instance.model.path))
        except OSError as exc:
            self._state = "failed"
            raise FmuProcessError(self.name, self.fmi.calls["instantiate"], self.time_s,
                                  f"could not be started ({self.python}: {exc.strerror or exc})") from None
        finally:
            os.close(command_read)
            os.close(reply_write)
        self._state = "instantiated"
        self._send(t.frame(t.CALL, ("instantiate", (self.instance, str(self._worker.scratch)))),
                   self.fmi.calls["instantiate"])

    def initialize(self, parameters: Mapping[str, Value], start_s: float, stop_s: float | None) -> None:
        """Set up the experiment; waits for it and for the instantiation (which overlaps the other FMUs')."""
        self.time_s = start_s
        self._send(t.frame(t.CALL, ("initialize", (dict(parameters), start_s, stop_s))), self.fmi.calls["initialize"])
        self._state = "stepping"
        self._collect()

    def port(self, names: Sequence[str], *, every_step: bool = False) -> dict[str, SharedPort]:
        """Ports whose values live in shared memory; ``every_step`` ones come back with every step's answer."""
        ports = {}
        for fmi_type, members in variables_by_type(self.variables, names).items():
            port = SharedPort(fmi_type, members, len(self._ports), every_step, self._memory, self.fmi.c_types)
            if port.index >= t.MAX_PORTS:
                raise ValueError(f"more than {t.MAX_PORTS} ports for FMU {self.name}")
            self._ports.append(port)
            if every_step:
                self._fresh = False  # the new port holds nothing yet
                if port.kind == "String":
                    self._every_step_strings.append(port)
            self._send(t.frame(t.CALL, ("port", (port.index, port.fmi_type, port.names, port.offset, every_step))),
                       self.fmi.calls["port"])
            ports[fmi_type] = port
        return ports

    def set_values(self, values: Mapping[str, Value], why: str = "") -> None:
        """The worker's slave sets them (its error names the call as in the master's process: ``values_call``);
        should the worker die meanwhile, the error names every set call the values need."""
        self._fresh = False
        by_type = variables_by_type(self.variables, list(values))
        call = "/".join(self.fmi.set_call(fmi_type) for fmi_type in by_type)  # fmi2SetReal/fmi2SetInteger
        self._call("set_values", dict(values), why, name=values_call(call, list(values), why))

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
        if self._strings_set or self._worker.ended_how is not None or self.step_timeout_s is not None:
            self._send(self._strings_frame() + t.STEP if self._strings_set else t.STEP, self._step_call)
            return
        ahead = self._save_ahead
        if ahead:  # a rollback's save goes with the step: one write, no round trip of its own
            self._save_ahead = b""
            self._owed.append(self.fmi.calls["save_state"])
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
                       self.fmi.get_call(port.fmi_type))
            ports = self._every_step_strings
        else:
            self._send((self._strings_frame() if self._strings_set else b"") + t.GET + t.port_index(port.index),
                       self.fmi.get_call(port.fmi_type))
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
            raise self._no_state(self.fmi.calls["save_state"])
        if into is not None and self._worker.ended_how is None and not self._save_ahead:
            self._save_ahead = t.SAVE + t.state_key(into.key)
            into.time_s, into.phase = self.time_s, self._state
            return into
        key, time_s, phase = self._call("save_state", None if into is None else into.key)
        return _WorkerState(key, time_s, phase)

    def restore_state(self, state: _WorkerState) -> None:
        self._call("restore_state", state.key)
        self.time_s, self._state, self._fresh = state.time_s, state.phase, False

    def release_state(self, state: _WorkerState) -> None:
        if self._worker.process is not None and self._worker.ended_how is None and self._state != "closed":
            self._call("release_state", state.key)

    def serialize_state(self, state: _WorkerState) -> bytes:
        if not self.can_serialize_state:
            raise self._no_state(self.fmi.calls["serialize_state"])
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
            if self._worker.process is not None and self._settled():
                with contextlib.suppress(FmuError):
                    self._call("close", timeout_s=self._closing_timeout(), interruptible=False)
                    freed = True
        finally:
            self._state = "closed"
            self._worker.end(EXIT_WAIT_S if freed else 0.0)  # a worker that did not free its FMU is killed now
            self._close_channel()
            self._worker.close()
            self._memory.close()

    def _closing_timeout(self) -> float:
        if self._should_stop():
            return INTERRUPT_GRACE_S
        return self.step_timeout_s if self.step_timeout_s is not None else CLOSE_TIMEOUT_S


class _WorkerState:
    """A saved FMU state that the worker keeps (``key``), with the slave's time and phase at that point."""

    __slots__ = ("key", "time_s", "phase")

    def __init__(self, key: int, time_s: float, phase: str):
        self.key, self.time_s, self.phase = key, time_s, phase
