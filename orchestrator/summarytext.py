"""A run's summary as text: what ``spacecosim run`` and ``demo`` print, and a ``Run``'s ``str`` (docs/api.md).

A module of the lower layers (it knows only the summary and the scenario's ``[[report]]`` lines), so that the
commands and the Python API, which both print it, need not import each other for it.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .model import Scenario
    from .outcome import RunSummary


def duration(seconds: float) -> str:
    """``101730 s (1.18 d)``: simulated spans in seconds, with days or hours when that helps."""
    text = f"{seconds:,.10g} s"
    if abs(seconds) >= 86_400:
        return f"{text} ({seconds / 86_400:.2f} d)"
    if abs(seconds) >= 3_600:
        return f"{text} ({seconds / 3_600:.2f} h)"
    return text


def real_time(speed: float) -> str:
    """``(13,593× real time)``, ``(2.5× real time)``, ``(0.4× real time)``: simulated seconds per wall second,
    whole above 100, else to 3 significant digits (a run slower than the clock is not "0×")."""
    if not speed > 0 or not math.isfinite(speed):
        return ""
    return f" ({speed:,.0f}× real time)" if speed >= 100 else f" ({speed:.3g}× real time)"


def print_summary(summary: RunSummary, scenario: Scenario, stream=None) -> None:
    stream = sys.stdout if stream is None else stream  # the stdout of the call, not of the import
    wall = summary.wall_time_s
    print(f"{summary.scenario}: {summary.status} — {summary.message}", file=stream)
    print(f"  simulated {duration(summary.sim_end_s - summary.sim_start_s)} in {summary.steps} steps, "
          f"wall {wall:.2f} s{real_time(summary.speed)}", file=stream)
    for line in scenario.report:
        value = summary.outputs.get(str(line.signal))
        text = format(value, line.format) if value is not None and not isinstance(value, str) else str(value)
        print(f"  {line.label}: {text}", file=stream)
    if summary.log_path:
        print(f"  log: {summary.log_path}", file=stream)
