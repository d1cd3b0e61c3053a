"""The workers' fork server: isolated FMUs' workers forked in milliseconds also by a master that has threads.

A worker of the master's own interpreter is forked from the master itself when that is safe (one thread, no FMU
loaded: ``supervision.fork_is_safe``). A master with threads (a notebook's kernel, a Dask worker, a pytest-xdist
worker, a master that loaded an FMU in its own process) cannot fork safely, and each of its workers used to be a
fresh interpreter: 0.3–0.5 s of CPU importing the orchestrator, fmpy and numpy, and 0.7 s more for scipy's root
finders, 0.7 s for lamberthub and numba, before the FMU is even loaded (docs/benchmarks.md, "Worker start").

Such a master starts this fork server once (``python -c '…forkserver import main; main()' FD MASTER_PID``, a fresh
interpreter with one thread that never loads an FMU) and asks it for each worker over a Unix socket: the request
carries the worker's pipe ends, shared memory and output file (``SCM_RIGHTS``), the master's working folder and
environment at that moment, and the FMU's file. Before forking, the server imports what that FMU requires of the
project's dependencies (``packaging.preloaded_modules``: names only, never an FMU's own modules, which must come
from the FMU, docs/architecture.md), once; the worker then runs ``worker.serve_forked`` as a worker forked from
the master does. The server reaps its workers and sends the master each one's exit status (as ``subprocess``
gives it: negative for a signal), which the master reads as it would a child's (``ServedWorker``); a kill goes
through the server, which kills only a worker it has not reaped, so a reused process id is never hit.

Lifetimes: each worker dies with the server (``PR_SET_PDEATHSIG``, ``worker._serve``). The server ends when the
master's end of the socket closes (at the master's exit, however it ends) or when the master is no longer its
parent (checked every second: a child of the master could hold the socket open), and kills its workers then. It
is not tied to the thread that started it (``PR_SET_PDEATHSIG`` is, on Linux), so a master's worker threads may
come and go. It ignores SIGINT and SIGTERM, as the workers do (docs/orchestrator.md). A server that cannot be
started, or that ended, is replaced at the next worker; where none can be had, workers are fresh interpreters.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import ClassVar, NoReturn

from ..processes import PolledProcess, interpreter_environment

READY_TIMEOUT_S = 120.0  # the server's own start (its imports), on a loaded machine
SPAWN_TIMEOUT_S = 300.0  # one worker's fork, after the imports its FMU requires (lamberthub and numba: seconds)
PARENT_CHECK_S = 1.0  # how often the server checks that the master is still its parent
MESSAGE_BYTES = 1 << 20  # the largest request: the master's environment
# What every worker imports: the worker's loop, fmpy's FMI 2.0 and 3.0 bindings, numpy, pythonfmu's runtime (the
# same distributions as the master's; an FMU's own modules are never imported here)
BASE = ("orchestrator.slaves.worker", "orchestrator.slaves.fmu", "orchestrator.slaves.fmu3", "fmpy.fmi2", "fmpy.fmi3",
        "numpy", "pythonfmu.fmi2slave")


class WorkerForkServer:
    """The master's side of its fork server (one per process: ``of_this_process``)."""

    _current: ClassVar[tuple[int, WorkerForkServer] | None] = None
    _starting: ClassVar[threading.Lock] = threading.Lock()

    @classmethod
    def of_this_process(cls) -> WorkerForkServer | None:
        """This process's running fork server, started now if there is none (None when it cannot be started)."""
        with cls._starting:
            current = cls._current
            if current is not None and current[0] == os.getpid() and not current[1].lost:
                return current[1]
            try:
                server = cls()
            except (OSError, TimeoutError, EOFError, pickle.UnpicklingError):
                return None
            cls._current = (os.getpid(), server)
            return server

    def __init__(self) -> None:
        self.lost = False  # its socket ended: the server is gone, and every worker it had with it
        self._lock = threading.Lock()  # one reader of the socket at a time
        self._requests = 0
        self._started: dict[int, int | str] = {}  # request number -> worker pid, or why it was not started
        self._running: set[int] = set()
        self._ended: dict[int, int] = {}  # worker pid -> exit status (negative: the signal)
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-c", "from orchestrator.slaves.forkserver import main; main()", str(theirs.fileno()),
                 str(os.getpid())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,  # a server that fails leaves fresh workers, which say why
                env=interpreter_environment())
        except BaseException:
            mine.close()
            raise
        finally:
            theirs.close()
        self._socket = mine
        try:
            ready, _, _ = select.select([mine], [], [], READY_TIMEOUT_S)
            message = pickle.loads(mine.recv(MESSAGE_BYTES)) if ready else None
            if not (isinstance(message, tuple) and message[:1] == ("ready",)):
                raise TimeoutError("the workers' fork server did not start")
            self.pid = message[1]
        except BaseException:
            self.close()
            raise

    def spawn(self, command_read: int, reply_write: int, memory_fd: int, output_fd: int, fmu: str) -> ServedWorker:
        """A worker forked by the server on these descriptors (the server gets copies), after the modules that
        the FMU file ``fmu`` requires are imported there; ``OSError`` when it cannot be."""
        with self._lock:
            self._requests += 1
            request = self._requests
            message = pickle.dumps(("spawn", request, fmu, os.getcwd(), dict(os.environ)))
            try:
                socket.send_fds(self._socket, [message], [command_read, reply_write, memory_fd, output_fd])
            except OSError:
                self._lose()
                raise
        deadline = time.monotonic() + SPAWN_TIMEOUT_S
        while request not in self._started:
            if self.lost or time.monotonic() > deadline:
                raise OSError(f"the workers' fork server (pid {self.pid}) "
                              + ("ended" if self.lost else "did not answer"))
            self.pump(0.05)
        answer = self._started.pop(request)
        if isinstance(answer, str):
            raise OSError(answer)
        return ServedWorker(self, answer)

    def pump(self, wait_s: float = 0.0) -> None:
        """Read what the server sent (waiting up to ``wait_s`` for it): started and ended workers."""
        if wait_s > 0 and not self.lost:
            with contextlib.suppress(OSError, ValueError):
                select.select([self._socket], [], [], wait_s)
        with self._lock:
            while not self.lost:
                try:
                    data = self._socket.recv(MESSAGE_BYTES, socket.MSG_DONTWAIT)
                except BlockingIOError:
                    return
                except OSError:
                    data = b""
                if not data:
                    self._lose()
                    return
                kind, *values = pickle.loads(data)
                if kind == "started":
                    request, answer = values
                    self._started[request] = answer
                    if isinstance(answer, int):
                        self._running.add(answer)
                elif kind == "ended":
                    pid, status = values
                    self._running.discard(pid)
                    self._ended[pid] = status

    def exit_status(self, pid: int) -> int | None:
        """The worker's exit status once the server reported it (then forgotten here), else None."""
        return self._ended.pop(pid, None)

    def kill(self, pid: int) -> None:
        """Ask the server to kill the worker ``pid`` (SIGKILL) unless it has already ended."""
        with self._lock:
            if not self.lost:
                with contextlib.suppress(OSError):
                    self._socket.send(pickle.dumps(("kill", pid)))

    def _lose(self) -> None:
        """The server is gone (its workers were killed with it: ``PR_SET_PDEATHSIG``)."""
        self.lost = True
        for pid in self._running:
            self._ended.setdefault(pid, -signal.SIGKILL)
        self._running.clear()

    def close(self) -> None:
        """End the server (it kills its workers) and wait for it."""
        with contextlib.suppress(OSError):
            self._socket.close()
        self.lost = True
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=PARENT_CHECK_S * 5)
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


class ServedWorker(PolledProcess):
    """What the supervision needs of ``subprocess.Popen`` for a worker of the fork server (its exit status comes
    from the server; a pause waits on the server's socket)."""

    def __init__(self, server: WorkerForkServer, pid: int):
        super().__init__(pid)
        self.server = server

    def poll(self) -> int | None:
        if self.returncode is None:
            self.server.pump()
            self.returncode = self.server.exit_status(self.pid)
        return self.returncode

    def pause(self, seconds: float) -> None:
        self.server.pump(seconds)

    def kill(self) -> None:
        if self.poll() is None:
            self.server.kill(self.pid)


# ----------------------------------------------------------------------------------------------- the server


def main(argv: list[str] | None = None) -> NoReturn:
    """Serve the master's requests for workers until it goes away; then kill the workers and end at once."""
    socket_fd, master_pid = (int(arg) for arg in (argv or sys.argv[1:])[:2])
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    channel = socket.socket(fileno=socket_fd)
    for name in BASE:
        importlib.import_module(name)
    from .worker import serve_forked

    wake_read, wake_write = os.pipe()
    os.set_blocking(wake_read, False)
    os.set_blocking(wake_write, False)
    signal.set_wakeup_fd(wake_write)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # select wakes at a worker's end (the wake-up descriptor)
    workers: set[int] = set()
    channel.send(pickle.dumps(("ready", os.getpid())))
    try:
        while os.getppid() == master_pid:
            readable, _, _ = select.select([channel, wake_read], [], [], PARENT_CHECK_S)
            with contextlib.suppress(OSError):
                while os.read(wake_read, 512):
                    pass
            _reap(workers, channel)
            if channel in readable:
                try:
                    data, fds, _, _ = socket.recv_fds(channel, MESSAGE_BYTES, 4)
                except OSError:
                    break
                if not data:
                    break  # the master closed its end, or ended
                _serve_request(pickle.loads(data), fds, channel, workers, serve_forked)
    finally:
        for pid in workers:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        os._exit(0)


def _serve_request(message: tuple, fds: list[int], channel: socket.socket, workers: set[int], serve_forked) -> None:
    if message[0] == "kill":
        _reap(workers, channel)  # a worker already reaped is not killed: its pid may be another process's now
        if message[1] in workers:
            with contextlib.suppress(OSError):
                os.kill(message[1], signal.SIGKILL)
        return
    _, request, fmu, folder, environment = message
    if len(fds) != 4:
        for fd in fds:
            os.close(fd)
        channel.send(pickle.dumps(("started", request, "the request for a worker lacked its descriptors")))
        return
    _import_required(fmu)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the worker: never returns
        try:
            signal.set_wakeup_fd(-1)
            signal.signal(signal.SIGCHLD, signal.SIG_DFL)
            with contextlib.suppress(OSError):
                os.chdir(folder)
            os.environ.clear()
            os.environ.update(environment)
            serve_forked(*fds[:3], os.getppid(), fds[3])
        finally:
            os._exit(1)
    for fd in fds:
        os.close(fd)
    workers.add(pid)
    channel.send(pickle.dumps(("started", request, pid)))


def _reap(workers: set[int], channel: socket.socket) -> None:
    """Collect every ended worker and send the master its exit status."""
    while workers:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        workers.discard(pid)
        with contextlib.suppress(OSError):
            channel.send(pickle.dumps(("ended", pid, os.waitstatus_to_exitcode(status))))


_IMPORTED_FOR: set[str] = set()  # the FMU files whose required modules were imported here


def _import_required(fmu: str) -> None:
    """Import, once, the project's dependencies that the FMU file requires (with their heavy parts); numba's
    compilation target and cached functions are set up after it is first imported (``initialize_numba``). A
    module that fails to import is left to the worker, which reports it as it would without this server."""
    if fmu in _IMPORTED_FOR:
        return
    _IMPORTED_FOR.add(fmu)
    from .. import internals
    from ..packaging import preloaded_modules

    had_numba = "numba" in sys.modules
    with contextlib.suppress(Exception):
        for name in preloaded_modules([fmu]):
            with contextlib.suppress(Exception):
                importlib.import_module(name)
    if not had_numba and "numba" in sys.modules:
        with contextlib.suppress(Exception):
            internals.initialize_numba()


if __name__ == "__main__":
    main()
