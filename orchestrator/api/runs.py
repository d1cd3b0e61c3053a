"""``run(scenario, …) -> Run``: one co-simulation from Python, what ``spacecosim run`` does (docs/api.md).

``run`` and ``spacecosim run`` (orchestrator/commands/run.py) are thin callers of the same two functions:
``load_source`` (orchestrator/sources.py: a scenario file with its overrides, or an SSP package imported first)
and ``execute`` (a loaded scenario and the run's options to a finished ``Run``). ``run`` checks the keyword
options a notebook user reaches for (the project's ``UsageError``); the CLI checks its output paths and
checkpoint options, then prints the ``Run``'s summary. A ``Run`` wraps the ``RunSummary`` of
``execution.run_scenario``: its status, outputs and statistics, its recorded signals read back from the log
(``signals``, ``arrays``), a plot and a Jupyter representation.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import Problem, RunError, UsageError
from ..model import Scenario, Value
from ..outcome import RunSummary
from ..sources import load_source

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from ..checkpoint import Checkpoint
    from .signals import Log, SignalArrays

AUTO = "auto"  # log=AUTO: logs/<name>-<UTC stamp>.mcap (or in output_dir)
WHERE = "run()"  # the "file" of the problems with run()'s own arguments


def check_overrides(values: Any, argument: str, where: str = WHERE) -> dict[str, Value]:
    """``{"fmu.parameter" or "simulation.key": bool | int | float | str}``, checked: one ``UsageError`` lists every
    key or value of another kind."""
    if values is None:
        return {}
    if not isinstance(values, Mapping):
        raise UsageError([Problem(where, argument, f"a mapping {{'fmu.parameter': value}}, got "
                                  f"{type(values).__name__}")], "arguments")
    problems = []
    for key, value in values.items():
        if not isinstance(key, str) or "." not in key:
            problems.append(Problem(where, f"{argument}[{key!r}]", "a key is 'fmu.parameter' or 'simulation.key'"))
        elif not isinstance(value, bool | int | float | str):
            problems.append(Problem(where, f"{argument}[{key!r}]", f"a value is a bool, int, float or str, got "
                                    f"{type(value).__name__}"))
    if problems:
        raise UsageError(problems, "arguments")
    return dict(values)


def _check_arguments(scenario: Any, stop: Any, isolation: Any, log: Any, output_dir: Any, progress: Any,
                     fmi: Any) -> list[Problem]:
    problems = []
    if not isinstance(scenario, str | os.PathLike | Scenario):
        problems.append(Problem(WHERE, "scenario", f"a scenario file (.toml), an SSP package, or a Scenario, got "
                                f"{type(scenario).__name__}"))
    if stop is not None and (isinstance(stop, bool) or not isinstance(stop, int | float)):
        problems.append(Problem(WHERE, "stop", f"simulated seconds (a number), got {type(stop).__name__}"))
    if isolation is not None and not isinstance(isolation, str):
        problems.append(Problem(WHERE, "isolation", f"a string (\"process\", \"none\"), got "
                                f"{type(isolation).__name__}"))
    if log is not None and log != AUTO and not isinstance(log, str | os.PathLike):
        problems.append(Problem(WHERE, "log", f"'auto', a path or None (no log), got {type(log).__name__}"))
    if output_dir is not None and not isinstance(output_dir, str | os.PathLike):
        problems.append(Problem(WHERE, "output_dir", f"a folder path, got {type(output_dir).__name__}"))
    if not isinstance(progress, bool):
        problems.append(Problem(WHERE, "progress", f"True or False, got {type(progress).__name__}"))
    if fmi not in (2, 3) or isinstance(fmi, bool):
        problems.append(Problem(WHERE, "fmi", f"2 or 3, got {fmi!r}"))
    return problems


def run(scenario: str | Path | Scenario, set: Mapping[str, Value] | None = None, *,  # noqa: A002 - the CLI's --set
        stop: float | None = None, isolation: str | None = None, log: str | Path | None = AUTO,
        output_dir: str | Path | None = None, progress: bool = True, fmi: int = 2) -> Run:
    """Run a scenario to its end and return the ``Run``; what ``spacecosim run SCENARIO --set …`` does.

    ``set``: overrides ``{"fmu.parameter": value, "simulation.key": value}``; ``stop`` [s] and ``isolation``
    (``"process"``, ``"none"``) are ``simulation.stop`` and ``simulation.isolation``. ``log``: ``"auto"``
    (``logs/<name>-<UTC stamp>.mcap``, or in ``output_dir``), a path, or None (no log). ``progress``: a bar on a
    terminal or in a notebook. ``scenario`` may be a loaded ``Scenario`` (then without ``set``/``stop``/
    ``isolation``).

    Raises the project's errors (orchestrator/errors.py): ``UsageError`` for arguments of the wrong kind,
    ``ScenarioError`` for a bad scenario or override, ``RunFailed`` when an FMU fails and ``RunInterrupted``
    on Ctrl-C (both carry ``.summary`` and ``.run``; the log is finished and readable).
    """
    problems = _check_arguments(scenario, stop, isolation, log, output_dir, progress, fmi)
    if problems:
        raise UsageError(problems, "arguments")
    overrides = check_overrides(set, "set")
    if stop is not None:
        overrides["simulation.stop"] = stop
    if isolation is not None:
        overrides["simulation.isolation"] = isolation
    if isinstance(scenario, Scenario):
        if overrides:
            raise UsageError([Problem(WHERE, "set", "a loaded Scenario takes no overrides: pass its file instead")],
                             "arguments")
        loaded = scenario
    else:
        loaded = load_source(scenario, overrides, fmi=fmi)
    return execute(loaded, log=log, output_dir=output_dir, progress=progress)


def execute(scenario: Scenario, *, log: str | Path | None = AUTO, output_dir: str | Path | None = None,
            progress: bool = True, overwrite: bool = False, checkpoint_every_ns: int | None = None,
            resume: Checkpoint | None = None) -> Run:
    """Run a loaded scenario to its end and return the ``Run``: the one path of ``run()`` and of
    ``spacecosim run`` (orchestrator/commands/run.py) from a scenario and the run's options to a finished run
    (``execution.run_scenario``). ``log``: ``"auto"``, a path, or None (no log); ``overwrite`` lets it replace
    a file; ``checkpoint_every_ns`` and ``resume`` (a ``checkpoint.Checkpoint``) are ``--checkpoint-every`` and
    ``--resume``, checked by the caller. ``RunFailed`` and ``RunInterrupted`` carry ``.run`` as well as
    ``.summary``."""
    from ..execution import run_scenario

    path = None if log is None or log == AUTO else Path(log)
    try:
        summary = run_scenario(scenario, None if output_dir is None else Path(output_dir), log_path=path,
                               record=log is not None, progress=progress, checkpoint_every_ns=checkpoint_every_ns,
                               resume=resume, overwrite=overwrite)
    except RunError as exc:
        exc.run = Run(exc.summary, scenario)
        raise
    return Run(summary, scenario)


@dataclass
class Run:
    """A finished run: ``summary`` (orchestrator.outcome.RunSummary) and the ``scenario`` it ran."""

    summary: RunSummary
    scenario: Scenario

    @property
    def name(self) -> str:
        return self.summary.scenario

    @property
    def status(self) -> str:
        """``completed``, ``stopped`` (a ``stop_when`` fired), ``failed``, ``interrupted``…"""
        return str(self.summary.status)

    @property
    def ok(self) -> bool:
        return self.summary.ok

    @property
    def message(self) -> str:
        return self.summary.message

    @property
    def outputs(self) -> dict[str, Value]:
        """The last value of every output, ``{"fmu.variable": value}``."""
        return self.summary.outputs

    @property
    def statistics(self) -> dict[str, Any]:
        """Steps, simulated span [s], wall, set-up and stepping time [s], speed, messages recorded."""
        return self.summary.to_dict()["statistics"]

    @property
    def log_path(self) -> Path | None:
        return Path(self.summary.log_path) if self.summary.log_path else None

    @property
    def units(self) -> dict[str, str]:
        """``{"fmu.variable": unit}`` of every output (from the FMUs' model descriptions)."""
        return {f"{fmu}.{name}": variable.unit or ""
                for fmu, instance in self.scenario.fmus.items()
                for name, variable in instance.model.variables.items()
                if f"{fmu}.{name}" in self.summary.outputs}

    def to_dict(self) -> dict[str, Any]:
        """The summary as ``--summary-json`` writes it."""
        return self.summary.to_dict()

    def report(self) -> list[tuple[str, str]]:
        """The scenario's ``[[report]]`` lines as ``(label, formatted value)``, as ``spacecosim run`` prints them."""
        lines = []
        for line in self.scenario.report:
            value = self.summary.outputs.get(str(line.signal))
            lines.append((line.label, format(value, line.format)
                          if value is not None and not isinstance(value, str) else str(value)))
        return lines

    # ------------------------------------------------------------------ the recorded signals
    def open_log(self) -> Log:
        """The run's log (``orchestrator.open_log``); a ``RecordingError`` for a run without one."""
        from ..errors import RecordingError
        from .signals import open_log

        if self.log_path is None:
            raise RecordingError(f"{self.name} was run without a log (log=None): nothing to read back")
        return open_log(self.log_path)

    def signals(self, *patterns: str | Iterable[str], units_in_columns: bool = False) -> pd.DataFrame:
        """The recorded signals matching the glob ``patterns`` (all with none) as a DataFrame indexed by
        simulated time [s] (``Log.signals``)."""
        with self.open_log() as log:
            return log.signals(*patterns, units_in_columns=units_in_columns)

    def arrays(self, *patterns: str | Iterable[str]) -> SignalArrays:
        """The same as numpy arrays, without pandas (``Log.arrays``)."""
        with self.open_log() as log:
            return log.arrays(*patterns)

    def plot(self, *patterns: str | Iterable[str], by_unit: bool = False, title: str | None = None) -> Figure:
        """The recorded signals matching ``patterns`` against simulated time, one panel per signal (or per unit
        with ``by_unit``), on matplotlib (pyplot: a notebook shows it, a script calls ``plt.show()``)."""
        from .plots import plot_arrays

        return plot_arrays(self.arrays(*patterns), by_unit=by_unit,
                           title=title or f"{self.name}: {self.status} — {self.message}")

    # ------------------------------------------------------------------ how it shows
    def __str__(self) -> str:
        import io

        from ..summarytext import print_summary

        text = io.StringIO()
        print_summary(self.summary, self.scenario, text)
        return text.getvalue().rstrip("\n")

    def __repr__(self) -> str:
        return f"<Run {self.name}: {self.status}, {self.summary.steps} steps, log {self.summary.log_path}>"

    def _repr_html_(self) -> str:
        """Status, time, the key outputs (the ``[[report]]`` lines, else the first outputs) and a link to the log."""
        e = html.escape
        s = self.summary
        colour = "#2a7" if self.ok else "#c33"
        rows = [("status", f"<b style='color:{colour}'>{e(self.status)}</b> — {e(self.message)}"),
                ("simulated", e(f"{s.sim_end_s - s.sim_start_s:,.10g} s in {s.steps} steps, "
                                f"wall {s.wall_time_s:.2f} s"))]
        key_outputs = self.report() or [(key, _short(value)) for key, value in list(s.outputs.items())[:12]]
        rows += [(e(label), e(text)) for label, text in key_outputs]
        if self.log_path is not None:
            rows.append(("log", f"<a href='{e(_link(self.log_path))}' target='_blank'>{e(str(self.log_path))}</a>"))
        body = "".join(f"<tr><th style='text-align:left'>{label}</th><td style='text-align:left'>{value}</td></tr>"
                       for label, value in rows)
        return f"<div><b>{e(self.name)}</b><table>{body}</table></div>"


def _short(value: Any) -> str:
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:.6g}"
    return str(value)


def _link(path: Path) -> str:
    """The log's path relative to the working directory (where Jupyter serves files from) if below it, else a
    file URI."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.resolve().as_uri()
