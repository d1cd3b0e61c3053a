"""Process lifetimes: a child that must not outlive the process that started it, and waiting for a process that
``subprocess`` did not start (standard library only).

Used by the workers of isolated FMUs and by the sweep's case processes. On Linux the kernel sends ``signum`` to
the child when its parent ends (``prctl(PR_SET_PDEATHSIG)``), also when the parent is SIGKILLed and can do
nothing itself. The signal comes when the parent *thread* that started the child ends: the orchestrator starts
these children from threads that live as long as the run (the main thread, a sweep's slot threads).
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time

from .paths import REPO_ROOT

PR_SET_PDEATHSIG = 1


def die_with_parent(signum: int = signal.SIGKILL, parent_pid: int | None = None) -> None:
    """Ask for ``signum`` when the parent ends; exit at once (code 3) if it already has (``parent_pid`` given
    and no longer this process's parent). Elsewhere than on Linux, only the parent's own checks remain."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(3)


def interpreter_environment() -> dict[str, str]:
    """This process's environment with the repository (the folder holding ``orchestrator``) first on
    ``PYTHONPATH``: what a fresh interpreter started from here needs to import the orchestrator."""
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), environment.get("PYTHONPATH", "")]))
    return environment


class PolledProcess:
    """What the supervision needs of ``subprocess.Popen`` (``pid``, ``returncode``, ``poll``, ``wait``) for a
    process it learns the end of by polling (``poll``, in a subclass): ``wait`` polls with pauses that double from
    0.5 ms to 50 ms (``pause``: a sleep, unless the subclass has something to wait on)."""

    def __init__(self, pid: int):
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        raise NotImplementedError

    def pause(self, seconds: float) -> None:
        time.sleep(seconds)

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        pause = 0.0005
        while self.poll() is None:
            if end is not None and time.monotonic() >= end:
                raise subprocess.TimeoutExpired("worker", timeout)
            self.pause(pause if end is None else min(pause, max(0.0, end - time.monotonic())))
            pause = min(pause * 2, 0.05)
        return self.returncode
