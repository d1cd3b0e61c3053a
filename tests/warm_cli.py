"""``spacecosim ARGS`` in a process forked from a warm interpreter, for the tests (``helpers.run_cli``).

A fresh ``python -m orchestrator`` spends about 0.5 s of CPU importing the orchestrator, fmpy and numpy before it
does anything; the suite runs a few hundred of them. This module keeps one server process per test process
(per pytest-xdist worker) that has imported them once and has done nothing else (it never loads an FMU, never
imports a physics package, and runs one thread). For each call it forks a child, which becomes what
``python -m orchestrator ARGS`` would be: standard input from /dev/null, standard output and error into pipes
that the caller reads to their end (``subprocess.run(capture_output=True)``: also while a grandchild holds
them), the caller's environment and working directory, ``sys.argv`` and ``sys.path[0]`` as ``-m`` sets them,
then ``orchestrator/__main__.py`` run as ``__main__``. Its exit status is the command's, it ends with
``os._exit`` (``helpers._RUNNER`` says why), and its FMUs run in it or in its own workers, never in pytest.

``run_python`` does the same for ``python -c CODE`` (``helpers.run_python(..., warm=True)``: the tests that drive
built FMUs through fmpy in a process of their own, where a fresh interpreter would only import the same libraries
again).

``SPACECOSIM_TEST_FRESH_CLI=1`` turns this off: every call starts a fresh interpreter (``subprocess.run``).
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

# What a fresh `spacecosim` imports anyway (the CLI, its sub-commands, fmpy, numpy), and the libraries that the
# built-in FMUs import in its workers (pythonfmu, scipy, pyerfa, lamberthub: 1.1 s of CPU a run): never a physics
# package (an FMU would run the preloaded copy instead of its own, docs/architecture.md), and no thread started.
PRELOAD = ("orchestrator.cli", "orchestrator.execution", "orchestrator.sweep.engine", "fmpy", "fmpy.fmi2",
           "numpy", "pythonfmu", "scipy.integrate", "scipy.optimize", "scipy.constants", "erfa", "lamberthub")
MAX_MESSAGE = 1 << 20


def serve(sock: socket.socket, parent_pid: int) -> None:
    """The server's loop: one request (pickled args, cwd, env; the two pipe ends as file descriptors) at a time,
    answered with the child's pid and then its exit status."""
    import importlib

    from orchestrator.cli import make_parser
    from orchestrator.processes import die_with_parent

    die_with_parent(signal.SIGKILL, parent_pid)
    for name in PRELOAD:
        importlib.import_module(name)
    make_parser("run")  # imports every sub-command's module
    assert threading.active_count() == 1 and not any(name.startswith("spacecosim_") for name in sys.modules)
    while True:
        try:
            data, fds, _, _ = socket.recv_fds(sock, MAX_MESSAGE, 2)
        except OSError:
            return
        if not data:
            return
        kind, args, cwd, env = pickle.loads(data)
        pid = os.fork()
        if pid == 0:  # pragma: no cover - runs in the child
            sock.close()
            _become_the_command(kind, args, cwd, env, *fds)
        for fd in fds:
            os.close(fd)
        sock.send(pickle.dumps(("pid", pid)))
        _, status = os.waitpid(pid, 0)
        sock.send(pickle.dumps(("exit", os.waitstatus_to_exitcode(status))))


def _become_the_command(kind: str, args: list[str], cwd: str, env: dict[str, str], out_fd: int, err_fd: int
                        ) -> None:
    """In the forked child: ``python -m orchestrator ARGS`` (kind "cli") or ``python -c ARGS[0]`` (kind
    "python") from here on; never returns."""
    import runpy

    status = 1
    try:
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        for fd in (devnull, out_fd, err_fd):
            os.close(fd)
        os.chdir(cwd)
        os.environ.clear()
        os.environ.update(env)
        status = 0
        if kind == "python":
            sys.argv = ["-c"]
            sys.path[0] = ""  # -c puts the empty string (the working directory) first
            exec(compile(args[0], "<string>", "exec"), sys.modules["__main__"].__dict__)
        else:
            main = runpy._get_module_details("orchestrator.__main__")[1].origin  # what -m puts in sys.argv[0]
            sys.argv = [main, *args]
            sys.path[0] = os.getcwd()  # -m puts the working directory first
            runpy.run_module("orchestrator", run_name="__main__", alter_sys=True)
    except SystemExit as stop:
        if stop.code is None or isinstance(stop.code, int):
            status = stop.code or 0
        else:
            print(stop.code, file=sys.stderr)
            status = 1
    except BaseException:
        import traceback

        traceback.print_exc()
        status = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(BaseException):  # the exit status is what is left to give
                stream.flush()
        _remove_multiprocessing_folder()
        os._exit(status)


def _remove_multiprocessing_folder() -> None:
    """The ``pymp-*`` folder that multiprocessing made for this child (its fork server's socket: a sweep's), which
    the interpreter's exit handlers would remove and ``os._exit`` skips. Only the folder: running every exit
    handler here changed how the sweeps' fork servers ended (a test saw a case's exit code lost)."""
    process = sys.modules.get("multiprocessing.process")  # not imported: multiprocessing made no folder
    folder = process.current_process()._config.get("tempdir") if process is not None else None
    if folder and os.path.basename(folder).startswith("pymp-"):
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


class _Launcher:
    """Starts processes from one thread that lives as long as this process. The server asks for SIGKILL when
    its parent ends (``die_with_parent``: PR_SET_PDEATHSIG), and Linux sends that signal when the *thread* that
    started it ends: a server started by a test's pool thread (``run_cli`` called from a ThreadPoolExecutor)
    was killed when that thread ended, under a later test's command (a connection reset)."""

    def __init__(self) -> None:
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        threading.Thread(target=self._serve, name="warm-cli-launcher", daemon=True).start()

    def _serve(self) -> None:
        while True:
            start, answer = self._requests.get()
            try:
                answer.put((True, start()))
            except BaseException as exc:  # noqa: BLE001 - handed to the caller
                answer.put((False, exc))

    def start(self, start):
        """``start()`` run in the launcher's thread; its result (or its exception, raised here)."""
        answer: queue.SimpleQueue = queue.SimpleQueue()
        self._requests.put((start, answer))
        ok, value = answer.get()
        if not ok:
            raise value
        return value


_LAUNCHER: _Launcher | None = None


class WarmCli:
    """The caller's side: starts the server on first use (again if it died), one call at a time."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._server: subprocess.Popen | None = None
        self._sock: socket.socket | None = None

    def _start(self) -> socket.socket:
        if self._server is not None and self._server.poll() is None and self._sock is not None:
            return self._sock
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        code = (f"import socket, sys; sys.path.pop(0); sys.path.insert(0, {str(Path(__file__).parent)!r}); "
                f"import warm_cli; sys.path.pop(0); sys.path.insert(0, ''); "
                f"warm_cli.serve(socket.socket(fileno={theirs.fileno()}), {os.getpid()})")
        global _LAUNCHER
        if _LAUNCHER is None:
            _LAUNCHER = _Launcher()
        self._server = _LAUNCHER.start(lambda: subprocess.Popen(
            [sys.executable, "-c", code], pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, cwd=Path(__file__).resolve().parents[1]))
        theirs.close()
        self._sock = mine
        return mine

    def run(self, args: list[str], *, timeout_s: float | None, cwd: Path, env: dict[str, str], kind: str = "cli"
            ) -> subprocess.CompletedProcess:
        """``subprocess.run([python, -m, orchestrator, *args], capture_output=True, text=True, ...)``, forked (kind
        "python": ``[python, -c, args[0]]``)."""
        with self._lock:
            sock = self._start()
            out_r, out_w = os.pipe()
            err_r, err_w = os.pipe()
            try:
                socket.send_fds(sock, [pickle.dumps((kind, args, str(cwd), env))], [out_w, err_w])
            finally:
                os.close(out_w)
                os.close(err_w)
            command = [sys.executable, *(("-c", *args) if kind == "python" else ("-m", "orchestrator", *args))]
            return self._collect(sock, command, out_r, err_r, timeout_s)

    def _collect(self, sock, command, out_r, err_r, timeout_s) -> subprocess.CompletedProcess:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        chunks: dict[int, list[bytes]] = {out_r: [], err_r: []}
        pid = code = None
        selector = selectors.DefaultSelector()
        for fd in (out_r, err_r, sock.fileno()):
            selector.register(fd, selectors.EVENT_READ)
        try:
            while len(selector.get_map()) > 1 or code is None:
                wait = None if deadline is None else deadline - time.monotonic()
                if wait is not None and wait <= 0:
                    raise subprocess.TimeoutExpired(command, timeout_s, _text(chunks[out_r]), _text(chunks[err_r]))
                for key, _ in selector.select(wait):
                    if key.fd == sock.fileno():
                        kind, value = pickle.loads(sock.recv(MAX_MESSAGE) or pickle.dumps(("gone", None)))
                        if kind == "gone":
                            raise RuntimeError("the warm spacecosim server ended unexpectedly")
                        if kind == "pid":
                            pid = value
                        else:
                            code = value
                            selector.unregister(key.fd)
                    else:
                        data = os.read(key.fd, 1 << 16)
                        if data:
                            chunks[key.fd].append(data)
                        else:
                            selector.unregister(key.fd)
        except BaseException:
            if code is None:  # a timeout, or pytest-timeout / Ctrl-C in the caller: end the child as run() would
                self._kill_and_reap(sock, pid)
            raise
        finally:
            selector.close()
            os.close(out_r)
            os.close(err_r)
        return subprocess.CompletedProcess(command, code, _text(chunks[out_r]), _text(chunks[err_r]))

    def _kill_and_reap(self, sock, pid) -> None:
        """Kill the child and read the server's answers about it, so that the next call starts in step; a
        server that does not answer is killed (the next call starts another)."""
        try:
            while pid is None:
                kind, pid = pickle.loads(sock.recv(MAX_MESSAGE))
            os.kill(pid, signal.SIGKILL)
            sock.settimeout(30)
            while pickle.loads(sock.recv(MAX_MESSAGE))[0] != "exit":
                pass
            sock.settimeout(None)
        except (OSError, pickle.UnpicklingError, EOFError):
            self.close()

    def close(self) -> None:
        if self._server is not None:
            self._server.kill()
            self._server.wait()
        if self._sock is not None:
            self._sock.close()
        self._server = self._sock = None


def _text(chunks: list[bytes]) -> str:
    """Decoded as ``subprocess.run(text=True)`` decodes: the locale's encoding, universal newlines."""
    import locale

    text = b"".join(chunks).decode(locale.getpreferredencoding(False))
    return text.replace("\r\n", "\n").replace("\r", "\n")


_WARM = WarmCli()

# Variables read once, when a library or the interpreter loads (the BLAS kernel and threads, numpy's SIMD
# dispatch, numba's cache, the interpreter's own): a call that sets them otherwise than this process gets a
# fresh interpreter, since the warm server loaded its libraries under this process's values.
LOAD_TIME_PREFIXES = ("OPENBLAS_", "OMP_", "MKL_", "NPY_", "NUMBA_", "PYTHON", "LD_", "GOTO")


def _loaded_differently(env: dict[str, str]) -> bool:
    keys = {k for k in (*env, *os.environ) if k.startswith(LOAD_TIME_PREFIXES)}
    return any(env.get(k) != os.environ.get(k) for k in keys)


def run_cli(args: list[str], *, timeout_s: float | None, cwd: Path, env: dict[str, str]
            ) -> subprocess.CompletedProcess:
    """``python -m orchestrator ARGS`` with the caller's environment (``env``: the whole of it), forked from the
    warm server, or a fresh interpreter when ``SPACECOSIM_TEST_FRESH_CLI=1``."""
    if os.environ.get("SPACECOSIM_TEST_FRESH_CLI") == "1" or _loaded_differently(env):
        return subprocess.run([sys.executable, "-m", "orchestrator", *args], capture_output=True, text=True,
                              timeout=timeout_s, cwd=cwd, env=env)
    return _WARM.run(args, timeout_s=timeout_s, cwd=cwd, env=env)


def run_python(code: str, *, timeout_s: float | None, cwd: Path, env: dict[str, str]
               ) -> subprocess.CompletedProcess | None:
    """``python -c CODE`` with the caller's environment, forked from the warm server (ending with ``os._exit``
    once the code ran, as ``helpers.run_python``'s fresh interpreter does), or ``None`` where a fresh interpreter
    is needed (``SPACECOSIM_TEST_FRESH_CLI=1``, or variables read at load time that differ)."""
    if os.environ.get("SPACECOSIM_TEST_FRESH_CLI") == "1" or _loaded_differently(env):
        return None
    return _WARM.run([code], timeout_s=timeout_s, cwd=cwd, env=env, kind="python")
