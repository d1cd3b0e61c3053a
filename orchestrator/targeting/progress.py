"""Progress of a targeting on a terminal: runs done, from the cache, batches (tqdm); silent when not a terminal."""

from __future__ import annotations

import sys


class TargetProgress:
    """A counter bar over the runs (their number is not known in advance); ``batch`` after each batch."""

    def __init__(self, name: str, enabled: bool = True):
        self._bar = None
        self.batches = 0
        from ..progress import interactive, make_bar

        if enabled and interactive():
            self._bar = make_bar(total=None, desc=f"target {name}", unit="run", dynamic_ncols=True, file=sys.stderr,
                             bar_format="{desc}: {n} runs{postfix} [{elapsed}]")

    def batch(self, service) -> None:
        self.batches += 1
        if self._bar is not None:
            self._bar.n = service.ran + service.cached
            self._bar.set_postfix_str(f", {service.cached} from the cache, {self.batches} batches", refresh=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
