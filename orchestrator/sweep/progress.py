"""Progress of a sweep on a terminal or in a notebook: cases done, failed, estimated time left (tqdm); quiet
elsewhere."""

from __future__ import annotations

import sys

from ..progress import interactive, make_bar
from .results import CaseResult


class SweepProgress:
    """A bar over the cases to run; ``note`` prints a line above it (or to stderr when there is no bar)."""

    def __init__(self, name: str, total: int, enabled: bool = True):
        self.done = 0
        self.failed = 0
        self._bar = None
        if enabled and interactive() and total > 0:
            self._bar = make_bar(total=total, desc=name, unit="case", dynamic_ncols=True, file=sys.stderr,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} cases{postfix} "
                                        "[{elapsed}<{remaining}]")
            self._bar.set_postfix_str("0 failed", refresh=True)

    def update(self, result: CaseResult) -> None:
        self.done += 1
        if not result.ok:
            self.failed += 1
        if self._bar is not None:
            self._bar.set_postfix_str(f"{self.failed} failed", refresh=False)
            self._bar.update(1)

    def note(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
