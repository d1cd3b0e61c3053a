"""Patched-conic unpowered planetary flyby: hyperbolic excess velocities, turn angle, periapsis.

An unpowered (ballistic) flyby keeps |v∞| and turns its direction by δ within the planet's sphere of
influence. A hyperbola of periapsis radius r_p and excess speed v∞ has eccentricity e = 1 + r_p v∞²/μ and
turns by 2·asin(1/e) (Curtis 2014, eqs. 8.54–8.55; Vallado 2013, §12.2). With |v∞ in| ≠ |v∞ out| (a grid
point near, not on, the family) the turn of the two half-hyperbolas sharing r_p is asin(1/e_in) +
asin(1/e_out), which reduces to the former when the two are equal.

Units: km, km/s, km^3/s^2, radians.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from spacecosim_twobody.vectors import dots, norms


def turn_angle_rad(vinf_in_km_per_s: ArrayLike, vinf_out_km_per_s: ArrayLike) -> NDArray[np.float64]:
    """Angle between the incoming and outgoing v∞ vectors [rad] (along the last axis)."""
    a = np.asarray(vinf_in_km_per_s, dtype=float)
    b = np.asarray(vinf_out_km_per_s, dtype=float)
    cos = dots(a, b) / (norms(a) * norms(b))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def max_turn_angle_rad(vinf_in_km_per_s: ArrayLike, vinf_out_km_per_s: ArrayLike, periapsis_radius_km: float,
                       gm_km3_per_s2: float) -> NDArray[np.float64]:
    """Largest turn reachable with periapsis radius ≥ ``periapsis_radius_km`` [rad].

    δ_max = asin(1/e_in) + asin(1/e_out), e = 1 + r_p v∞²/μ; for equal speeds 2·asin(1/(1 + r_p v∞²/μ)).
    ``vinf_*`` are speeds [km/s] (magnitudes).
    """
    e_in = 1.0 + periapsis_radius_km * np.asarray(vinf_in_km_per_s, dtype=float) ** 2 / gm_km3_per_s2
    e_out = 1.0 + periapsis_radius_km * np.asarray(vinf_out_km_per_s, dtype=float) ** 2 / gm_km3_per_s2
    return np.arcsin(1.0 / e_in) + np.arcsin(1.0 / e_out)


def periapsis_radius_km(vinf_in_km_per_s: float, vinf_out_km_per_s: float, turn_rad: float,
                        gm_km3_per_s2: float) -> float:
    """Periapsis radius of the flyby whose half-hyperbolas turn v∞ by ``turn_rad`` in all [km].

    For equal speeds the closed form r_p = μ/v∞² · (1/sin(δ/2) − 1); otherwise the root in r_p of
    asin(1/e_in) + asin(1/e_out) = δ (monotonic in r_p). ``inf`` for no turn at all; 0 for δ ≥ π.
    """
    if not (vinf_in_km_per_s > 0 and vinf_out_km_per_s > 0):
        raise ValueError(f"v-infinity must be positive, got {vinf_in_km_per_s!r}, {vinf_out_km_per_s!r} km/s")
    if turn_rad <= 0:
        return math.inf
    if turn_rad >= math.pi:
        return 0.0
    if vinf_in_km_per_s == vinf_out_km_per_s:
        return gm_km3_per_s2 / vinf_in_km_per_s**2 * (1.0 / math.sin(0.5 * turn_rad) - 1.0)

    def excess(log_rp: float) -> float:
        turn = max_turn_angle_rad(vinf_in_km_per_s, vinf_out_km_per_s, math.exp(log_rp), gm_km3_per_s2)
        return float(turn) - turn_rad

    return math.exp(brentq(excess, math.log(1e-9), math.log(1e15), xtol=1e-12))


def soi_crossing_half_time_s(soi_radius_km: float, vinf_km_per_s: float) -> float:
    """Time from the sphere-of-influence boundary to the planet on the v∞ straight line, r_SOI/v∞ [s].

    The planet-relative hyperbola is nearly straight at that distance (r_SOI ≫ r_p), so this is close to the
    half time spent inside the sphere of influence.
    """
    if not vinf_km_per_s > 0:
        raise ValueError(f"v-infinity must be positive, got {vinf_km_per_s!r} km/s")
    return soi_radius_km / vinf_km_per_s
