"""One exception hierarchy for everything the orchestrator reports to a user.

Every error carries the context a user needs to act on it: the scenario file and key for a scenario problem,
and for an FMU failure the FMU instance, the FMI call, the simulated time and the tail of the FMU's own log
(the pattern of fmpy's ``_call`` choke point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only: the CLI's start (--help) imports no scenario type
    from .outcome import RunSummary


def show(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for a message, at most ``limit`` characters (a number of 400 digits is described, not
    printed: Python refuses to print more than 4300)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        try:
            return f"a whole number of {len(str(abs(value)))} digits"
        except ValueError:  # beyond sys.get_int_max_str_digits()
            return f"a whole number of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    try:
        text = repr(value)
    except ValueError:  # a huge integer inside a list or table
        return f"a {type(value).__name__} holding a huge number"
    return text if len(text) <= limit else text[:limit - 1] + "…"


class SpacecosimError(Exception):
    """Base class of every error this package raises on purpose; ``exit_code`` is the CLI's exit status for it
    (docs/orchestrator.md, "Exit codes")."""

    exit_code = 1


@dataclass(frozen=True)
class Problem:
    """One problem found in a scenario: where (file and dotted key) and what."""

    file: str
    key: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.key}: {self.message}"


def _problem_list(problems: Sequence[Problem], what: str) -> str:
    lines = "\n".join(f"  - {p}" for p in problems)
    return f"{len(problems)} problem{'s' if len(problems) != 1 else ''} in the {what}:\n{lines}"


class ScenarioError(SpacecosimError):
    """A scenario has one or more problems; all of them are listed in one message."""

    def __init__(self, problems: Sequence[Problem], what: str = "scenario"):
        self.problems = list(problems)
        super().__init__(_problem_list(self.problems, what))


class InputKindError(SpacecosimError):
    """A command was given a path of a kind it does not read (a folder without a system structure, an FMU where a
    scenario is expected); the one-line message says what it expects."""


class BuildError(SpacecosimError):
    """An FMU could not be built from its sources."""


class UnresolvedFmu(SpacecosimError):
    """An FMU reference names neither a built-in FMU nor an existing file (or a resolver does not know it)."""


class SspExportError(SpacecosimError):
    """A scenario cannot be written as an SSP package."""


class FmuExportError(SpacecosimError):
    """A scenario cannot be written as one container FMU."""


class SspImportError(SpacecosimError):
    """An SSP package cannot be read as a scenario: every problem found, each with its file and place."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__(_problem_list(self.problems, "SSP package"))


class FmuError(SpacecosimError):
    """An FMI call failed (Error or Fatal), or an FMU raised inside a call."""

    def __init__(self, fmu: str, call: str, time_s: float, status: str, log_tail: Sequence[str] = ()):
        self.fmu = fmu
        self.call = call
        self.time_s = time_s
        self.status = status
        self.log_tail = list(log_tail)
        message = self._headline()
        super().__init__(message + _log_tail_text(self.log_tail))

    def _headline(self) -> str:
        return f"FMU '{self.fmu}' failed in {self.call} at simulated time t = {self.time_s:g} s (status {self.status})."


class FmuProcessError(FmuError):
    """The worker process hosting an FMU (``isolation = "process"``) died during a call, or was killed because
    the call took longer than ``step_timeout``. ``ended`` says how the process ended ("was killed by SIGSEGV
    (Segmentation fault)", "exited with code 7"), ``exit_code`` is its status as ``subprocess`` gives it
    (negative: the signal), ``timed_out`` whether the master killed it for the time limit."""

    def __init__(self, fmu: str, call: str, time_s: float, ended: str, log_tail: Sequence[str] = (),
                 timeout_s: float | None = None, exit_code: int | None = None):
        self.ended = ended
        self.exit_code = exit_code
        self.timeout_s = timeout_s
        self.timed_out = timeout_s is not None
        super().__init__(fmu, call, time_s, "timed out" if self.timed_out else "process died", log_tail)

    def _headline(self) -> str:
        what = (f"timed out after {self.timeout_s:g} s (step_timeout); its worker process was killed"
                if self.timed_out else f"its worker process {self.ended}")
        return f"FMU '{self.fmu}' failed in {self.call} at simulated time t = {self.time_s:g} s: {what}."


class NonFiniteOutput(FmuError):
    """An FMU output became NaN or infinite and the scenario says ``on_nonfinite = "stop"``."""

    def __init__(self, fmu: str, variable: str, value: float, time_s: float, log_tail: Sequence[str] = (),
                 call: str = "fmi2GetReal"):
        """``call``: the get call that read the value (``fmi2GetReal``, ``fmi3GetFloat64``, ``fmi3GetFloat32``)."""
        self.variable = variable
        self.value = value
        super().__init__(fmu, call, time_s, "non-finite output", log_tail)

    def _headline(self) -> str:
        return (f"FMU '{self.fmu}' output {self.variable} = {self.value} at simulated time t = {self.time_s:g} s "
                f"(on_nonfinite = \"stop\").")


def _log_tail_text(log_tail: Sequence[str]) -> str:
    if log_tail:
        return " Its log ends with: " + " | ".join(" ".join(line.split()) for line in log_tail)
    return " The FMU wrote nothing to its log."


class RecordingError(SpacecosimError):
    """An MCAP log could not be written or read."""


class LogWriteError(RecordingError):
    """The log could not be written during a run (a full disk, a read-only or vanished file system, an I/O
    error): ``path``, ``errno`` and ``reason`` (the system's words and the errno name)."""

    def __init__(self, path, errno: int | None, reason: str):
        self.path, self.errno, self.reason = path, errno, reason
        super().__init__(f"cannot write the log {path}: {reason}")


class LogFormatError(RecordingError):
    """A file is not an MCAP log of this project (or not MCAP at all)."""


class SweepError(SpacecosimError):
    """A sweep definition is invalid (``problems``, each with file and key) or a sweep could not run."""

    def __init__(self, message: str | None = None, *, problems: Sequence[Problem] = (), what: str = "sweep"):
        self.problems = list(problems)
        super().__init__(message if message is not None else _problem_list(self.problems, what))


class UsageError(SpacecosimError):
    """A command's options are malformed or inconsistent (e.g. ``target --vary``/``--achieve``): every problem
    listed in one message, each with the option it is in; exit code 2, as for argparse's usage errors."""

    exit_code = 2

    def __init__(self, problems: Sequence[Problem], what: str = "options"):
        self.problems = list(problems)
        super().__init__(_problem_list(self.problems, what))


class CheckpointError(SpacecosimError):
    """A checkpoint cannot be written (an FMU cannot serialize its state) or a log has none to resume from."""


class RunError(SpacecosimError):
    """A run ended without reaching a normal end; ``summary`` says how far it got (its log is finished)."""

    def __init__(self, summary: RunSummary, message: str):
        self.summary = summary
        super().__init__(message)


class RunFailed(RunError):
    """A run failed: ``error`` is the ``FmuError`` of the FMU that failed, or the ``LogWriteError`` of a log
    that could not be written any more."""

    def __init__(self, summary: RunSummary, error: FmuError | LogWriteError):
        self.error = error
        super().__init__(summary, str(error))


class RunInterrupted(RunError):
    """The user interrupted a run (Ctrl-C or SIGTERM); the log was finished."""

    def __init__(self, summary: RunSummary):
        super().__init__(summary, f"interrupted at simulated time {summary.sim_end_s:g} s; log kept: "
                                  f"{summary.log_path}")
