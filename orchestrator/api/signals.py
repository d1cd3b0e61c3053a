"""Recorded signals of a log as numpy arrays or a ``pandas.DataFrame``, with their units (docs/api.md).

``Log`` wraps a ``replay.reader.RunLog``: ``Log.signals("tether.*")`` is a DataFrame indexed by simulated time
[s] with a ``utc`` column and one column per signal, ``Log.arrays(...)`` the same columns as numpy arrays
(pandas not needed). Rows are aligned on log time as ``spacecosim replay export`` aligns them
(``replay.export.rows``): FMUs recorded at the same time share a row; a signal not recorded at a row's time is
missing there (NaN, or None for a String).

Only the channels of the chosen signals are read, in bulk where their messages are of a fixed layout
(``replay.columns.read_columns``: numpy views of each chunk's messages, only the chosen fields copied out), one
message at a time otherwise (a channel with String fields): the memory is the columns, not the messages
(docs/api.md gives the time and the bound measured on a 10⁶-message log).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import SpacecosimError, UsageError
from ..replay.columns import read_columns
from ..replay.reader import NS_PER_S, RunLog, Signal, select_signals
from ..replay.reader import open_log as open_run_log

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

TIME_COLUMN = "sim_time_s"  # the index of a signals frame: simulated seconds since the epoch, as recorded
UTC_COLUMN = "utc"  # its first column: the UTC time of each row (pandas datetime64[ns, UTC])


@dataclass(frozen=True)
class SignalArrays:
    """Signals as numpy arrays on one time base: ``sim_time_s`` [s] and ``log_time_ns`` (Unix ns, UTC) per
    row, ``values[key]`` per signal (float64 with NaN where a signal has no value at a row; int64 or bool when
    an Integer or Boolean signal has one at every row; an object array for a String signal), ``units[key]``."""

    sim_time_s: np.ndarray
    log_time_ns: np.ndarray
    values: dict[str, np.ndarray]
    units: dict[str, str]
    signals: dict[str, Signal] = field(repr=False, default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.values[key]
        except KeyError:
            raise KeyError(f"{key!r} is not among these signals: {', '.join(self.values) or 'none'}") from None

    def __len__(self) -> int:
        return len(self.sim_time_s)

    def keys(self) -> list[str]:
        return list(self.values)


def _patterns(patterns: tuple[Any, ...]) -> list[str]:
    """Glob patterns given as strings or one iterable of strings; a ``UsageError`` for anything else."""
    if len(patterns) == 1 and not isinstance(patterns[0], str) and isinstance(patterns[0], Iterable):
        patterns = tuple(patterns[0])
    bad = [p for p in patterns if not isinstance(p, str) or not p]
    if bad:
        from ..errors import Problem

        raise UsageError([Problem("signals()", "patterns", f"a signal pattern is a non-empty string like "
                                  f"'tether.*', got {p!r}") for p in bad[:5]], "arguments")
    return list(patterns)


def read_arrays(log: RunLog, signals: list[Signal]) -> SignalArrays:
    """The columns of ``signals`` read from ``log`` (see the module docstring): ``replay.columns.read_columns``,
    then an Integer or Boolean column with a value at every row as int64 or bool."""
    import numpy as np

    columns = read_columns(log, signals)
    rows = len(columns)
    values: dict[str, np.ndarray] = {}
    for signal, column, count in zip(signals, columns.values, columns.filled, strict=True):
        if signal.type == "string":
            out = np.empty(rows, dtype=object)
            out[:] = column
        else:
            out = column
            if count == rows and signal.type == "integer":
                out = out.astype(np.int64)
            elif count == rows and signal.type == "boolean":
                out = out.astype(bool)
        values[signal.key] = out
    return SignalArrays(columns.sim_time_s, columns.log_time_ns, values, {s.key: s.unit for s in signals},
                        {s.key: s for s in signals})


def to_frame(arrays: SignalArrays, *, units_in_columns: bool = False) -> pd.DataFrame:
    """A DataFrame of ``arrays``: index ``sim_time_s`` [s], column ``utc``, one column per signal;
    ``attrs["units"]`` maps each signal column to its unit (pandas hands ``attrs`` on to a column taken from the
    frame, so ``frame["tps.q_w_m2"].attrs["units"]`` holds it too), ``attrs["signals"]`` describes each column
    (type, causality, description). With ``units_in_columns`` the columns are a MultiIndex (signal, unit)."""
    pd = require_pandas()
    data: dict[str, Any] = {UTC_COLUMN: pd.to_datetime(arrays.log_time_ns, unit="ns", utc=True)}
    data.update(arrays.values)
    frame = pd.DataFrame(data, index=pd.Index(arrays.sim_time_s, name=TIME_COLUMN))
    if units_in_columns:
        frame.columns = pd.MultiIndex.from_tuples([(UTC_COLUMN, "")] + [(k, arrays.units[k]) for k in arrays.values],
                                                  names=["signal", "unit"])
    frame.attrs["units"] = {TIME_COLUMN: "s", **arrays.units}
    frame.attrs["signals"] = {k: {"type": s.type, "causality": s.causality, "description": s.description}
                              for k, s in arrays.signals.items()}
    return frame


def require_pandas():
    """pandas, or an error that says how to get it (``.arrays()`` works without it)."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency; a trimmed install may lack it
        raise SpacecosimError("pandas is not installed: `pip install pandas`, or use .arrays(...) for numpy "
                              "arrays") from None
    return pd


class Log:
    """An open spacecosim log for analysis (``orchestrator.open_log``): its signals as a DataFrame or arrays,
    and everything ``replay.reader.RunLog`` holds (``.run``, ``.fmus``, ``.events``, ``.status``, ``.raw``).
    Close it, or use it as a context manager."""

    def __init__(self, log: RunLog):
        self.raw = log

    @property
    def path(self) -> Path:
        return self.raw.path

    def catalog(self) -> list[Signal]:
        """Every recorded signal (``key``, ``unit``, ``type``, ``causality``, ``description``)."""
        return self.raw.signals()

    @property
    def units(self) -> dict[str, str]:
        """``{signal key: unit}`` of every recorded signal."""
        return {s.key: s.unit for s in self.raw.signals()}

    def select(self, *patterns: str | Iterable[str]) -> list[Signal]:
        """The signals matching the glob patterns (all with none); ``SpacecosimError`` naming the known signals
        when a pattern matches none."""
        return select_signals(self.raw, _patterns(patterns))

    def arrays(self, *patterns: str | Iterable[str]) -> SignalArrays:
        """The signals matching ``patterns`` (all with none) as numpy arrays (``SignalArrays``)."""
        return read_arrays(self.raw, self.select(*patterns))

    def signals(self, *patterns: str | Iterable[str], units_in_columns: bool = False) -> pd.DataFrame:
        """The signals matching ``patterns`` (all with none) as a DataFrame (``to_frame``)."""
        require_pandas()
        return to_frame(self.arrays(*patterns), units_in_columns=units_in_columns)

    def sim_time_span_s(self) -> tuple[float, float]:
        """The first and last log time as simulated seconds."""
        return ((self.raw.start_ns - self.raw.run.epoch_ns) / NS_PER_S,
                (self.raw.end_ns - self.raw.run.epoch_ns) / NS_PER_S)

    def __getattr__(self, name: str) -> Any:  # .run, .fmus, .events, .status, .provenance, … of the RunLog
        if name == "raw":
            raise AttributeError(name)
        return getattr(self.raw, name)

    def close(self) -> None:
        self.raw.close()

    def __enter__(self) -> Log:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"<Log {self.raw.path} ({self.raw.status}): {self.raw.run.scenario_name}, "
                f"{len(self.raw.signals())} signals, {self.raw.message_count} messages>")


def open_log(path: str | Path) -> Log:
    """Open a spacecosim log (finished, cut short or damaged: ``replay.reader.open_log``); ``RecordingError``
    when there is no such file, ``LogFormatError`` when it is not a spacecosim log."""
    if not isinstance(path, str | Path):
        from ..errors import Problem

        raise UsageError([Problem("open_log()", "path", f"the path of an MCAP log, got {type(path).__name__}")],
                         "arguments")
    return Log(open_run_log(path))
