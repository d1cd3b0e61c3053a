"""Communication steps with rollback: adaptive step size by step doubling, and events located by bisection.

Both need every slave to save and restore its state (FMI 2.0 §2.1.8: ``fmi2GetFMUstate``/``fmi2SetFMUstate``);
validation refuses a scenario that asks for them with an FMU that cannot.

**Step doubling** (the error test of Schierz, Arnold & Clauß 2012, "Co-simulation with communication step size
control in an FMI compatible master algorithm", §3, and of MasterSim's step-size control): from the saved state
at t the system takes one step of h (coupling outputs y₁), is rolled back, and takes two steps of h/2 (y₂). For
the first-order coupling of Jacobi and Gauss–Seidel with inputs held over a step, Richardson's estimate of the
local error of y₂ is (y₂ − y₁)/(2¹ − 1) = y₂ − y₁. Per coupling signal (the connected outputs) it is weighed by
``absolute_tolerance + tolerance·max(|y₁|, |y₂|)``; the largest weighed error, taken per unit step (times
``step``/h), is e. e ≤ 1: the two half steps are kept (the more accurate result) and the next step is
h·min(2, max(0.2, 0.9/e)) (the local error of a first-order method grows as h², Hairer, Nørsett & Wanner,
*Solving ODEs I*, §II.4, so its error per unit step as h); e > 1: the step is rolled back and retried with
h·max(0.2, min(0.9, 0.9/e)), never below ``min_step`` (a step at ``min_step`` is
accepted whatever its error, and counted). Steps stay on the integer-nanosecond grid and end exactly on the
stop time and on the time of every scheduled event.

**Bounded difference** (``error_test = "bounded-difference"``: the ``boundeddifference`` step-size constraint
of INTO-CPS's Maestro, ``VarStepConstraint.BoundedDifferenceConstraint``, with its abstol and reltol): the step
of h is taken once, and the change of each measured signal over it, |y(t + h) − y(t)|, is weighed by
``absolute_tolerance + tolerance·max(|y(t)|, |y(t + h)|)``; the largest weighed change e decides as above, with
the exponent of a change that grows as h: next step h·min(2, max(0.2, 0.9/e)). It bounds how far a signal
moves between two communication points — what an FMU that samples its inputs at the communication points (a
heating history, a peak) needs — where step doubling sees nothing: outputs that are algebraic in fresh inputs
are the same after one step or two. It measures the ``signals`` of the scenario (the connected outputs when
none are named) and costs one step per accepted step instead of three. It saves the states every
``save_every``-th step only (not before every step): to go back to the start of a later step, the saved
states are restored and the accepted steps since are taken again — the same steps from the same states, so
the same numbers, at the cost of re-stepping on a rejection (rare) instead of saving at every step (each
save pickles every FMU's whole state). A run with events saves at every step: an event's values, set
between two steps, are not re-applied by re-stepping.

**Peaks** (bounded difference with ``peak_tolerance``): a signal sampled at the communication points misses
the top of a peak that falls between two of them by up to |ÿ|·h²/8 (the largest gap between a parabola of
curvature ÿ and its chord of length h; e.g. Dahlquist & Björck, *Numerical Methods*, §4.2, the error of linear
interpolation), and bounding the change per step does not bound it: near the peak the signal hardly changes,
so the steps grow. With ``peak_tolerance`` the curvature is estimated by the second divided difference of the
last two accepted steps and the new one, ÿ ≈ 2(ẏ₁ − ẏ₀)/(h₀ + h₁) with ẏ the mean slopes, and the step must
also keep |ÿ|·h²/8 within ``peak_tolerance·max(|y(t)|, |y(t + h)|, absolute_tolerance/tolerance)``: the
sampled peak (its largest sample) is then within ``peak_tolerance`` of the continuous one, relative, to leading
order and wherever the steps fall, for every peak above absolute_tolerance/tolerance (the size at which the
change test's absolute and relative parts are equal: the signal's "small"; below it the bound is absolute).
This error grows as h², so its square root enters e beside the change (next step h·0.9/√e_peak). The first step
after the start, and after a located event, has no previous step and is judged by its change alone.

**Events** (``stop_when``): when the flag is true at the end of an accepted step [t, t + h] but was false at t,
the step is rolled back and the first time the flag is true is bracketed by bisection (each trial from the
state at t) until the bracket is narrower than ``event_tolerance``; the run then steps to the bracket's upper
end (the flag true there) and stops. A rejected or trial step leaves no trace: observers see accepted steps
only, and an accepted step's result is the same as stepping its halves on a fixed schedule.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TypedDict

from .algorithms import Algorithm, SlaveLinks
from .model import StepControl
from .slaves import Slave

GROWTH_MAX, SHRINK_MIN, SAFETY = 2.0, 0.2, 0.9
SAVE_EVERY = 8  # bounded difference: save the states every 8th step (docs/benchmarks.md, "Step control")


class Rollback:
    """The saved state of every slave and of the algorithm's value arrays, at one point of a run."""

    def __init__(self, slaves: Mapping[str, Slave], algorithm: Algorithm):
        self.slaves = list(slaves.values())
        self.ports = algorithm.ports
        self.states: list[object | None] = [None] * len(self.slaves)
        self.values: list[list] = []

    def save(self) -> None:
        self.states = [slave.save_state(into=state) for slave, state in zip(self.slaves, self.states, strict=True)]
        self.values = [port.values[:] for port in self.ports]

    def restore(self) -> None:
        for slave, state in zip(self.slaves, self.states, strict=True):
            slave.restore_state(state)
        for port, values in zip(self.ports, self.values, strict=True):
            port.values[:] = values

    def release(self) -> None:
        for slave, state in zip(self.slaves, self.states, strict=True):
            if state is not None:
                slave.release_state(state)
        self.states = [None] * len(self.slaves)


def coupling_signals(links: Mapping[str, SlaveLinks]) -> list[tuple[object, int]]:
    """(values array, index) of every connected output, once each: what the error test measures."""
    seen: dict[tuple[int, int], tuple[object, int]] = {}
    for link in links.values():
        for source, i, *_ in (*link.transfers, *link.scaled):
            seen.setdefault((id(source), i), (source, i))
    return list(seen.values())


class StepperState(TypedDict):
    """What the step controller carries from one accepted step to the next (a checkpoint's ``step_ns``,
    ``steps_rejected``, ``peak_slopes`` and ``previous_step_s``): the next step's size [ns], how many steps it
    has rejected, and for ``peak_tolerance`` the last accepted step's mean slopes [unit/s] and length [s], from
    which the next step's curvature bound is taken."""

    step_ns: int | None
    steps_rejected: int
    peak_slopes: list[float]
    previous_step_s: float


class AdaptiveStepper:
    """Takes accepted steps of adaptive size (``control``) or of the fixed size ``step_ns`` (``control`` None),
    from saved states; ``locate`` brackets the first time a flag is true to ``event_tolerance_ns``.

    It stays a driver of its own beside the algorithm rather than an ``Algorithm`` (docs/orchestrator.md, "The
    roles' state"): it wraps whichever algorithm the scenario names, deciding each step's size and going back
    when it rejects one, while the algorithm decides the order of the FMUs within a step."""

    def __init__(self, algorithm: Algorithm, slaves: Mapping[str, Slave], links: Mapping[str, SlaveLinks],
                 step_ns: int, control: StepControl | None, log_rejected: Callable[[int, str], None] | None = None,
                 extra_signals: Sequence[tuple[object, int]] = (), save_every: int = 1):
        self.algorithm = algorithm
        self.rollback = Rollback(slaves, algorithm)
        self.bounded = control is not None and control.error_test == "bounded-difference"
        chosen = extra_signals if self.bounded and extra_signals else (*coupling_signals(links), *extra_signals)
        measured = {(id(values), i): (values, i) for values, i in chosen}
        self.signals = list(measured.values())
        self._before = [0.0] * len(self.signals)  # the measured signals at the start of a step (bounded difference)
        # peak_tolerance: the mean slopes of the last accepted step and of the trial one, and the last step [s]
        self.peak_tolerance = control.peak_tolerance if self.bounded else None
        self._slopes = [0.0] * len(self.signals)
        self._trial_slopes = [0.0] * len(self.signals)
        self._previous_h_s = 0.0  # 0: no previous accepted step to estimate the curvature with
        self.control = control
        self.h_ns = self.reference_ns = step_ns
        self.rejected = 0
        self.log_rejected = log_rejected
        # States are saved at the start of every save_every-th accepted step; going back to the start of a later
        # one restores them and takes the accepted steps since again (``_back``: deterministic, so the same
        # numbers). Step doubling goes back at every step: it saves at every step.
        self.save_every = save_every if self.bounded else 1
        self.since_save: list[tuple[int, int]] | None = None  # accepted steps (start, end) [ns] since the save

    def export_state(self) -> StepperState:
        return {"step_ns": self.h_ns, "steps_rejected": self.rejected, "peak_slopes": list(self._slopes),
                "previous_step_s": self._previous_h_s}

    def import_state(self, state: StepperState) -> None:
        """The step size, the count and the last accepted step's slopes of a checkpoint (a checkpoint written
        before they were kept has none: the first step after it then goes without the curvature bound, as
        after an event); the states saved for rollback are saved anew at the next step (``advance``)."""
        self.h_ns, self.rejected = state["step_ns"], state["steps_rejected"]
        slopes = state.get("peak_slopes") or []
        if len(slopes) == len(self._slopes):
            self._slopes[:] = slopes
            self._previous_h_s = float(state.get("previous_step_s", 0.0))
        else:
            self._previous_h_s = 0.0

    def _step(self, t_ns: int, h_ns: int) -> bool:
        return self.algorithm.step_by(t_ns / 1e9, h_ns / 1e9)

    def _values(self) -> list[float]:
        return [values[i] for values, i in self.signals]

    def _doubled(self, t_ns: int, h_ns: int) -> tuple[bool, float]:
        """One step of h and two of h/2 from the saved state at t; the system is left after the two halves.
        Returns (alive, the weighed error estimate e)."""
        alive = self._step(t_ns, h_ns)
        coarse = self._values()
        self._back()
        half = h_ns // 2
        alive = self._step(t_ns, half) and alive
        alive = self._step(t_ns + half, h_ns - half) and alive
        fine = self._values()
        control = self.control
        error = 0.0
        for y1, y2 in zip(coarse, fine, strict=True):
            weight = control.absolute_tolerance + control.tolerance * max(abs(y1), abs(y2))
            error = max(error, abs(y2 - y1) / weight)
        return alive, error * self.reference_ns / h_ns  # per unit step: per scenario step

    def _bounded(self, t_ns: int, h_ns: int) -> tuple[bool, float]:
        """One step of h from t; returns (alive, the largest weighed change of a measured signal over it)."""
        before = self._before
        for j, (values, i) in enumerate(self.signals):
            before[j] = values[i]
        alive = self._step(t_ns, h_ns)
        control = self.control
        change = 0.0
        for y0, (values, i) in zip(before, self.signals, strict=True):
            y1 = values[i]
            weight = control.absolute_tolerance + control.tolerance * max(abs(y0), abs(y1))
            change = max(change, abs(y1 - y0) / weight)
        peak = self.peak_tolerance
        if peak is None:
            return alive, change
        h_s, h0_s = h_ns / 1e9, self._previous_h_s
        slopes, trial, curvature = self._slopes, self._trial_slopes, 0.0
        small = control.absolute_tolerance / control.tolerance
        for j, (y0, (values, i)) in enumerate(zip(before, self.signals, strict=True)):
            y1 = values[i]
            trial[j] = slope = (y1 - y0) / h_s
            if h0_s > 0.0:
                shortfall = abs(2.0 * (slope - slopes[j]) / (h0_s + h_s)) * h_s * h_s / 8.0
                curvature = max(curvature, shortfall / (peak * max(abs(y0), abs(y1), small)))
        return alive, max(change, curvature ** 0.5)

    def _accepted(self, h_ns: int) -> None:
        """Bounded difference with ``peak_tolerance``: the accepted step's slopes become the previous ones."""
        if self.peak_tolerance is not None:
            self._slopes, self._trial_slopes = self._trial_slopes, self._slopes
            self._previous_h_s = h_ns / 1e9

    def advance(self, t_ns: int, limit_ns: int | None) -> tuple[bool, int]:
        """One accepted step from t (not beyond ``limit_ns``); returns (alive, its end t + h [ns]).

        The system can go back to t (``_back``: a rejected step, ``locate``)."""
        since = self.since_save
        if since is None or len(since) >= self.save_every:
            self.rollback.save()
            self.since_save = []
        if self.control is None:
            h_ns = self.h_ns if limit_ns is None else min(self.h_ns, limit_ns - t_ns)
            self.since_save.append((t_ns, t_ns + h_ns))
            return self._step(t_ns, h_ns), t_ns + h_ns
        control = self.control
        while True:
            proposed = max(control.min_step_ns, min(self.h_ns, control.max_step_ns))
            h_ns = proposed if limit_ns is None else min(proposed, limit_ns - t_ns)
            alive, error = self._bounded(t_ns, h_ns) if self.bounded else self._doubled(t_ns, h_ns)
            factor = SAFETY / error if error > 0 else GROWTH_MAX
            if error <= 1.0 or h_ns <= control.min_step_ns or not alive:
                if h_ns == proposed:  # a whole step (not one cut short by the limit): its error sets the next
                    self.h_ns = round(h_ns * min(GROWTH_MAX, max(SHRINK_MIN, factor)))
                self._accepted(h_ns)
                self.since_save.append((t_ns, t_ns + h_ns))
                return alive, t_ns + h_ns
            self.rejected += 1
            if self.log_rejected is not None:
                self.log_rejected(t_ns, f"step of {h_ns / 1e9:.9g} s from t = {t_ns / 1e9:.10g} s rejected "
                                        f"(error estimate {error:.3g} × tolerance)")
            self._back()
            self.h_ns = max(control.min_step_ns, round(h_ns * max(SHRINK_MIN, min(SAFETY, factor))))

    def locate(self, t_ns: int, end_ns: int, flag: Callable[[], bool], tolerance_ns: int) -> tuple[bool, int]:
        """The flag was false at ``t_ns`` and is true at ``end_ns``: bisect from the saved state at t for the
        first time it is true, to ``tolerance_ns``; leaves the system there. Returns (alive, that time)."""
        self.since_save.pop()  # the step [t, end] is taken again, shorter
        low, high = t_ns, end_ns
        while high - low > tolerance_ns:
            middle = (low + high) // 2
            self._back()
            self._to(t_ns, middle)
            if flag():
                high = middle
            else:
                low = middle
        self._back()
        self.since_save.append((t_ns, high))
        self._previous_h_s = 0.0  # the located step is no step of the error test's
        return self._to(t_ns, high), high

    def _back(self) -> None:
        """The system back at the start of the current step: the saved states, then the accepted steps since."""
        self.rollback.restore()
        for start_ns, end_ns in self.since_save:
            self._to(start_ns, end_ns)

    def _to(self, t_ns: int, end_ns: int) -> bool:
        """From t to ``end_ns`` the way an accepted step of that size is taken (two halves with step control)."""
        h_ns = end_ns - t_ns
        if self.control is None or self.bounded:
            return self._step(t_ns, h_ns)
        half = h_ns // 2
        return self._step(t_ns, half) and self._step(t_ns + half, h_ns - half)

    def close(self) -> None:
        self.rollback.release()
