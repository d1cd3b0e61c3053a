"""The worker process of an isolated FMU: ``python -m orchestrator.slaves.worker CMD_FD REPLY_FD SHM_FD PID``.

Started and owned by the master's ``IsolatedSlave`` (orchestrator/slaves/isolated.py), it hosts one FMU with
the slave the master would host it with, ``FmuSlave`` for FMI 2.0 or ``Fmu3Slave`` for FMI 3.0
(``fmu_slave_class``: so FMI statuses become ``FmuError`` exactly as in the master, with the same call names,
and the FMU's log is captured the same way) and serves the master's calls over the channel of
orchestrator/slaves/transport.py until the master closes it or goes away.

It may run in another Python interpreter than the master (``[fmus.NAME] python``): it needs fmpy, the FMU's
own dependencies and this repository on its path (the master puts the repository on ``PYTHONPATH``), and it
imports little beyond them.

It never outlives the master: the kernel kills it when the master dies (``PR_SET_PDEATHSIG``, Linux), and it
ends when the command pipe reaches end of file. It ignores SIGINT and SIGTERM: a terminal's Ctrl-C reaches
the whole process group, and it is the master that decides how its FMUs end (docs/orchestrator.md). A crash of
the FMU prints the Python stack through ``faulthandler`` to the worker's output, which the master reads.
"""

from __future__ import annotations

import contextlib
import faulthandler
import gc
import os
import signal
import sys
import traceback
from typing import NoReturn

from ..processes import die_with_parent

# Set-up calls the master sends without waiting for their answer: they never flush the ports it has set (it
# may set a port while they are still queued; the next call it waits for, sent after the set, flushes it).
PIPELINED = ("instantiate", "initialize", "port")


class _Worker:
    """The FMU and its ports, serving one command at a time."""

    def __init__(self, command_fd: int, reply_fd: int, shm_fd: int):
        from . import transport
        from .fmi import FMI2

        self.t = transport
        self.command_fd, self.reply_fd = command_fd, reply_fd
        self.memory = transport.SharedMemory(shm_fd)
        self.slave = None
        self.name = "?"  # the FMU instance's, once the master has named it
        self.ports: list = []  # by index, as the master numbered them
        self.every_step: list = []  # the ports the master reads after every step
        self.every_step_strings: list = []
        self.string_count = 0
        self.states: dict[int, object] = {}  # saved FMU states, by the number the master knows them by
        self.fmi = FMI2  # the FMU's FMI version (its call names, for errors), once the master has named the FMU

    # ------------------------------------------------------------------ the loop
    def serve(self) -> None:
        from ..errors import FmuError

        t, read = self.t, os.read
        fd = self.command_fd
        while True:
            op = read(fd, 1)
            if not op:
                return  # the master has gone
            method = None
            try:
                if op == t.STEP:
                    answer = self.step()
                    if len(answer) == 1:
                        os.write(self.reply_fd, answer)  # the common case: one byte is never written in part
                    else:
                        self.reply(answer)
                elif op == t.SAVE:
                    method = "save_state"
                    key = t.read_state_key(fd)
                    self.flush()  # as every call but the pipelined set-up calls
                    self.call_save_state(key)
                    os.write(self.reply_fd, t.OK)
                elif op == t.STRINGS:
                    self.take_strings(t.read_payload(fd))
                elif op == t.GET:
                    port = self.ports[t.read_port_index(fd)]
                    self.flush()
                    self.slave.get(port)
                    self.reply(self.strings_of([port] if port.kind == "String" else [], t.OK))
                elif op == t.REFRESH:
                    self.flush()
                    for port in self.every_step:
                        self.slave.get(port)
                    self.reply(self.strings_of(self.every_step_strings, t.OK))
                elif op == t.CALL:
                    method, args = t.read_payload(fd)
                    if method not in PIPELINED:
                        self.flush()
                    result = getattr(self, f"call_{method}")(*args)
                    self.reply(t.frame(t.RESULT, result))
                    if method == "close":
                        return
                else:
                    raise RuntimeError(f"unknown command {op!r}")
            except FmuError as exc:
                self.reply(t.frame(t.FAILED, (exc.fmu, exc.call, exc.time_s, exc.status, exc.log_tail)))
            except Exception as exc:  # noqa: BLE001 - reported to the master as this FMU's error
                name = self.slave.name if self.slave is not None else self.name
                time_s = self.slave.time_s if self.slave is not None else 0.0
                log = list(self.slave.log) if self.slave is not None else []
                calls = self.fmi.calls
                call = calls.get(method) or calls["step" if op == t.STEP else "get_values"]
                self.reply(t.frame(t.FAILED, (name, call, time_s, "Error",
                                              [*log, f"[worker] {type(exc).__name__}: {exc}"])))

    def reply(self, data: bytes) -> None:
        self.t.write_all(self.reply_fd, data)

    # ------------------------------------------------------------------ the stepping loop
    def step(self) -> bytes:
        slave, dirty = self.slave, self.memory.dirty
        for index, port in enumerate(self.ports):  # flush, in short
            if dirty[index]:
                dirty[index] = 0
                slave.set(port)
        times = self.memory.times
        alive = slave.do_step(times[0], times[1])
        get = slave.get
        for port in self.every_step:
            get(port)
        if self.every_step_strings:
            return self.strings_of(self.every_step_strings, self.t.OK if alive else self.t.ENDED)
        return self.t.OK if alive else self.t.ENDED

    def flush(self) -> None:
        """Set the ports the master changed since its last call, in port order: every call but the pipelined
        set-up calls flushes first, so the FMU sees the master's calls in their order."""
        dirty = self.memory.dirty
        for index, port in enumerate(self.ports):
            if dirty[index]:
                dirty[index] = 0
                self.slave.set(port)

    def strings_of(self, ports: list, status: bytes) -> bytes:
        """``status`` with the String values of ``ports`` in the string area (or after it, when too long)."""
        if not ports:
            return status
        values = [value for port in ports for value in port.values]
        if self.memory.write_strings(values):
            return status
        overflow = self.t.OVERFLOW if status == self.t.OK else self.t.OVERFLOW_ENDED
        return self.t.frame(overflow, values)

    def take_strings(self, values: dict[int, list]) -> None:
        for index, strings in values.items():
            port = self.ports[index]
            for i, value in enumerate(strings):
                port.values[i] = value

    # ------------------------------------------------------------------ slow calls
    def call_instantiate(self, instance, unzip_root: str) -> dict:
        from pathlib import Path

        from .fmi import fmi_version
        from .fmu import LOG_TAIL_LINES
        from .inprocess import fmu_slave_class

        self.fmi = fmi_version(instance.model.is_fmi3)
        log = self.t.SharedLog(self.memory, LOG_TAIL_LINES)
        self.name = instance.name  # for an error before the slave exists
        self.slave = fmu_slave_class(instance.model)(instance, Path(unzip_root), log=log)
        self.slave.instantiate()
        return self.t.python_identity()

    def call_initialize(self, parameters, start_s: float, stop_s: float | None) -> None:
        self.slave.initialize(parameters, start_s, stop_s)

    def call_port(self, index: int, fmi_type: str, names: tuple[str, ...], offset: int, every_step: bool) -> None:
        from .base import Port

        c_types = self.slave.c_types
        port = Port(fmi_type, [self.slave.variables[name] for name in names], c_types)
        if offset >= 0:
            port.values = self.memory.array(c_types[port.fmi_type], port.count, offset)
        self.slave.bind(port)
        assert index == len(self.ports)
        self.ports.append(port)
        if every_step:
            self.every_step.append(port)
            if port.kind == "String":
                self.every_step_strings.append(port)

    def call_set_values(self, values, why: str) -> None:
        self.slave.set_values(values, why)

    def call_get_values(self, names) -> dict:
        return self.slave.get_values(names)

    def call_save_state(self, into: int | None) -> tuple[int, float, str]:
        key = into if into is not None else max(self.states, default=0) + 1
        self.states[key] = self.slave.save_state(self.states.get(key))
        return key, self.slave.time_s, self.slave._state

    def call_restore_state(self, key: int) -> None:
        self.slave.restore_state(self.states[key])

    def call_release_state(self, key: int) -> None:
        self.slave.release_state(self.states.pop(key))

    def call_serialize_state(self, key: int) -> bytes:
        return self.slave.serialize_state(self.states[key])

    def call_deserialize_state(self, data: bytes) -> tuple[int, float, str]:
        key = max(self.states, default=0) + 1
        self.states[key] = state = self.slave.deserialize_state(data)
        return key, state.time_s, state.phase

    def call_terminate(self) -> None:
        self.slave.terminate()

    def call_close(self) -> None:
        if self.slave is not None:
            self.slave.close()


def main(argv: list[str] | None = None) -> NoReturn:
    """Serve the master until it closes this worker or goes away; then end the process at once."""
    command_fd, reply_fd, shm_fd, master_pid = (int(arg) for arg in (argv or sys.argv[1:])[:4])
    _serve(command_fd, reply_fd, shm_fd, master_pid)


def serve_forked(command_fd: int, reply_fd: int, shm_fd: int, master_pid: int, output_fd: int) -> NoReturn:
    """The worker in a child forked from the master (same interpreter, modules already imported: it starts in
    milliseconds). It keeps only its channel and writes to ``output_fd``; the objects it inherited from the
    master are frozen, never collected (a finalizer could close a descriptor number it reuses)."""
    try:
        gc.freeze()
        os.dup2(output_fd, 1)
        os.dup2(output_fd, 2)
        keep = {0, 1, 2, command_fd, reply_fd, shm_fd}
        for fd in [int(name) for name in os.listdir("/proc/self/fd")] if os.path.isdir("/proc/self/fd") else []:
            if fd not in keep:
                with contextlib.suppress(OSError):
                    os.close(fd)
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115 (the process ends with os._exit)
        sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    except BaseException:  # noqa: BLE001 - nothing of the master's may run in this child
        os._exit(1)
    _serve(command_fd, reply_fd, shm_fd, master_pid)


def _serve(command_fd: int, reply_fd: int, shm_fd: int, master_pid: int) -> NoReturn:
    code = 1
    try:
        die_with_parent(signal.SIGKILL, master_pid)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        faulthandler.enable()
        _Worker(command_fd, reply_fd, shm_fd).serve()
        code = 0
    except BaseException:  # noqa: BLE001 - a bug of the worker: its output goes to the master's error
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)  # a pythonfmu FMU's statics may abort a normal exit (orchestrator.internals)


if __name__ == "__main__":
    main()
