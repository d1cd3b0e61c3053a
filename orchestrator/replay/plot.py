"""``replay plot``: signals of a log against simulated time, one panel per signal (or per unit), as a PNG.

The x axis is simulated time since the scenario epoch, in s, h or days depending on the span; each y axis is
labelled with its signal(s) and unit. Scheduled events are marked by dotted vertical lines. matplotlib runs on
its Agg backend (no display needed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from ..errors import SpacecosimError
from .columns import series
from .reader import NS_PER_S, RunLog, Signal

TIME_SCALES = ((2 * 3600.0, 1.0, "s"), (5 * 86_400.0, 3600.0, "h"), (math.inf, 86_400.0, "days"))
PANEL_HEIGHT_IN = 2.2
WIDTH_IN = 10.0


def time_scale(span_s: float) -> tuple[float, str]:
    """The divisor and unit of the time axis for a span of simulated seconds: s up to 2 h, h up to 5 days,
    then days."""
    for limit, divisor, unit in TIME_SCALES:
        if span_s <= limit:
            return divisor, unit
    return TIME_SCALES[-1][1:]  # pragma: no cover


def plot(log: RunLog, signals: Sequence[Signal], output: Path, *, by_unit: bool = False,
         title: str | None = None, dpi: int = 120) -> Path:
    """Draw ``signals`` into the PNG ``output`` (one panel per signal, or per unit with ``by_unit``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = series(log, signals)
    panels: list[list[Signal]] = []
    if by_unit:
        groups: dict[str, list[Signal]] = {}
        for signal in signals:
            groups.setdefault(signal.unit, []).append(signal)
        panels = list(groups.values())
    else:
        panels = [[s] for s in signals]
    all_times = [t for times, _ in data.values() for t in times]
    if not all_times:
        raise SpacecosimError(f"{log.path.name} holds no message of {', '.join(s.key for s in signals)}")
    t0, t1 = min(all_times), max(all_times)
    divisor, unit = time_scale(t1 - t0)
    figure, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False,
                                figsize=(WIDTH_IN, 1.2 + PANEL_HEIGHT_IN * len(panels)))
    for ax, group in zip(axes[:, 0], panels, strict=True):
        for signal in group:
            times, values = data[signal.key]
            x = [t / divisor for t in times]
            if signal.type == "boolean":
                ax.step(x, values, where="post", label=signal.key)
            else:
                ax.plot(x, values, label=signal.key, linewidth=1.2)
        for event in log.events:
            if t0 <= event.at_ns / NS_PER_S <= t1:
                ax.axvline(event.at_ns / NS_PER_S / divisor, color="0.5", linestyle=":", linewidth=1)
        ax.set_ylabel(_y_label(group), fontsize=9)
        if len(group) == 1 and group[0].description:
            ax.set_title(f"{group[0].key}: {group[0].description}", loc="left", fontsize=8, color="0.3")
        ax.grid(True, alpha=0.3)
        if len(group) > 1:
            ax.legend(fontsize=8, loc="best")
        ax.ticklabel_format(axis="y", useOffset=False, style="sci", scilimits=(-3, 4))
    axes[-1, 0].set_xlabel(f"simulated time since the epoch [{unit}]")
    axes[-1, 0].set_xlim(t0 / divisor, t1 / divisor)
    run = log.run
    heading = title or f"{run.scenario_name} — epoch {run.epoch_utc}"
    if log.status != "finished":
        heading += f" (log {log.status})"
    figure.suptitle(heading, fontsize=11)
    if log.events:
        figure.text(0.99, 0.005, "dotted lines: scheduled events", ha="right", va="bottom", fontsize=7,
                    color="0.4")
    figure.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=dpi)
    plt.close(figure)
    return output


def _y_label(group: Sequence[Signal]) -> str:
    units = {s.unit for s in group}
    unit = units.pop() if len(units) == 1 else ""
    names = ", ".join(s.key for s in group) if len(group) <= 3 else f"{len(group)} signals"
    return f"{names} [{unit}]" if unit else names
