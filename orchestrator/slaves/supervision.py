"""Process supervision of an isolated FMU: its worker process started, its output kept, its end noted.

A worker of the master's own interpreter is forked from the master when that is safe (one thread, no FMU loaded
in the master: ``fork_is_safe``): it starts in milliseconds with fmpy imported. A master with threads, or one
that loaded an FMU, has its workers forked by its fork server (orchestrator/slaves/forkserver.py), as fast after
the server's own start. Otherwise (another ``python``, no fork server to be had) it is a fresh interpreter running
``python -m orchestrator.slaves.worker`` with this repository on its ``PYTHONPATH``.

What the worker prints (faulthandler's report of a crash, a traceback) goes to
a file of its own, quoted in errors (``output_lines``) and otherwise copied to the master's standard error when
the worker is closed. The worker never outlives the master (orchestrator/slaves/worker.py). The channel to the
worker is orchestrator/slaves/channel.py's.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from .. import internals
from ..paths import REPO_ROOT
from ..processes import PolledProcess, interpreter_environment
from .forkserver import ServedWorker, WorkerForkServer

EXIT_WAIT_S = 5.0  # a worker that closed, or whose pipe ended, has this long to exit before it is killed
OUTPUT_TAIL_LINES = 12


class WorkerProcess:
    """The worker process of one isolated FMU (``name``), of the interpreter ``python``: ``start``, ``end``
    (waited for, then killed), ``ended_how`` (None while it runs), its output, and a scratch folder (``scratch``:
    where the FMU is unpacked) removed at ``close``."""

    def __init__(self, name: str, python: str):
        self.python = python
        self.process: subprocess.Popen | _ForkedWorker | ServedWorker | None = None
        self.ended_how: str | None = None  # how the worker process ended, once it has
        self.scratch = Path(tempfile.mkdtemp(prefix=f"spacecosim-{name}-"))
        self._output = open(self.scratch / "worker-output.txt", "w+b")  # noqa: SIM115 (closed in close)
        self._output_reported = False  # an error quoted it: not printed again at close

    @property
    def exit_code(self) -> int | None:
        """Its status as ``subprocess`` gives it (negative: the signal), once it ended."""
        return self.process.returncode if self.process is not None else None

    def start(self, command_read: int, reply_write: int, memory_fd: int, fmu: str = "") -> None:
        """Start the worker on the pipe ends it keeps and the shared memory (for the FMU file ``fmu``, whose
        requirements the fork server imports first); ``OSError`` when it cannot be."""
        if self.python == sys.executable and hasattr(os, "fork"):
            if fork_is_safe():
                self.process = self._fork(command_read, reply_write, memory_fd)
                return
            server = WorkerForkServer.of_this_process()
            if server is not None:
                self.process = server.spawn(command_read, reply_write, memory_fd, self._output.fileno(), fmu)
                return
        self.process = subprocess.Popen(
            [self.python, "-m", "orchestrator.slaves.worker", str(command_read), str(reply_write), str(memory_fd),
             str(os.getpid())],
            pass_fds=(command_read, reply_write, memory_fd), stdin=subprocess.DEVNULL,
            stdout=self._output, stderr=subprocess.STDOUT, env=interpreter_environment())

    def _fork(self, command_read: int, reply_write: int, memory_fd: int) -> _ForkedWorker:
        """The worker as a child forked from this process (see ``fork_is_safe``)."""
        master_pid = os.getpid()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            try:
                from .worker import serve_forked

                serve_forked(command_read, reply_write, memory_fd, master_pid, self._output.fileno())
            finally:
                os._exit(1)
        return _ForkedWorker(pid)

    def end(self, wait_s: float, killed: str | None = None) -> None:
        """Wait up to ``wait_s`` for the worker to exit, then kill it; note how it ended (``killed``: why the
        master kills it, when it does)."""
        process = self.process
        if process is None or self.ended_how is not None:
            return
        try:
            process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            if killed is not None:
                self.ended_how = killed
                return
        code = process.returncode
        if code < 0:
            name = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
            self.ended_how = f"was killed by {name} ({signal.strsignal(-code) or 'signal'})"
            if -code == signal.SIGKILL:
                self.ended_how += ", from outside or by the kernel when memory ran out"
        else:
            self.ended_how = f"exited with code {code}"

    def output_lines(self) -> list[str]:
        """The last lines the worker printed worth quoting in an error (``[output] …``: e.g. faulthandler's
        report of a crash, its kind and the FMU's frames, without the worker's own); not printed again later."""
        with contextlib.suppress(OSError, ValueError):
            self._output.flush()
            self._output.seek(0)
            printed = _quoted_output(self._output.read().decode("utf-8", "replace"))
            self._output_reported = True
            return [f"[output] {line}" for line in printed[-OUTPUT_TAIL_LINES:]]
        return []

    def close(self) -> None:
        """What the worker printed goes to the master's standard error (as an FMU in the master's process would),
        unless an error quoted it; the scratch folder is removed."""
        with contextlib.suppress(OSError, ValueError):
            self._output.flush()
            self._output.seek(0)
            printed = self._output.read()
            self._output.close()
            if printed.strip() and not self._output_reported:
                sys.stderr.write(printed.decode("utf-8", "replace"))
        shutil.rmtree(self.scratch, ignore_errors=True)


def fork_is_safe() -> bool:
    """A worker of the master's own interpreter is forked from the master (it starts in milliseconds, with
    fmpy imported) when that is safe: only one thread (a fork copies the calling thread alone, and a lock
    another one holds would stay locked in the child) and no FMU loaded here yet (its embedded state would be
    copied too). Otherwise the fork server forks it (orchestrator/slaves/forkserver.py), or it is started as a
    fresh interpreter (``python -m orchestrator.slaves.worker``) where there is none."""
    return hasattr(os, "fork") and threading.active_count() == 1 and not internals.fmus_were_loaded()


class _ForkedWorker(PolledProcess):
    """What the supervision needs of ``subprocess.Popen`` for a worker forked from here: its own child."""

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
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
        if (line and str(REPO_ROOT / "orchestrator") not in line and "<frozen " not in line
                and not line.startswith(("Current thread ", "Thread 0x", "Extension modules:"))):
            quoted.append(line)
    return quoted
