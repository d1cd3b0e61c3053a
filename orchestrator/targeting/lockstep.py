"""Lockstep: solvers that ask for one run at a time, batched so that their runs go out together.

scipy's solvers call their function one point at a time (``brentq``), or a map over a Jacobian's columns
(``least_squares(workers=…)``). To run the points of several solvers at once — the brackets of one scan, the
rows of Table 1 — each solver runs in a thread of its own and its function calls ``Lockstep.request``, which
blocks. The main thread waits until every solver thread is blocked (waiting for runs, or for child solvers
started with ``map``), then runs every pending request as one batch (``run_batch``, the sweep engine) and wakes
them. So the batches are the same from one run of the program to the next (no timing enters them), which keeps
the evaluations, and so the cache, reproducible.

Only the main thread runs batches: Ctrl-C (KeyboardInterrupt) lands there, and then every pending and later
request raises ``Interrupted`` in its solver thread, which ends with what it has.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any


class Interrupted(Exception):
    """Raised in a solver thread when the targeting was interrupted (Ctrl-C, SIGTERM)."""


@dataclass
class _Request:
    items: list[Any]
    result: list[Any] = field(default_factory=list)
    error: BaseException | None = None
    done: bool = False


@dataclass
class Outcome:
    """What one function given to ``Lockstep.map`` returned, or the exception it raised."""

    value: Any = None
    error: BaseException | None = None


@dataclass
class _Group:
    remaining: int
    resumes_parent: bool  # a solver thread waits for this group: it runs again when the group is done


class Lockstep:
    """Runs functions in threads and their ``request``s in batches (``run_batch(items) -> results``, in order)."""

    def __init__(self, run_batch: Callable[[list[Any]], list[Any]]):
        self._run_batch = run_batch
        self._cond = threading.Condition()
        self._running = 0  # threads executing (neither waiting for a batch nor for their children)
        self._pending: list[_Request] = []
        self.interrupted = False
        self.batches = 0

    # -- in solver threads
    def request(self, items: Sequence[Any]) -> list[Any]:
        """The results of ``items``, run in the next batch; blocks until then. Raises ``Interrupted`` after
        Ctrl-C, or the batch's error."""
        if not items:
            return []
        request = _Request(list(items))
        with self._cond:
            if self.interrupted:
                raise Interrupted
            self._pending.append(request)
            self._running -= 1
            self._cond.notify_all()
            while not request.done:
                self._cond.wait()
        if request.error is not None:
            raise request.error
        return request.result

    def map(self, functions: Sequence[Callable[[], Any]]) -> list[Outcome]:
        """Run ``functions`` each in a thread of its own, their requests batched together; wait for all of
        them. From the main thread this drives the batches (``run``)."""
        if threading.current_thread() is threading.main_thread():
            return self.run(functions)
        if not functions:
            return []
        group = _Group(len(functions), resumes_parent=True)
        with self._cond:
            self._running += len(functions) - 1  # this thread waits; its children run
        outcomes = self._start(functions, group)
        with self._cond:
            while group.remaining:
                self._cond.wait()
        return outcomes

    # -- in the main thread
    def run(self, functions: Sequence[Callable[[], Any]]) -> list[Outcome]:
        """Run ``functions`` in threads and their requests in batches until every one has returned."""
        if not functions:
            return []
        group = _Group(len(functions), resumes_parent=False)
        with self._cond:
            self._running += len(functions)
        outcomes = self._start(functions, group)
        while True:
            try:
                with self._cond:
                    while self._running > 0:
                        self._cond.wait(0.5)
                    batch, self._pending = self._pending, []
                    if not batch:  # nothing runs, nothing waits for runs: every thread has returned
                        break
                self._deliver(batch)
            except KeyboardInterrupt:
                self.interrupt()
        return outcomes

    def interrupt(self) -> None:
        """Fail every pending and later request with ``Interrupted``."""
        with self._cond:
            self.interrupted = True
            self._fail(self._pending, Interrupted())
            self._pending = []

    # -- internals
    def _start(self, functions: Sequence[Callable[[], Any]], group: _Group) -> list[Outcome]:
        outcomes = [Outcome() for _ in functions]

        def body(function: Callable[[], Any], outcome: Outcome) -> None:
            try:
                outcome.value = function()
            except BaseException as exc:  # noqa: BLE001 - handed to the caller of map/run
                outcome.error = exc
            finally:
                with self._cond:
                    self._running -= 1
                    group.remaining -= 1
                    if group.remaining == 0 and group.resumes_parent:
                        self._running += 1
                    self._cond.notify_all()

        for function, outcome in zip(functions, outcomes, strict=True):
            threading.Thread(target=body, args=(function, outcome), daemon=True, name="target-solver").start()
        return outcomes

    def _deliver(self, batch: list[_Request]) -> None:
        items = [item for request in batch for item in request.items]
        try:
            results = self._run_batch(items)
        except KeyboardInterrupt:
            with self._cond:
                self.interrupted = True
                self._fail(batch, Interrupted())
            return
        except BaseException as exc:  # noqa: BLE001 - the solvers end with it (Interrupted included)
            with self._cond:
                self.interrupted = self.interrupted or isinstance(exc, Interrupted)
                self._fail(batch, exc)
            return
        self.batches += 1
        with self._cond:
            start = 0
            for request in batch:
                request.result = results[start:start + len(request.items)]
                start += len(request.items)
                request.done = True
                self._running += 1
            self._cond.notify_all()

    def _fail(self, requests: list[_Request], error: BaseException) -> None:
        """(With the lock held.) Wake ``requests`` with ``error``."""
        for request in requests:
            request.error, request.done = error, True
            self._running += 1
        self._cond.notify_all()
