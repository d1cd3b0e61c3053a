"""``Run.plot``: recorded signals against simulated time on matplotlib, one panel per signal or per unit.

The same layout as ``spacecosim replay plot`` (``replay.plot``: the time axis in s, h or days by the span, each
y axis labelled with its signal(s) and unit), drawn through pyplot so that a notebook shows the figure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import SpacecosimError
from ..replay.plot import PANEL_HEIGHT_IN, WIDTH_IN, _y_label, time_scale

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .signals import SignalArrays


def plot_arrays(arrays: SignalArrays, *, by_unit: bool = False, title: str | None = None) -> Figure:
    """A figure of ``arrays`` (String signals left out); ``SpacecosimError`` when nothing is left to draw."""
    import matplotlib.pyplot as plt
    import numpy as np

    signals = [s for s in arrays.signals.values() if s.type != "string"]
    if not signals or len(arrays) == 0:
        raise SpacecosimError("nothing to plot: " + ("no numeric signal chosen" if not signals else
                                                     "the log holds no message of these signals"))
    groups: dict[str, list] = {}
    for signal in signals:
        groups.setdefault(signal.unit if by_unit else signal.key, []).append(signal)
    t = arrays.sim_time_s
    divisor, unit = time_scale(float(t[-1] - t[0]))
    figure, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                                figsize=(WIDTH_IN, 1.2 + PANEL_HEIGHT_IN * len(groups)))
    for ax, group in zip(axes[:, 0], groups.values(), strict=True):
        for signal in group:
            y = np.asarray(arrays.values[signal.key], dtype=float)
            kept = ~np.isnan(y)
            if signal.type == "boolean":
                ax.step(t[kept] / divisor, y[kept], where="post", label=signal.key)
            else:
                ax.plot(t[kept] / divisor, y[kept], label=signal.key, linewidth=1.2)
        ax.set_ylabel(_y_label(group), fontsize=9)
        ax.grid(True, alpha=0.3)
        if len(group) > 1:
            ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel(f"simulated time since the epoch [{unit}]")
    if title:
        figure.suptitle(title, fontsize=11)
    figure.tight_layout()
    return figure
