"""How runs and sweep cases end: one status enum, the outcome of a run, its summary, the outcome of a case.

``Status`` is a ``StrEnum``: its members compare equal to their strings ("completed", …), which is how they
appear in summaries (JSON), the sweep's results table (CSV) and the log's ``/events``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only
    from .model import Value


class Status(StrEnum):
    """How a run or a sweep case ended."""

    COMPLETED = "completed"  # reached the stop time
    STOPPED = "stopped"  # the stop_when output became true
    TERMINATED = "terminated"  # an FMU ended the run by itself (FMI: Discard with Terminated)
    FAILED = "failed"  # an FMU failed (Error/Fatal), or the master met a bug
    INTERRUPTED = "interrupted"  # Ctrl-C or SIGTERM; the log was finished
    DIED = "died"  # a sweep case's process died without a result (signal, os._exit, out of memory)
    TIMED_OUT = "timed out"  # a sweep case exceeded --case-timeout and was killed
    PENDING = "pending"  # a sweep case not run (yet)

    @property
    def ok(self) -> bool:
        """The run reached one of its normal ends."""
        return self in (Status.COMPLETED, Status.STOPPED, Status.TERMINATED)

    @property
    def finished(self) -> bool:
        """A sweep case with this status is not run again on a rerun (unless forced). A case that died or timed
        out is run again (perhaps with a longer --case-timeout)."""
        return self.ok or self == Status.FAILED


OK_STATUSES = frozenset(status for status in Status if status.ok)  # also matches their strings


@dataclass(frozen=True)
class RunOutcome:
    """How one run ended, as the execution tells its observers (``Observer.simulation_ended``)."""

    status: Status
    message: str
    steps: int  # macro steps done
    time_ns: int  # simulated time reached, t_k [ns]
    level: str = "info"  # of the run's last /events line: info | warning | error | fatal
    source: str = "spacecosim"  # who ended it: "spacecosim" or the failing FMU's name


@dataclass
class RunSummary:
    """What a run did: status, time, where its log is, and the last value of every output."""

    scenario: str
    file: str
    status: Status
    message: str
    steps: int
    sim_start_s: float
    sim_end_s: float
    wall_time_s: float
    log_path: str | None
    outputs: dict[str, Value] = field(default_factory=dict)
    fmus: dict[str, dict[str, Any]] = field(default_factory=dict)
    messages_recorded: int = 0
    setup_time_s: float = 0.0  # wall time of instantiation and initialization (FMUs import their code here)
    warnings: list[str] = field(default_factory=list)  # e.g. the first non-finite value of an output
    steps_rejected: int = 0  # with step control: steps rolled back and redone smaller

    @property
    def ok(self) -> bool:
        return Status(self.status).ok

    @property
    def speed(self) -> float:
        """Simulated seconds per wall-clock second."""
        return (self.sim_end_s - self.sim_start_s) / self.wall_time_s if self.wall_time_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["status"] = str(self.status)
        data["statistics"] = {
            "steps": data.pop("steps"), "sim_start_s": data.pop("sim_start_s"), "sim_end_s": data.pop("sim_end_s"),
            "wall_time_s": data.pop("wall_time_s"), "speed_sim_s_per_wall_s": self.speed,
            "messages_recorded": data.pop("messages_recorded"), "setup_time_s": data.pop("setup_time_s"),
            "steps_rejected": data.pop("steps_rejected"),
            "stepping_time_s": self.wall_time_s - self.setup_time_s,
        }
        return data


@dataclass
class CaseOutcome:
    """What one sweep case's process reports (or what its parent says of a process that left no report)."""

    status: Status
    message: str = ""
    outputs: dict[str, Value] = field(default_factory=dict)
    log_path: str = ""
    run_time_s: float = 0.0  # the run's own wall time (set-up and stepping) [s]
    setup_time_s: float = 0.0  # of it, the FMUs' instantiation and initialization [s]
    wall_time_s: float = 0.0  # the case process' wall time, start to report [s]
    child_time_s: float = 0.0  # in the case process, from its start to its report [s]
    pid: int | None = None
    exit_code: int | None = None  # of a case process that died
    resumed_from_s: float | None = None  # --checkpoint-every: the simulated time its run continued from
    resumed_from_log: str = ""  # ... and the log whose checkpoint it was
    note: str = ""  # e.g. why a checkpoint could not be used (the case restarted)
    sim_end_s: float | None = None  # the simulated time the run reached (RunSummary.sim_end_s) [s]
    steps: int | None = None  # the macro steps it took (RunSummary.steps)

    @classmethod
    def of_summary(cls, summary: RunSummary, **extra: Any) -> CaseOutcome:
        """The outcome of a case whose run left a summary."""
        return cls(Status(summary.status), summary.message, dict(summary.outputs), summary.log_path or "",
                   summary.wall_time_s, summary.setup_time_s, sim_end_s=summary.sim_end_s, steps=summary.steps,
                   **extra)
