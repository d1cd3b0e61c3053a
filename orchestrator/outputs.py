"""Where a command writes, checked before anything runs: each output path a problem of the command line.

``spacecosim run`` (and ``validate``, given the same options) checks its log (``--log``, or the folder ``-o``
of the default log), ``--summary-json`` and, for ``sweep``, the output folder and results table: a path
under a file, a folder where a file should be, a folder that cannot be written (permissions, a read-only file
system), a name the file system refuses, a log that exists (written over only with ``--overwrite``) or that
another run is writing (its process named), the log being resumed from, and a summary that would replace one
of the run's inputs or its log. Each is a ``Problem`` (file ``(command line)``, the option as its key), listed
with the scenario's own problems in one message. The checks run again when the files are opened (the
recorder claims its file: orchestrator/logfile.py), so a change in between is still a clear error.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from .compose import COMMAND_LINE
from .errors import Problem, UsageError
from .logfile import writer_of


def _unwritable(folder: Path) -> str | None:
    """Why files cannot be created in the existing folder ``folder``, or None."""
    if os.access(folder, os.W_OK | os.X_OK):
        return None
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return f"{folder} is on a read-only file system"
    except OSError:
        pass
    return f"{folder} cannot be written (permission denied)"


def _bad_name(path: Path) -> str | None:
    if "\0" in os.fspath(path):
        return f"{str(path)!r} cannot be used as a file name (it holds a NUL character)"
    return None


def folder_problem(folder: Path) -> str | None:
    """Why files cannot be written into ``folder`` (made first if need be), or None."""
    try:
        folder = Path(folder)
        if _bad_name(folder):
            return _bad_name(folder)
        if folder.exists():
            return _unwritable(folder) if folder.is_dir() else f"{folder} is a file, not a folder"
        ancestor = folder.absolute()
        while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if ancestor.is_symlink() and not ancestor.exists():
            return f"{ancestor} is a symbolic link that leads nowhere (broken, or a loop)"
        if not ancestor.is_dir():
            return f"{ancestor} is a file: no folder can be made under it"
        reason = _unwritable(ancestor)
        return f"cannot create {folder}: {reason}" if reason else None
    except ValueError as exc:  # an embedded NUL
        return f"{folder!r} cannot be used as a file name ({exc})"
    except OSError as exc:  # a name too long, a loop of links, …
        return f"{folder} cannot be used ({exc.strerror or exc})"


def file_problem(path: Path) -> str | None:
    """Why the file ``path`` cannot be written (its folder made first if need be), or None."""
    try:
        path = Path(path)
        if _bad_name(path):
            return _bad_name(path)
        if path.is_symlink() and not path.exists():
            return f"{path} is a symbolic link that leads nowhere (broken, or a loop)"
        if path.is_dir():
            return f"{path} is a folder"
        if path.exists() and not os.access(path, os.W_OK):
            return _unwritable(path.parent) or f"{path} cannot be written (permission denied)"
    except ValueError as exc:
        return f"{path!r} cannot be used as a file name ({exc})"
    except OSError as exc:
        return f"{path} cannot be used ({exc.strerror or exc})"
    return folder_problem(path.parent)


def being_written(path: Path) -> str | None:
    """Who is writing the log ``path`` now (it holds its lock: orchestrator/logfile.py), or None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))  # (a FIFO: no waiting)
    except (OSError, ValueError):
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return writer_of(path)
    except OSError:
        return None
    finally:
        os.close(fd)  # (releases the lock taken to look)
    return None


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except (OSError, ValueError, RuntimeError):
        return False


def is_summary(path: Path) -> bool:
    """True when ``path`` holds a run summary (``--summary-json``), which a later run may replace."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and {"scenario", "status", "statistics"} <= set(data)


def run_output_problems(*, log: Path | None, output_dir: Path | None, record: bool, summary_json: Path | None,
                        overwrite: bool, resume: Path | None, inputs: Iterable[Path] = ()) -> list[Problem]:
    """The problems of ``spacecosim run``'s output paths (see the module's docstring); ``inputs`` are the
    scenario's files, which no output may replace."""
    problems: list[Problem] = []

    def problem(option: str, message: str) -> None:
        problems.append(Problem(COMMAND_LINE, option, message))

    inputs = list(inputs)
    if log is not None:
        reason = file_problem(log) or _not_regular(log)
        writer = being_written(log) if reason is None else None
        if reason is not None:
            problem("--log", reason)
        elif resume is not None and _same(log, resume):
            problem("--log", f"{log} is the log being resumed from: a resumed run writes a new log and keeps the "
                             "old one; give another --log")
        elif writer is not None:
            problem("--log", f"{log} is being written by another run ({writer})")
        elif any(_same(log, source) for source in inputs):
            problem("--log", f"{log} is a file of the scenario")
        elif not overwrite and _exists(log):
            problem("--log", f"{log} exists: a run writes over an existing file only with --overwrite")
    elif record:
        folder = Path(output_dir) if output_dir is not None else Path.cwd() / "logs"
        reason = folder_problem(folder)
        if reason is not None:
            problem("--output-dir" if output_dir is not None else "(default log folder)", reason)
    if summary_json is not None:
        reason = file_problem(summary_json)
        if reason is not None:
            problem("--summary-json", reason)
        elif log is not None and _same(summary_json, log):
            problem("--summary-json", f"{summary_json} is the run's log (--log)")
        elif resume is not None and _same(summary_json, resume):
            problem("--summary-json", f"{summary_json} is the log being resumed from")
        elif any(_same(summary_json, source) for source in inputs):
            problem("--summary-json", f"{summary_json} is a file of the scenario")
        elif not overwrite and _exists(summary_json) and os.path.getsize(summary_json) and not is_summary(
                summary_json):
            problem("--summary-json", f"{summary_json} exists and is not a run summary: it is replaced only with "
                                      "--overwrite")
    return problems


def _not_regular(path: Path) -> str | None:
    """A log must be a regular file (a device or a FIFO cannot be claimed, locked and emptied)."""
    try:
        if Path(path).exists() and not Path(path).is_file():
            return f"{path} is not a regular file (a device, a FIFO, …): a log is written to a file"
    except (OSError, ValueError):
        return None
    return None


def _exists(path: Path) -> bool:
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


def sweep_output_problems(output_dir: Path, results_path: Path) -> list[Problem]:
    """The problems of a sweep's output folder (``-o``) and results table (``--results``)."""
    problems = []
    reason = folder_problem(output_dir)
    if reason is not None:
        problems.append(Problem(COMMAND_LINE, "--output-dir", reason))
    reason = file_problem(results_path)
    if reason is not None and not (problems and Path(results_path).parent == Path(output_dir)):
        problems.append(Problem(COMMAND_LINE, "--results", reason))
    return problems


def check_outputs(files: Mapping[str, Path] | None = None, folders: Mapping[str, Path] | None = None) -> None:
    """Before anything is written: each file of ``files`` and each folder of ``folders`` (``{option: path}``)
    can be written (``file_problem``, ``folder_problem``); else one ``UsageError`` listing every problem, each
    under its option (``export-fmu -o``, ``import-ssp -o``/``--fmu-dir``, ``replay export -o``, …)."""
    problems = [Problem(COMMAND_LINE, option, why) for option, path in (files or {}).items()
                if (why := file_problem(path)) is not None]
    problems += [Problem(COMMAND_LINE, option, why) for option, path in (folders or {}).items()
                 if (why := folder_problem(path)) is not None]
    if problems:
        raise UsageError(problems, "output options")
