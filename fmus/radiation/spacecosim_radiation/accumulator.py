"""Dose accumulator: exact cumulative dose and exact trailing 30-day and 365-day doses over held-r steps.

Each :meth:`DoseAccumulator.advance` integrates the GCR and SPE dose exactly over the step with r held
(:meth:`.RadiationEnvironment.step_dose_rem`) and appends a step record ``(t_start, t_end, r, onset,
cumulative dose at the start, cumulative dose at the end)`` to one table of step records that the trailing
windows share (:class:`StepRecords`: one float64 row per step, one first row per window).

Trailing window of width W at time t: ``D_W(t) = C(t) − C(t − W)``, with C the cumulative dose. Records that
ended at or before ``t − W`` leave the window from the left; the oldest record left straddles ``t − W`` (or starts
after it, at the beginning of the run), and ``C(t − W) = C_start + dose over [t_start, t − W]`` re-integrated
exactly with that record's r and onset. The window dose is therefore exact to rounding (~1e-14 rem), not an
approximation by whole steps, whatever the step size; memory is one record per step inside the window
(W / h records: 8 760 for hourly steps over 365 days). Before t0 + W the window is the whole run.

``dose_30day_max_rem`` and ``dose_365day_max_rem`` are the largest window doses seen at the communication
points (a maximum between two points, possible during an SPE, is not resolved; use steps ≲ 1 h during an SPE).
"""

from __future__ import annotations

import numpy as np

from .errors import RadiationParameterError
from .model import RadiationEnvironment
from .spe import check_distance
from .units import SECONDS_PER_DAY

WINDOW_30DAY_S = 30.0 * SECONDS_PER_DAY
WINDOW_365DAY_S = 365.0 * SECONDS_PER_DAY


class DoseAccumulator:
    """Integrates the dose over successive steps; all state is public attributes read after each step.

    Parameters
    ----------
    environment : RadiationEnvironment
        Rates and exact step doses.
    t0_s : float
        Start time [s since the epoch].
    distance_au : float
        Solar distance at the start, for the rates reported before the first step [AU].
    onset_s : float
        SPE onset [s since the epoch]; negative for none.

    Attributes
    ----------
    t_s, gcr_dose_rem, spe_dose_rem, cumulative_dose_rem, dose_30day_rem, dose_365day_rem,
    dose_30day_max_rem, dose_365day_max_rem, gcr_rate_rem_per_s, spe_rate_rem_per_s, spe_scale_factor,
    solar_activity_index, distance_au
        State after the last step; rates are at ``t_s`` with the step's held r.
    """

    def __init__(self, environment: RadiationEnvironment, t0_s: float = 0.0, distance_au: float = 1.0,
                 onset_s: float = -1.0):
        self.environment = environment
        self.t0_s = float(t0_s)
        self.t_s = self.t0_s
        self.gcr_dose_rem = 0.0
        self.spe_dose_rem = 0.0
        self.cumulative_dose_rem = 0.0
        self.dose_30day_rem = 0.0
        self.dose_365day_rem = 0.0
        self.dose_30day_max_rem = 0.0
        self.dose_365day_max_rem = 0.0
        self._records = StepRecords(2)  # window 0: 30 days, window 1: 365 days
        self._update_rates(check_distance(distance_au), onset_s)

    def _update_rates(self, distance_au: float, onset_s: float) -> None:
        env = self.environment
        self.distance_au = distance_au
        self.gcr_rate_rem_per_s = env.gcr_rate_rem_per_s(self.t_s, distance_au)
        self.spe_rate_rem_per_s = env.spe_rate_rem_per_s(self.t_s, distance_au, onset_s)
        self.spe_scale_factor = env.scale_factor(distance_au)
        self.solar_activity_index = env.activity_index(self.t_s)

    def advance(self, t_end_s: float, distance_au: float, onset_s: float) -> None:
        """Integrate from the current time to ``t_end_s`` with r held at ``distance_au``.

        Raises
        ------
        RadiationParameterError
            ``t_end_s`` before the current time; ``distance_au`` <= 0 or not finite.
        """
        t_start = self.t_s
        dt = t_end_s - t_start
        if dt < 0.0:
            raise RadiationParameterError("t_end_s", t_end_s, f"must not be before the current time {t_start!r} s")
        gcr, spe = self.environment.step_dose_rem(t_start, dt, distance_au, onset_s)
        c_start = self.cumulative_dose_rem
        self.gcr_dose_rem += gcr
        self.spe_dose_rem += spe
        c_end = self.gcr_dose_rem + self.spe_dose_rem
        self.cumulative_dose_rem = c_end
        self.t_s = t_end_s
        if dt > 0.0:
            records = self._records
            records.append(t_start, t_end_s, distance_au, onset_s, c_start, c_end)
            self.dose_30day_rem = self._window_dose(0, t_end_s - WINDOW_30DAY_S, c_end)
            self.dose_365day_rem = self._window_dose(1, t_end_s - WINDOW_365DAY_S, c_end)
            if self.dose_30day_rem > self.dose_30day_max_rem:
                self.dose_30day_max_rem = self.dose_30day_rem
            if self.dose_365day_rem > self.dose_365day_max_rem:
                self.dose_365day_max_rem = self.dose_365day_rem
        self._update_rates(distance_au, onset_s)

    def _window_dose(self, window: int, cutoff_s: float, c_now: float) -> float:
        t_start, _, r, onset, c_start, _ = self._records.first_ending_after(window, cutoff_s)
        if cutoff_s <= t_start:
            return c_now - c_start
        gcr, spe = self.environment.step_dose_rem(t_start, cutoff_s - t_start, r, onset)
        return c_now - (c_start + gcr + spe)


class StepRecords:
    """Step records ``(t_start [s], t_end [s], r [AU], onset [s], C_start [rem], C_end [rem])`` in one float64
    table, with the first row still inside each of ``windows`` trailing windows.

    The rows the widest window has left are dropped when they are half the table; pickling (the FMU state)
    copies the live rows only, as one block of memory (a deque of tuples pickled element by element made
    saving the state cost more than the step). Values read back are the Python floats that were appended.
    """

    COLUMNS = 6

    def __init__(self, windows: int, capacity: int = 256):
        self.rows = np.empty((capacity, self.COLUMNS))
        self.count = 0
        self.first = [0] * windows

    def append(self, *record: float) -> None:
        if self.count == len(self.rows):
            self._make_room()
        self.rows[self.count] = record
        self.count += 1

    def first_ending_after(self, window: int, cutoff_s: float) -> list[float]:
        """The oldest record of ``window`` that ends after ``cutoff_s`` (the records before it leave the window);
        there is one: the last appended record ends after the cutoff."""
        first, rows = self.first[window], self.rows
        while first < self.count - 1 and rows[first, 1] <= cutoff_s:
            first += 1
        self.first[window] = first
        return rows[first].tolist()

    def _make_room(self) -> None:
        dropped = min(self.first)
        live = self.rows[dropped:self.count]
        if dropped < len(self.rows) // 2:
            self.rows = np.empty((2 * len(self.rows), self.COLUMNS))
        self.rows[:len(live)] = live.copy()
        self.count = len(live)
        self.first = [first - dropped for first in self.first]

    def __getstate__(self) -> dict[str, object]:
        dropped = min(self.first)
        return {"rows": self.rows[dropped:self.count].copy(), "first": [f - dropped for f in self.first]}

    def __setstate__(self, state: dict[str, object]) -> None:
        live = state["rows"]
        self.rows = np.empty((max(256, 2 * len(live)), self.COLUMNS))
        self.rows[:len(live)] = live
        self.count = len(live)
        self.first = list(state["first"])
