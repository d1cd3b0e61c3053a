"""Closed-form closest approach to the central body on two-body arcs, energy and angular momentum.

The arcs themselves are propagated by :func:`spacecosim_twobody.propagate` (universal variables, any conic).
Units: km, s, km/s, μ in km^3/s^2 (any consistent set works).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from spacecosim_twobody import propagate
from spacecosim_twobody.vectors import cross3, crosses, dot3, dots, norm3, norms


def specific_energy(r_km: ArrayLike, v_km_per_s: ArrayLike, mu_km3_per_s2: float) -> NDArray[np.float64]:
    """Specific orbital energy v²/2 − μ/r [km^2/s^2] (along the last axis)."""
    r = np.asarray(r_km, dtype=float)
    v = np.asarray(v_km_per_s, dtype=float)
    return 0.5 * dots(v, v) - mu_km3_per_s2 / norms(r)


def angular_momentum(r_km: ArrayLike, v_km_per_s: ArrayLike) -> NDArray[np.float64]:
    """Specific angular momentum vector r × v [km^2/s]."""
    return crosses(r_km, v_km_per_s)


@dataclass(frozen=True)
class Periapsis:
    """The next periapsis passage of a conic after a given state.

    Attributes
    ----------
    radius_km : float
        Periapsis radius p/(1 + e) [km].
    time_to_s : float
        Time from the state to the next periapsis passage [s], ``inf`` if none is ahead (hyperbola outbound).
    eccentricity : float
        Eccentricity [1].
    period_s : float
        Orbital period [s], ``inf`` for open orbits.
    """

    radius_km: float
    time_to_s: float
    eccentricity: float
    period_s: float


def next_periapsis(r_km: ArrayLike, v_km_per_s: ArrayLike, mu_km3_per_s2: float) -> Periapsis:
    """Closed-form radius and time of the next periapsis passage after the state (``r_km``, ``v_km_per_s``)."""
    r = np.asarray(r_km, dtype=float)
    v = np.asarray(v_km_per_s, dtype=float)
    rn = norm3(r)
    h = cross3(r, v)
    p = dot3(h, h) / mu_km3_per_s2
    e_vec = cross3(v, h) / mu_km3_per_s2 - r / rn
    e = norm3(e_vec)
    rp = p / (1.0 + e)
    if e < 1e-10:  # circular: every point is a periapsis
        return Periapsis(rp, 0.0, e, 2 * math.pi * math.sqrt(rn**3 / mu_km3_per_s2))
    cos_nu = max(-1.0, min(1.0, dot3(e_vec, r) / (e * rn)))
    nu = math.acos(cos_nu) if dot3(r, v) >= 0 else -math.acos(cos_nu)  # true anomaly in (−π, π]
    if e < 1.0:
        a = p / (1.0 - e * e)
        n = math.sqrt(mu_km3_per_s2 / a**3)
        big_e = 2.0 * math.atan(math.sqrt((1.0 - e) / (1.0 + e)) * math.tan(nu / 2.0))
        mean = big_e - e * math.sin(big_e)  # in (−π, π]
        period = 2.0 * math.pi / n
        to_go = (-mean if mean <= 0 else 2.0 * math.pi - mean) / n
        return Periapsis(rp, to_go, e, period)
    a = p / (1.0 - e * e)  # negative
    n = math.sqrt(mu_km3_per_s2 / (-a) ** 3)
    big_f = 2.0 * math.atanh(math.sqrt((e - 1.0) / (e + 1.0)) * math.tan(nu / 2.0))
    mean = e * math.sinh(big_f) - big_f
    return Periapsis(rp, -mean / n if mean <= 0 else math.inf, e, math.inf)


def min_distance_on_interval(r0_km: ArrayLike, v0_km_per_s: ArrayLike, mu_km3_per_s2: float,
                             t_from_s: float, t_to_s: float) -> tuple[float, float]:
    """Exact minimum of |r| over ``[t_from_s, t_to_s]`` (times from the state) on the two-body arc.

    Returns
    -------
    r_min_km : float
        Minimum distance from the central body [km].
    t_min_s : float
        Time of the minimum, from the state [s].
    """
    if t_to_s < t_from_s:
        raise ValueError("interval ends before it starts")
    (ra, va), (rb, _) = (propagate(r0_km, v0_km_per_s, t, mu_km3_per_s2) for t in (t_from_s, t_to_s))
    best = min((norm3(ra), t_from_s), (norm3(rb), t_to_s))
    peri = next_periapsis(ra, va, mu_km3_per_s2)
    if t_from_s + peri.time_to_s <= t_to_s and peri.radius_km < best[0]:
        best = (peri.radius_km, t_from_s + peri.time_to_s)
    return best


def arc_min_distance(r1_km: ArrayLike, v1_km_per_s: ArrayLike, r2_km: ArrayLike, tof_s: ArrayLike,
                     mu_km3_per_s2: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Vectorised exact closest approach to the central body on many arcs of less than one revolution.

    Parameters
    ----------
    r1_km, v1_km_per_s : array_like, shape (..., 3)
        State at the start of each arc [km], [km/s].
    r2_km : array_like, shape (..., 3)
        Position at the end of each arc [km].
    tof_s : array_like, shape (...)
        Duration of each arc [s].
    mu_km3_per_s2 : float
        Gravitational parameter [km^3/s^2].

    Returns
    -------
    r_min_km, t_min_s : ndarray, shape (...)
        Minimum distance [km] and its time from the start of the arc [s]: an end of the arc, or the
        periapsis when it is passed during the arc (time to the next periapsis ≤ the duration).
    """
    r1 = np.asarray(r1_km, dtype=float)
    v1 = np.asarray(v1_km_per_s, dtype=float)
    tof = np.asarray(tof_s, dtype=float)
    r1n = norms(r1)
    r2n = norms(r2_km)
    h = crosses(r1, v1)
    p = dots(h, h) / mu_km3_per_s2
    e_vec = crosses(v1, h) / mu_km3_per_s2 - r1 / r1n[..., None]
    e = norms(e_vec)
    rp = p / (1.0 + e)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_nu = np.clip(dots(e_vec, r1) / (e * r1n), -1.0, 1.0)
        nu = np.where(dots(r1, v1) >= 0, np.arccos(cos_nu), -np.arccos(cos_nu))
        a = p / (1.0 - e * e)
        ell = e < 1.0
        n = np.sqrt(mu_km3_per_s2 / np.abs(a) ** 3)
        half = np.tan(nu / 2.0)
        big_e = 2.0 * np.arctan(np.sqrt(np.abs((1.0 - e) / (1.0 + e))) * half)
        mean_ell = big_e - e * np.sin(big_e)
        to_go_ell = np.where(mean_ell <= 0, -mean_ell, 2.0 * np.pi - mean_ell) / n
        big_f = 2.0 * np.arctanh(np.clip(np.sqrt(np.abs((e - 1.0) / (e + 1.0))) * half, -1 + 1e-16, 1 - 1e-16))
        mean_hyp = e * np.sinh(big_f) - big_f
        to_go_hyp = np.where(mean_hyp <= 0, -mean_hyp / n, np.inf)
    to_go = np.where(ell, to_go_ell, to_go_hyp)
    passes = np.isfinite(to_go) & (to_go <= tof) & (e >= 1e-10)
    r_min = np.minimum(r1n, r2n)
    t_min = np.where(r1n <= r2n, 0.0, tof)
    inner = passes & (rp < r_min)
    return np.where(inner, rp, r_min), np.where(inner, to_go, t_min)
