"""The stepper that the FMU drives, and the one-call case runner.

:class:`TetherSimulation` integrates Eq. (1) with one DOP853 solver (:mod:`.dop853`) per physical phase and
serves states at any requested time from the solver's dense output, so that communication points never restart
or perturb the integration.

Design (exact release with look-ahead)
--------------------------------------
The release rule needs the future: EA cuts at the forward-swing zero crossing of β *nearest* the target, EAED
at the *last* one before it. The stepper therefore keeps two clocks: the *integrated* time, where the attached
(tethered) trajectory has been computed, and the *served* time, where :meth:`TetherSimulation.advance` has
been asked to stand. Every accepted solver step is cached with its dense-output interpolant (the same
interpolant ``solve_ivp(dense_output=True)`` builds), together with the events found in it. ``advance(t)``
serves ``t`` from the cache and integrates ahead only as far as needed:

- as long as no crossing that could be the release lies at or before ``t``, it integrates up to ``t``;
- when one does (a *pending candidate*), it integrates ahead until the rule decides: EA up to the next
  forward crossing or to 2·t* − t_c (no later crossing can then be nearer), EAED up to the next crossing or
  to t*;
- once decided, the attached trajectory after the cut is dropped (it was never served) and the two bodies fly
  their own orbits from the exact crossing time (root of β on the dense output with β̇ > 0).

The solver steps are chosen by its error control alone, so the results do not depend on the communication
step. The solver is restarted only at the physical discontinuities: the start of reel-out t0 (θ first reaches
Ψ0, located on the dense output; L̇0 jumps), the law's switch (EA: reel stop, L̇0 jumps; EAED: t1, L̈0
jumps) and the cut.

Candidates are forward crossings after the law's switch (EA: after the reel stops; EAED: after t1): the note
assumes "reel-in/reel-out operations have ended prior to the tether being cut", and the release target must lie
after the switch (validated in :class:`~spacecosim_tether.parameters.TetherParameters`).

Maximum tension: the tension is continuous, so its maximum over [0, t] is attained at t, at a phase boundary or
at an interior maximum of the strain; the latter are located as the + → − sign changes of
g = L̇·L0 − L·L̇0 (∝ dε/dt) within each step, by root finding on the dense output (docs/tether.md, "Numerics").
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from spacecosim_twobody.vectors import norm3

from .dop853 import Dop853
from .dynamics import IB, IBD, ITH, eq1_derivatives, tension_N
from .invariants import angular_momentum_m2_per_s, specific_energy_J_per_kg
from .orbits import KeplerFlight
from .parameters import TetherParameters
from .release import ReleaseResult, release_result

RTOL = 1e-10
"""Relative tolerance of DOP853 (docs/tether.md, "Numerics")."""
ATOL = np.array([1e-4, 1e-7, 1e-12, 1e-16, 1e-10, 1e-13, 1e-10, 1e-13, 1e-7, 1e-8])
"""Absolute tolerances of R, Ṙ, θ, θ̇, β, β̇, η, η̇, L, L̇ [m, m/s, rad, rad/s, ..., m, m/s]."""
EA_GIVE_UP_ORBITS = 3.0
"""EA: with no forward crossing this many orbits after the target, no release takes place."""
_ROOT_XTOL_S = 1e-9


class Flight(Protocol):
    """What a released body offers (:class:`~spacecosim_tether.orbits.KeplerFlight`, ``entry.EntryFlight``)."""

    altitude_m: float
    speed_m_per_s: float
    flight_path_angle_rad: float
    entry_complete: bool
    position_m: NDArray[np.float64]
    velocity_m_per_s: NDArray[np.float64]

    def advance(self, t_end_s: float) -> None: ...


FlightFactory = Callable[[float, NDArray[np.float64], NDArray[np.float64]], Flight]


@dataclass
class _Segment:
    t_lo: float
    t_hi: float
    interp: Callable[[float], NDArray[np.float64]]


class TetherSimulation:
    """Continuous integration of one case, advanced by communication points.

    Parameters
    ----------
    params : TetherParameters
    rtol : float
        Relative tolerance of DOP853.
    atol : array_like, shape (10,), optional
        Absolute tolerances (default :data:`ATOL`).
    rlv_flight : callable, optional
        ``(t0_s, position_m, velocity_m_per_s) -> Flight`` for the RLV after the cut; default two-body
        :class:`~spacecosim_tether.orbits.KeplerFlight`. The payload always flies a ``KeplerFlight``.

    Attributes
    ----------
    t_s : float
        Served time [s].
    state : ndarray, shape (10,)
        States at ``t_s`` (held at their values at the cut after release).
    unstretched_length_m, tension_N, max_tension_N : float
        L0 [m], T [N] (0 after the cut) and the largest T over [0, t_s] [N].
    released : bool
    release : ReleaseResult or None
    rlv, payload : Flight or None
        The bodies after the cut.
    reel_start_s : float or None
        t0 once found [s].
    n_steps : int
        Accepted solver steps so far (look-ahead included).
    """

    def __init__(self, params: TetherParameters, rtol: float = RTOL, atol: Sequence[float] | None = None,
                 rlv_flight: FlightFactory | None = None) -> None:
        self.params = params
        self._rtol = rtol
        self._atol = np.asarray(ATOL if atol is None else atol, dtype=float)
        self._rlv_flight = rlv_flight or partial(KeplerFlight, mu_m3_per_s2=params.mu_m3_per_s2,
                                                 earth_radius_m=params.earth_radius_m)
        self._law = params.deployment_law
        self._target_s = params.release_target_s
        p = params
        r0 = p.perigee_radius_m
        thd0 = math.sqrt(p.mu_m3_per_s2 * (1.0 + p.start_eccentricity) / r0) / r0
        y0 = np.array((r0, 0.0, 0.0, thd0, 0.0, 0.0, 0.0, 0.0, p.initial_tether_length_m, 0.0))
        self._segments: deque[_Segment] = deque()
        self._peaks: deque[tuple[float, float]] = deque()
        self._phase = 0
        self.reel_start_s: float | None = None
        self._switch_s = math.inf
        self.n_steps = 0
        self.n_rhs = 0
        self._last_before: float | None = None
        self._decided = False
        self._release_time: float | None = None
        self.released = False
        self.release: ReleaseResult | None = None
        self.rlv: Flight | None = None
        self.payload: Flight | None = None
        self.t_s = 0.0
        self.state = y0.copy()
        self.unstretched_length_m = p.initial_tether_length_m
        self.unstretched_rate_m_per_s = 0.0
        self.tension_N = 0.0
        self.max_tension_N = 0.0
        if p.predeployment_true_anomaly_rad == 0.0:
            self._start_phase(1, 0.0, y0)
        else:
            self._start_phase(0, 0.0, y0)
        self._set_served(0.0, y0)

    # Deployment law per phase (no branching on time inside a phase) ------------------------------------------
    def _l0(self, phase: int, t: float) -> tuple[float, float]:
        if phase == 0:
            return self.params.initial_tether_length_m, 0.0
        tau = t - self.reel_start_s
        law = self._law
        if phase == 1:
            l0 = law.initial_length_m * math.exp(law.rate_per_s * tau)
            return l0, law.rate_per_s * l0
        if law.scheme == "EA":
            return law.final_length_m, 0.0
        l1, lmax, c = law.switch_length_m, law.final_length_m, law.rate_per_s
        decay = math.exp(-c * (tau - law.switch_time_s))
        return l1 + (lmax - l1) * (1.0 - decay), c * (lmax - l1) * decay

    def _start_phase(self, phase: int, t: float, y: NDArray[np.float64]) -> None:
        p = self.params
        if phase == 1:
            self.reel_start_s = t
            self._switch_s = t + self._law.switch_time_s
        self._phase = phase
        t_bound = self._switch_s if phase == 1 else math.inf
        self._solver = Dop853(self._rhs(phase), t, y, t_bound, rtol=self._rtol, atol=self._atol)
        self._y_old = np.asarray(y, dtype=float).copy()
        self._g_old = self._g(phase, t, self._y_old)
        self._peaks.append((t, tension_N(y[8], self._l0(phase, t)[0], p.tether_stiffness_EA_N)))

    def _rhs(self, phase: int) -> Callable[[float, list[float]], list[float]]:
        """Eq. (1) with the deployment law of ``phase``, as the solver of that phase calls it."""
        p = self.params
        m1, m2, rho, ea, zeta, mu = (p.rlv_mass_kg, p.payload_mass_kg, p.tether_density_kg_per_m,
                                     p.tether_stiffness_EA_N, p.damping_ratio, p.mu_m3_per_s2)
        l0_of = self._l0

        def fun(t_: float, y_: list[float]) -> list[float]:
            l0, l0d = l0_of(phase, t_)
            return eq1_derivatives(y_, l0, l0d, m1, m2, rho, ea, zeta, mu)

        return fun

    # State (pickle, copy.deepcopy): everything the next steps depend on --------------------------------------
    def __getstate__(self) -> dict[str, object]:
        """The stepper's complete state (the solver without its right-hand side, :class:`~.dop853.Dop853`):
        served and integrated times, phase, cached steps with their interpolants, pending release candidates and
        decision, peak-tension trackers, the cut and both flights."""
        return self.__dict__.copy()

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        if self._solver is not None:
            self._solver.fun = self._rhs(self._phase)

    def _g(self, phase: int, t: float, y: NDArray[np.float64]) -> float:
        l0, l0d = self._l0(phase, t)
        return float(y[9]) * l0 - float(y[8]) * l0d

    @property
    def reel_switch_s(self) -> float:
        """Time of the law's switch [s]: EA reel stop, EAED t1 (``inf`` until reel-out has started)."""
        return self._switch_s

    # One accepted solver step with its events -----------------------------------------------------------------
    def _step(self) -> None:
        solver = self._solver
        nfev = solver.nfev
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"tether integration failed at t = {solver.t_old} s: {message}")
        self.n_steps += 1
        t_lo, t_hi = solver.t_old, solver.t
        interp = solver.dense_output()
        self.n_rhs += solver.nfev - nfev
        y_new = solver.y
        phase = self._phase
        next_phase = None
        if phase == 0:
            psi = self.params.predeployment_true_anomaly_rad
            if y_new[ITH] >= psi:
                t_hi = brentq(lambda t: interp(t)[ITH] - psi, t_lo, t_hi, xtol=_ROOT_XTOL_S)
                y_new = interp(t_hi)
                next_phase = 1
        elif phase == 1 and solver.status == "finished":
            next_phase = 2
        self._segments.append(_Segment(t_lo, t_hi, interp))
        # Strain maxima: g = L̇ L0 − L L̇0 from + to −.
        g_new = self._g(phase, t_hi, y_new)
        if self._g_old > 0.0 >= g_new:
            tp = brentq(lambda t: self._g(phase, t, interp(t)), t_lo, t_hi, xtol=_ROOT_XTOL_S)
            yp = interp(tp)
            self._peaks.append((tp, tension_N(yp[8], self._l0(phase, tp)[0], self.params.tether_stiffness_EA_N)))
        self._g_old = g_new
        # Forward-swing zero crossings of β (candidates only after the law's switch).
        if phase == 2 and not self._decided and self._y_old[IB] < 0.0 <= y_new[IB]:
            tc = brentq(lambda t: interp(t)[IB], t_lo, t_hi, xtol=_ROOT_XTOL_S)
            if interp(tc)[IBD] > 0.0:
                self._candidate(tc)
        self._y_old = np.array(y_new, dtype=float)
        if not self._decided and phase == 2:
            self._horizon(t_hi)
        if next_phase is not None:
            self._start_phase(next_phase, t_hi, self._y_old)

    def _candidate(self, tc: float) -> None:
        target = self._target_s
        if self._law.scheme == "EA":
            if tc <= target:
                self._last_before = tc
            else:
                before = self._last_before
                self._decide(tc if before is None or tc - target < target - before else before)
        elif tc <= target:
            self._last_before = tc

    def _horizon(self, t_int: float) -> None:
        target, before = self._target_s, self._last_before
        if self._law.scheme == "EA":
            if before is not None and t_int >= 2.0 * target - before:
                self._decide(before)
            elif before is None and t_int > target + EA_GIVE_UP_ORBITS * self.params.orbit_period_s:
                self._decide(None)
        elif t_int >= target:
            self._decide(before)

    def _decide(self, t_release: float | None) -> None:
        self._decided = True
        self._release_time = t_release
        self._last_before = None

    # Serving ---------------------------------------------------------------------------------------------------
    def _attached_state(self, t: float) -> tuple[NDArray[np.float64], int]:
        segs = self._segments
        while len(segs) > 1 and segs[0].t_hi < t:
            segs.popleft()
        seg = segs[0]
        phase = self._phase_at(t)
        return seg.interp(t), phase

    def _phase_at(self, t: float) -> int:
        if self.reel_start_s is None or t < self.reel_start_s:
            return 0
        return 1 if t < self._switch_s else 2

    def _set_served(self, t: float, y: NDArray[np.float64]) -> None:
        phase = self._phase_at(t)
        l0, l0d = self._l0(phase, t) if phase else (self.params.initial_tether_length_m, 0.0)
        self.t_s = t
        self.state = y
        self.unstretched_length_m = l0
        self.unstretched_rate_m_per_s = l0d
        self.tension_N = tension_N(y[8], l0, self.params.tether_stiffness_EA_N)
        peaks, best = self._peaks, self.max_tension_N
        while peaks and peaks[0][0] <= t:
            best = max(best, peaks.popleft()[1])
        self.max_tension_N = max(best, self.tension_N)

    def _serve_attached(self, t: float) -> None:
        if t == self.t_s:
            return
        y, _ = self._attached_state(t)
        self._set_served(t, y)

    def _cut(self) -> None:
        t = self._release_time
        self._serve_attached(t)
        self.release = release_result(self.params, t, self.state, self.unstretched_length_m,
                                      self.unstretched_rate_m_per_s, self.max_tension_N)
        self.released = True
        self.tension_N = 0.0
        self.rlv = self._rlv_flight(t, self.release.rlv_position_m, self.release.rlv_velocity_m_per_s)
        self.payload = KeplerFlight(t, self.release.payload_position_m, self.release.payload_velocity_m_per_s,
                                    self.params.mu_m3_per_s2, self.params.earth_radius_m)
        self._segments.clear()
        self._peaks.clear()
        self._solver = None

    def advance(self, t_end_s: float) -> None:
        """Advance the served time to ``t_end_s`` [s], integrating (ahead) as far as the release rule needs.

        Raises
        ------
        ValueError
            If ``t_end_s`` is before the served time.
        """
        if t_end_s < self.t_s:
            raise ValueError(f"cannot advance backwards: t_end_s = {t_end_s!r} < t_s = {self.t_s!r}")
        while not self.released:
            if self._decided and self._release_time is not None and self._release_time <= t_end_s:
                self._cut()
                break
            pending = self._last_before if (not self._decided and self._last_before is not None) else math.inf
            if self._solver.t >= t_end_s and t_end_s < pending:
                self._serve_attached(t_end_s)
                return
            self._step()
        self.rlv.advance(t_end_s)
        self.payload.advance(t_end_s)
        self.t_s = t_end_s

    def run_to_release(self) -> ReleaseResult | None:
        """Integrate until the release rule decides and cut there; returns the release (None if there is none)."""
        while not self._decided:
            self._step()
        if self._release_time is not None and not self.released:
            self.advance(self._release_time)
        return self.release

    # Diagnostics at the served time -----------------------------------------------------------------------------
    def bodies(self) -> tuple[float, float, float, float]:
        """(RLV altitude [m], RLV speed [m/s], RLV flight-path angle [rad], payload altitude [m]) at ``t_s``.

        Before the cut: the end bodies' inertial states by Eq. (2) (ṙ_i = 0); after it: their own flights.
        """
        if self.released:
            rlv, payload = self.rlv, self.payload
            return rlv.altitude_m, rlv.speed_m_per_s, rlv.flight_path_angle_rad, payload.altitude_m
        p = self.params
        r, rd, th, thd, b, bd, et, etd, length, _ = self.state.tolist()
        mt = p.tether_density_kg_per_m * self.unstretched_length_m
        total = p.rlv_mass_kg + p.payload_mass_kg + mt
        r1 = -(p.payload_mass_kg + 0.5 * mt) / total * length
        r2 = (p.rlv_mass_kg + 0.5 * mt) / total * length
        # Eq. (2)/(3) in scalars (ṙ_i = 0): the same vectors as release.body_state_eq2, without allocations.
        ce, se, ct, st = math.cos(et), math.sin(et), math.cos(th), math.sin(th)
        ca, sa = math.cos(th + b), math.sin(th + b)
        om = thd + bd
        x1, y1, z1 = -r1 * se, r * ct + r1 * ce * ca, r * st + r1 * ce * sa
        vx = -r1 * etd * ce
        vy = rd * ct - r * thd * st - r1 * etd * se * ca - r1 * om * ce * sa
        vz = rd * st + r * thd * ct - r1 * etd * se * sa + r1 * om * ce * ca
        rn1 = math.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        fpa = math.asin(max(-1.0, min(1.0, (x1 * vx + y1 * vy + z1 * vz) / (rn1 * speed))))
        rn2 = math.sqrt(r * r + r2 * r2 + 2.0 * r * r2 * math.cos(b) * ce)  # Eq. (3)
        re = p.earth_radius_m
        return rn1 - re, speed, fpa, rn2 - re

    def centre_of_mass_altitude_m(self) -> float:
        """Altitude of the centre of mass [m]: R before the cut, the m1/m2-weighted centre after it."""
        p = self.params
        if not self.released:
            return float(self.state[0]) - p.earth_radius_m
        m1, m2 = p.rlv_mass_kg, p.payload_mass_kg
        c = (m1 * self.rlv.position_m + m2 * self.payload.position_m) / (m1 + m2)
        return norm3(c) - p.earth_radius_m

    def angular_momentum_m2_per_s(self) -> float:
        """System angular momentum per unit mass h [m²/s] (held at the cut after release)."""
        p = self.params
        return angular_momentum_m2_per_s(self.state, self.unstretched_length_m, p.rlv_mass_kg,
                                         p.payload_mass_kg, p.tether_density_kg_per_m)

    def specific_energy_J_per_kg(self) -> float:
        """System energy per unit mass [J/kg] incl. strain energy (held at the cut after release)."""
        p = self.params
        return specific_energy_J_per_kg(self.state, self.unstretched_length_m, p.rlv_mass_kg, p.payload_mass_kg,
                                        p.tether_density_kg_per_m, p.tether_stiffness_EA_N, p.mu_m3_per_s2)


@dataclass(frozen=True)
class CaseResult:
    """Outcome of :func:`simulate_case`.

    Attributes
    ----------
    params : TetherParameters
    release : ReleaseResult or None
        None when the rule finds no forward crossing (EAED: none after t1 before the target).
    reel_start_s, reel_switch_s : float
        t0 and the law's switch time (EA reel stop, EAED t1) [s].
    n_steps, n_rhs : int
        Accepted DOP853 steps and right-hand-side evaluations (dense output included).
    wall_time_s : float
        Wall-clock time of the run [s].
    """

    params: TetherParameters
    release: ReleaseResult | None
    reel_start_s: float
    reel_switch_s: float
    n_steps: int
    n_rhs: int
    wall_time_s: float


def simulate_case(params: TetherParameters, rtol: float = RTOL,
                  atol: Sequence[float] | None = None) -> CaseResult:
    """Run one case from t = 0 to the cut (the "direct physics" call).

    Parameters
    ----------
    params : TetherParameters
    rtol, atol
        Integrator tolerances (defaults :data:`RTOL`, :data:`ATOL`).

    Returns
    -------
    CaseResult
    """
    start = time.perf_counter()
    sim = TetherSimulation(params, rtol=rtol, atol=atol)
    release = sim.run_to_release()
    return CaseResult(params, release, sim.reel_start_s if sim.reel_start_s is not None else math.nan,
                      sim.reel_switch_s, sim.n_steps, sim.n_rhs, time.perf_counter() - start)
