"""The file a log is written to: claimed by one run, locked while it is written, its write errors kept.

A run writes its log into a file that it creates, or into one that exists only when told to (``overwrite``,
``spacecosim run --overwrite``): a log of an earlier run, or the log a run resumes from, is never written over
by accident. While a run writes it, the file holds an exclusive ``flock`` (BSD lock on the open file, released
by the kernel when the process ends, SIGKILL included), so a second run given the same path is refused at once
with a message naming the run that writes it (its process and command line, from ``/proc/locks`` on Linux).

The MCAP writer (foxglove-sdk) writes through ``LogFile``, an unbuffered file object: every write goes
straight to the kernel (a process killed mid-run leaves every complete chunk in the file), and the first
write error (ENOSPC, EROFS, EACCES, EIO, …) is kept in ``failure`` and reported once through ``on_failure``,
so that the run ends at once instead of stepping on into a log that can no longer grow. The writer's own
report of each failed write afterwards (a warning of the ``foxglove.log_sink_set`` logger per message) is
dropped: the run's one error says it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import os
import stat
from collections.abc import Callable
from pathlib import Path

from .errors import LogWriteError, RecordingError


def os_error_text(error: OSError) -> str:
    """``No space left on device (ENOSPC)``: an OS error as a user reads it."""
    code = errno.errorcode.get(error.errno or 0, "")
    return f"{error.strerror or error}" + (f" ({code})" if code else "")


def writer_of(path: Path) -> str:
    """Who holds the write lock of ``path``: ``pid 1234: spacecosim run s.toml --log x.mcap`` (Linux: from
    ``/proc/locks`` and the process' command line), or "another process" where that cannot be told."""
    try:
        st = os.stat(path)
        inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        with open("/proc/locks") as locks:
            lines = locks.read().splitlines()
    except OSError:
        return "another process"
    for line in lines:
        fields = line.split()
        if len(fields) >= 6 and not fields[1].startswith("->") and fields[1] == "FLOCK" and fields[5] == inode:
            pid = fields[4]
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as source:
                    command = source.read().rstrip(b"\0").replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                command = ""
            if command.startswith(("python", "/")) and " -m orchestrator " in f" {command} ":
                command = "spacecosim " + command.split(" -m orchestrator ", 1)[1]
            return f"pid {pid}" + (f": {command[:300]}" if command else "")
    return "another process"


def lock_exclusively(fd: int) -> bool:
    """An exclusive lock on the open file ``fd``, without waiting: False when another process holds one. True
    also on a file system without locks (some network mounts), where only the caller's other claims hold (a
    log's O_EXCL creation)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError:  # no locks on this file system
        pass
    return True


def _refuse_if_locked(fd: int, path: Path) -> None:
    if not lock_exclusively(fd):
        os.close(fd)
        raise RecordingError(f"cannot write the log {path}: another run is writing it ({writer_of(path)}); give "
                             "this run another log")


class LogFile(io.RawIOBase):
    """The log's file, claimed (``claim``) and locked; the MCAP writer's sink."""

    def __init__(self, path: Path, fd: int, on_failure: Callable[[LogWriteError], None] | None = None):
        super().__init__()
        _filter_foxglove_reports()
        self.path = path
        self.fd = fd
        self.on_failure = on_failure
        self.failure: LogWriteError | None = None  # the first write error

    @classmethod
    def claim(cls, path: Path, *, overwrite: bool = False,
              on_failure: Callable[[LogWriteError], None] | None = None) -> LogFile:
        """Create ``path`` (its folder too) and lock it; an existing file only with ``overwrite`` (then emptied),
        never one another run is writing. ``RecordingError`` saying why otherwise."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except (OSError, ValueError) as exc:
            text = os_error_text(exc) if isinstance(exc, OSError) else str(exc)
            raise RecordingError(f"cannot create the folder of the log {path!s:.300}: {text}") from None
        flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
        try:
            try:
                fd = os.open(path, flags | os.O_EXCL, 0o666)
                _refuse_if_locked(fd, path)
            except FileExistsError:  # (read-only to look at a file it may not replace)
                mode = os.stat(path).st_mode
                if not stat.S_ISREG(mode):
                    raise RecordingError(f"cannot write the log {path}: " + (
                        "it is a folder" if stat.S_ISDIR(mode) else "it is not a regular file (a device, a FIFO, …)")
                    ) from None
                fd = os.open(path, (os.O_WRONLY if overwrite else os.O_RDONLY) | getattr(os, "O_CLOEXEC", 0))
                _refuse_if_locked(fd, path)
                if not overwrite:
                    os.close(fd)
                    raise RecordingError(f"cannot write the log {path}: the file exists, and a run writes over an "
                                         "existing file only when told to (spacecosim run --overwrite)") from None
                os.ftruncate(fd, 0)
        except IsADirectoryError:
            raise RecordingError(f"cannot write the log {path}: it is a folder") from None
        except OSError as exc:
            raise RecordingError(f"cannot write the log {path}: {os_error_text(exc)}") from None
        except ValueError as exc:  # a NUL in the name
            raise RecordingError(f"cannot write the log {str(path)!r}: {exc}") from None
        return cls(path, fd, on_failure)

    # ------------------------------------------------------------------ io.RawIOBase (what the writer calls)
    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def write(self, data) -> int:
        """Write all of ``data``; the first error is kept and reported (``on_failure``), then raised to the
        writer, which stops writing."""
        view = memoryview(data).cast("B")
        try:
            while view:
                view = view[os.write(self.fd, view):]
        except OSError as exc:
            self.fail(exc)
            raise
        return len(data)

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return os.lseek(self.fd, offset, whence)

    def tell(self) -> int:
        return os.lseek(self.fd, 0, os.SEEK_CUR)

    def flush(self) -> None:
        pass  # unbuffered: every write is the kernel's already

    def close(self) -> None:
        """Release the lock and close the file (safe to call twice)."""
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        super().close()

    # ------------------------------------------------------------------ failures
    def fail(self, error: OSError) -> None:
        """Keep the first write error and report it once."""
        if self.failure is not None:
            return
        self.failure = LogWriteError(self.path, error.errno, os_error_text(error))
        if self.on_failure is not None:
            self.on_failure(self.failure)


def _drop_after_failure(record) -> bool:
    """A filter of the ``foxglove.log_sink_set`` logger: drops the MCAP writer's report of each write it attempts
    after its file failed (the run reports the failure once, ``LogFile.failure``)."""
    text = record.getMessage()
    return not (text.startswith("error logging message") and ("Io(" in text or "AfterFailure" in text))


def _filter_foxglove_reports() -> None:
    """Install ``_drop_after_failure`` once per process, when the first log file is opened (``logging`` is not
    imported by the commands that write no log: ``spacecosim validate``)."""
    import logging

    sinks = logging.getLogger("foxglove.log_sink_set")
    if _drop_after_failure not in sinks.filters:
        sinks.addFilter(_drop_after_failure)
