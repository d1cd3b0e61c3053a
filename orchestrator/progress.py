"""Progress of a run on a terminal or in a notebook: simulated time, wall time and speed (tqdm); silent
elsewhere (a pipe, a log file). ``interactive`` and ``make_bar`` are shared by the sweep and target bars."""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

REFRESH_S = 0.2


def in_notebook() -> bool:
    """True inside a Jupyter kernel (an IPython kernel app), where stderr is no terminal but a bar renders."""
    shell = sys.modules.get("IPython")
    if shell is None or "ipykernel" not in sys.modules:
        return False
    try:
        ip = shell.get_ipython()
    except AttributeError:  # pragma: no cover - an IPython too old to have get_ipython at the top
        return False
    return ip is not None and "IPKernelApp" in getattr(ip, "config", {})


def interactive() -> bool:
    """A bar is shown: stderr is a terminal, or this is a notebook."""
    return sys.stderr.isatty() or in_notebook()


def make_bar(**options) -> tqdm:
    """A tqdm bar: ``tqdm.auto``'s (a widget) in a notebook, the terminal's otherwise. The widget needs
    ipywidgets; without it the terminal bar is used, which a notebook shows as text."""
    if in_notebook():
        try:
            from tqdm.auto import tqdm as auto

            return auto(**options)
        except ImportError:  # tqdm.notebook: "IProgress not found" (no ipywidgets)
            pass
    return tqdm(**options)


class Progress:
    """A progress bar over simulated time; ``tick`` is cheap and called every few steps."""

    def __init__(self, name: str, start_ns: int, stop_ns: int | None, enabled: bool):
        self.enabled = enabled and interactive()
        self._bar = None
        self._start_ns = start_ns
        self._next_refresh = 0.0
        if self.enabled:
            total = None if stop_ns is None else (stop_ns - start_ns) / 1e9
            self._bar = make_bar(total=total, desc=name, unit="sim s", unit_scale=True, dynamic_ncols=True,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.6g}/{total:.6g} s "
                                        "[{elapsed}<{remaining}, {rate_fmt}]" if total else None)

    def tick(self, t_ns: int) -> None:
        if self._bar is None:
            return
        now = time.monotonic()
        if now >= self._next_refresh:
            self._next_refresh = now + REFRESH_S
            self._bar.n = (t_ns - self._start_ns) / 1e9
            self._bar.refresh()

    def close(self, t_ns: int) -> None:
        if self._bar is not None:
            self._bar.n = (t_ns - self._start_ns) / 1e9
            self._bar.close()
            self._bar = None
