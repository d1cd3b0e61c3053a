"""Search for ballistic Earth–planet–Earth flyby trajectories: a grid over the dates, then local refinement.

Method
------
1. **Grid.** Departure dates every ``step_days`` in the window; outbound and return times of flight every
   ``step_days`` in their ranges. Because the steps are equal, the flyby dates fall on one grid too, so the
   Lambert arcs are solved once per (departure, outbound time) and once per (flyby, return time) — two
   2-D tables, not a 3-D one — and the ephemerides once per grid date.
2. **Screen.** Every combination (departure, outbound, return) is checked, vectorised per departure date:
   |v∞ out| − |v∞ in| within ``grid_vinf_tolerance_km_per_s`` (the grid is coarse), the turn angle no larger than
   the maximum turn at the minimum flyby altitude (plus a margin), optional caps on departure v∞ and duration.
3. **Seeds.** Surviving points are ranked by the objective (departure C3, or the distance of the SPE factor
   from a target then C3) and thinned so that no two seeds lie within ``cluster_days`` of each other in all
   three dates: one seed per family member region.
4. **Refinement.** Each seed is refined with SLSQP (``scipy.optimize.minimize``) on the continuous dates:
   minimise C3 subject to |v∞ out| = |v∞ in| (unpowered), turn ≤ δ_max at the minimum altitude, the window,
   and (with ``target_factor``) (1 AU/r_min)² = target. Converged results within ``vinf_tolerance_km_per_s`` are
   de-duplicated and sorted.

All dates are TT Julian dates internally; the report gives UTC.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from .closest_approach import arc_min_distance
from .constants import AU_KM, DAY_S, EARTH, FLYBY_PLANETS, GM_SUN_KM3_PER_S2, planet
from .dates import tt_jd_grid
from .ephemeris import planet_state_km
from .flyby import max_turn_angle_rad
from .lambert import LambertError, solve_lambert
from .trajectory import FlybyTrajectory, TrajectorySummary

DEFAULT_TOF_DAYS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    # (outbound min, max), (return min, max) [day]: wide enough for the one-year Venus family and the
    # 1.5-year Mars families, short of multi-revolution arcs (the solver is zero-revolution).
    "venus": ((60.0, 300.0), (80.0, 400.0)),
    "mars": ((100.0, 450.0), (100.0, 500.0)),
}


@dataclass(frozen=True)
class SearchSettings:
    """What to search.

    Attributes
    ----------
    planet : str
        Flyby planet, ``"venus"`` or ``"mars"``.
    departure_from_tt_jd, departure_to_tt_jd : float
        Departure window, TT Julian dates [day].
    outbound_days, return_days : (float, float)
        Ranges of the outbound (Earth → planet) and return (planet → Earth) times of flight [day].
    step_days : float
        Grid step of departure dates and of both times of flight [day].
    min_flyby_altitude_km : float
        Lowest allowed flyby periapsis altitude above the equatorial radius [km].
    max_vinf_km_per_s : float or None
        Cap on the departure v∞ [km/s] (None: no cap).
    max_duration_days : float or None
        Cap on the total duration [day].
    target_factor : float or None
        If set, find members whose SPE factor (1 AU/r_min)² equals this [1] (minimum C3 among them).
    grid_vinf_tolerance_km_per_s : float
        |v∞ out| − |v∞ in| accepted at the grid screen [km/s].
    vinf_tolerance_km_per_s : float
        |v∞ out| − |v∞ in| accepted after refinement: the flyby is unpowered within it [km/s].
    cluster_days : float
        Seeds closer than this in all three dates are one seed [day].
    max_seeds : int
        Seeds refined at most.
    objective : str
        ``"c3"``: minimise C3 (the return v∞² with weight 0.01 breaks the tie along the return date);
        ``"c3+entry"``: minimise C3 + |v∞ return|² (launch and entry energy alike).
    """

    planet: str
    departure_from_tt_jd: float
    departure_to_tt_jd: float
    outbound_days: tuple[float, float]
    return_days: tuple[float, float]
    step_days: float = 2.0
    min_flyby_altitude_km: float = 300.0
    max_vinf_km_per_s: float | None = None
    max_duration_days: float | None = None
    target_factor: float | None = None
    grid_vinf_tolerance_km_per_s: float = 0.6
    vinf_tolerance_km_per_s: float = 0.01
    cluster_days: float = 30.0
    max_seeds: int = 16
    objective: str = "c3"

    def validate(self) -> None:
        """Raise ``ValueError`` naming the bad setting."""
        if planet(self.planet).name not in FLYBY_PLANETS:
            raise ValueError(f"planet must be one of {', '.join(FLYBY_PLANETS)}, got {self.planet!r}")
        if not self.departure_from_tt_jd <= self.departure_to_tt_jd:
            raise ValueError("departure window: 'from' is after 'to'")
        for name in ("outbound_days", "return_days"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name}: need 0 < min <= max, got {lo}, {hi}")
        if not self.step_days > 0:
            raise ValueError("step_days must be positive")
        if not self.min_flyby_altitude_km >= 0:
            raise ValueError("min_flyby_altitude_km must be >= 0")
        if self.objective not in ENTRY_WEIGHT:
            raise ValueError(f"objective must be one of {', '.join(ENTRY_WEIGHT)}, got {self.objective!r}")
        if self.target_factor is not None and not self.target_factor > 0:
            raise ValueError("target_factor must be positive")


@dataclass
class SearchResult:
    """Candidates (best first) and what the search cost."""

    settings: SearchSettings
    candidates: list[FlybyTrajectory]
    summaries: list[TrajectorySummary]
    grid_points: int
    grid_feasible: int
    lambert_solves: int
    seeds: int
    elapsed_s: float
    stats: dict = field(default_factory=dict)


def _leg_table(r_from: NDArray, r_to_of: Callable[[int], NDArray], starts: NDArray, tofs: NDArray):
    """Lambert arcs from each start (positions ``r_from[i]``) for each time of flight.

    Returns v1, v2 [km/s] of shape (n_start, n_tof, 3) (NaN where the solver fails), r_min [km] and its time
    from the start [s] of shape (n_start, n_tof).
    """
    n_s, n_t = len(starts), len(tofs)
    v1 = np.full((n_s, n_t, 3), np.nan)
    v2 = np.full((n_s, n_t, 3), np.nan)
    r2 = np.full((n_s, n_t, 3), np.nan)
    for i in range(n_s):
        targets = r_to_of(i)
        for j in range(n_t):
            try:
                v1[i, j], v2[i, j] = solve_lambert(r_from[i], targets[j], tofs[j] * DAY_S)
            except LambertError:
                continue
            r2[i, j] = targets[j]
    r1 = np.broadcast_to(r_from[:, None, :], v1.shape)
    tof_s = np.broadcast_to(tofs[None, :] * DAY_S, (n_s, n_t))
    r_min, t_min = arc_min_distance(r1, v1, r2, tof_s, GM_SUN_KM3_PER_S2)
    return v1, v2, r_min, t_min


def search(settings: SearchSettings, max_candidates: int = 10) -> SearchResult:
    """Run the grid search and refinement described in the module docstring."""
    settings.validate()
    started = time.perf_counter()
    body = planet(settings.planet)
    step = settings.step_days
    deps = tt_jd_grid(settings.departure_from_tt_jd, settings.departure_to_tt_jd, step)
    tof1 = tt_jd_grid(*settings.outbound_days, step)
    tof2 = tt_jd_grid(*settings.return_days, step)
    fbs = tt_jd_grid(deps[0] + tof1[0], deps[-1] + tof1[-1] + 1e-9, step)
    rets = tt_jd_grid(fbs[0] + tof2[0], fbs[-1] + tof2[-1] + 1e-9, step)
    r_e_dep, v_e_dep = planet_state_km(EARTH.name, deps)
    r_p, v_p = planet_state_km(body.name, fbs)
    r_e_ret, _ = planet_state_km(EARTH.name, rets)
    n_tof1 = len(tof1)
    # flyby index of (departure i, outbound j) and return index of (flyby k, return l) on their grids
    k_of = np.arange(len(deps))[:, None] + np.arange(n_tof1)[None, :]
    l_of = np.arange(len(fbs))[:, None] + np.arange(len(tof2))[None, :]
    leg1 = _leg_table(r_e_dep, lambda i: r_p[k_of[i]], deps, tof1)
    leg2 = _leg_table(r_p, lambda k: r_e_ret[l_of[k]], fbs, tof2)
    solves = leg1[0].shape[0] * leg1[0].shape[1] + leg2[0].shape[0] * leg2[0].shape[1]
    t_grid = time.perf_counter()

    rp_min = body.radius_km + settings.min_flyby_altitude_km
    points = []  # (objective, i, j, l)
    n_points = 0
    for i in range(len(deps)):
        k = k_of[i]
        vinf_dep = np.linalg.norm(leg1[0][i] - v_e_dep[i], axis=-1)  # (n_tof1,)
        vin = leg1[1][i] - v_p[k]  # (n_tof1, 3)
        vout = leg2[0][k] - v_p[k][:, None, :]  # (n_tof1, n_tof2, 3)
        vin_n = np.linalg.norm(vin, axis=-1)[:, None]
        vout_n = np.linalg.norm(vout, axis=-1)
        with np.errstate(invalid="ignore"):
            cos = np.sum(vin[:, None, :] * vout, axis=-1) / (vin_n * vout_n)
            turn = np.arccos(np.clip(cos, -1, 1))
            dmax = max_turn_angle_rad(vin_n, vout_n, rp_min, body.gm_km3_per_s2)
            ok = (np.abs(vout_n - vin_n) <= settings.grid_vinf_tolerance_km_per_s) & (turn <= dmax + math.radians(5))
        if settings.max_vinf_km_per_s is not None:
            ok &= (vinf_dep <= settings.max_vinf_km_per_s + 0.5)[:, None]
        if settings.max_duration_days is not None:
            ok &= (tof1[:, None] + tof2[None, :]) <= settings.max_duration_days + step
        n_points += ok.size
        if not ok.any():
            continue
        js, ls = np.nonzero(ok)
        c3 = vinf_dep[js] ** 2
        r_min = np.minimum(leg1[2][i, js], leg2[2][k[js], ls]) / AU_KM
        if settings.target_factor is not None:
            gap = np.abs(r_min**-2 - settings.target_factor)
            keep = gap <= 0.5
            js, ls, c3, gap = js[keep], ls[keep], c3[keep], gap[keep]
            score = c3 + 200.0 * gap
        else:
            score = c3
        points += [(float(s), i, int(j), int(l)) for s, j, l in zip(score, js, ls, strict=True)]
    points.sort()
    seeds: list[tuple[float, float, float]] = []
    for _, i, j, l in points:
        x = (deps[i] - deps[0], tof1[j], tof2[l])
        if all(max(abs(x[0] - s[0]), abs(x[1] - s[1]), abs(x[2] - s[2])) > settings.cluster_days for s in seeds):
            seeds.append(x)
            if len(seeds) >= settings.max_seeds:
                break
    t_seeds = time.perf_counter()

    found: list[FlybyTrajectory] = []
    for x0 in seeds:
        traj = _refine(np.array(x0), deps[0], settings)
        if traj is None:
            continue
        if any(_same(traj, other) for other in found):
            continue
        found.append(traj)
    summaries = [t.summary(settings.min_flyby_altitude_km) for t in found]
    order = sorted(range(len(found)), key=lambda n: _rank(summaries[n], settings))
    found = [found[n] for n in order][:max_candidates]
    summaries = [summaries[n] for n in order][:max_candidates]
    done = time.perf_counter()
    return SearchResult(settings, found, summaries, n_points, len(points), solves, len(seeds), done - started,
                        {"grid_s": t_grid - started, "screen_s": t_seeds - t_grid, "refine_s": done - t_seeds,
                         "departures": len(deps), "outbound_tofs": len(tof1), "return_tofs": len(tof2)})


def _rank(s: TrajectorySummary, settings: SearchSettings) -> tuple[float, float]:
    if settings.target_factor is not None:
        return (round(abs(s.spe_scale_factor - settings.target_factor), 2), s.c3_km2_per_s2)
    return (s.c3_km2_per_s2 + ENTRY_WEIGHT[settings.objective] * s.vinf_return_km_per_s**2, s.duration_days)


def _same(a: FlybyTrajectory, b: FlybyTrajectory, days: float = 3.0) -> bool:
    return (abs(a.departure_tt_jd - b.departure_tt_jd) < days and abs(a.flyby_tt_jd - b.flyby_tt_jd) < days
            and abs(a.return_tt_jd - b.return_tt_jd) < days)


def _fast_figures(x: NDArray, ref_jd: float, body_name: str, rp_min_km: float, gm_km3_per_s2: float):
    """(C3, |v∞ out| − |v∞ in|, δ_max − δ, SPE factor, |v∞ return|) of the dates ``ref_jd + x`` cumulated."""
    jd = ref_jd + np.cumsum(x)
    r_e0, v_e0 = planet_state_km(EARTH.name, jd[0])
    r_p, v_p = planet_state_km(body_name, jd[1])
    r_e1, v_e1 = planet_state_km(EARTH.name, jd[2])
    a1, a2 = solve_lambert(r_e0, r_p, x[1] * DAY_S)
    b1, b2 = solve_lambert(r_p, r_e1, x[2] * DAY_S)
    vin, vout = a2 - v_p, b1 - v_p
    vin_n, vout_n = float(np.linalg.norm(vin)), float(np.linalg.norm(vout))
    turn = math.acos(max(-1.0, min(1.0, float(vin @ vout) / (vin_n * vout_n))))
    dmax = float(max_turn_angle_rad(vin_n, vout_n, rp_min_km, gm_km3_per_s2))
    r_min, _ = arc_min_distance(np.stack([r_e0, r_p]), np.stack([a1, b1]), np.stack([r_p, r_e1]),
                                np.array([x[1], x[2]]) * DAY_S, GM_SUN_KM3_PER_S2)
    vinf_dep = a1 - v_e0
    return (float(vinf_dep @ vinf_dep), vout_n - vin_n, dmax - turn, float(np.min(r_min) / AU_KM) ** -2,
            float(np.linalg.norm(b2 - v_e1)))


# Weight of the return v∞² in the objective: C3 alone leaves the return date free along a line of equal C3
# (C3 depends on the first two dates only); a small weight picks the lowest entry speed on that line.
ENTRY_WEIGHT: dict[str, float] = {"c3": 0.01, "c3+entry": 1.0}


def _refine(x0: NDArray, ref_jd: float, settings: SearchSettings) -> FlybyTrajectory | None:
    """SLSQP on (departure − ref, outbound, return) [day]; None if it does not reach an unpowered flyby."""
    body = planet(settings.planet)
    rp_min = body.radius_km + settings.min_flyby_altitude_km
    weight = ENTRY_WEIGHT[settings.objective]
    cache: dict[tuple, tuple | None] = {}

    def figures(x: NDArray):
        key = tuple(np.round(x, 12))
        if key not in cache:
            try:
                cache[key] = _fast_figures(x, ref_jd, body.name, rp_min, body.gm_km3_per_s2)
            except (LambertError, ValueError):
                cache[key] = None
        return cache[key]

    def objective(x):
        f = figures(x)
        return 1e3 if f is None else (f[0] + weight * f[4] ** 2) / 10.0

    cons = [{"type": "eq", "fun": lambda x: 1e3 if figures(x) is None else figures(x)[1]},
            {"type": "ineq", "fun": lambda x: -1e3 if figures(x) is None else figures(x)[2]}]
    if settings.target_factor is not None:
        cons.append({"type": "eq",
                     "fun": lambda x: 1e3 if figures(x) is None else figures(x)[3] - settings.target_factor})
    if settings.max_vinf_km_per_s is not None:
        cons.append({"type": "ineq",
                     "fun": lambda x: -1e3 if figures(x) is None else settings.max_vinf_km_per_s**2 - figures(x)[0]})
    if settings.max_duration_days is not None:
        cons.append({"type": "ineq", "fun": lambda x: settings.max_duration_days - x[1] - x[2]})
    bounds = [(0.0, settings.departure_to_tt_jd - ref_jd), settings.outbound_days, settings.return_days]
    try:
        res = minimize(objective, x0, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"maxiter": 200, "ftol": 1e-10, "eps": 1e-4})
    except (ValueError, FloatingPointError):
        return None
    f = figures(res.x)
    if f is None:
        return None
    c3, mismatch, turn_margin, factor, _ = f
    if abs(mismatch) > settings.vinf_tolerance_km_per_s or turn_margin < -1e-6:
        return None
    if settings.target_factor is not None and abs(factor - settings.target_factor) > 0.05:
        return None
    if settings.max_vinf_km_per_s is not None and math.sqrt(c3) > settings.max_vinf_km_per_s + 1e-6:
        return None
    jd = ref_jd + np.cumsum(res.x)
    return FlybyTrajectory.from_dates(float(jd[0]), float(jd[1]), float(jd[2]), body.name)
