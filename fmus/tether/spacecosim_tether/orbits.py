"""Two-body orbits of the tether model: elements from inertial vectors, time of flight, ``KeplerFlight``.

Used for the bodies after the tether cut (each flies its own two-body orbit, a
:class:`spacecosim_twobody.KeplerOrbit`) and for the starting orbit. Eq. (4) and (12) of the tether note are not
used: the elements come from the vectors (docs/tether.md, "The misprints and where each is resolved", item 6:
Eq. (12) mixes the true anomaly into a(1 + e cos φ)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from spacecosim_twobody import EARTH_RADIUS_M, MU_EARTH_M3_PER_S2, KeplerOrbit
from spacecosim_twobody.vectors import cross3, dot3, norm3


@dataclass(frozen=True)
class OrbitElements:
    """Osculating two-body elements of an inertial state.

    Attributes
    ----------
    semimajor_axis_m : float
        a [m] (negative for a hyperbola).
    eccentricity : float
        e [1].
    perigee_radius_m : float
        a(1 − e) [m] (from h²/(μ(1 + e)), valid for every conic).
    apogee_radius_m : float
        a(1 + e) [m]; ``inf`` when the orbit is not closed.
    """

    semimajor_axis_m: float
    eccentricity: float
    perigee_radius_m: float
    apogee_radius_m: float

    def perigee_altitude_m(self, earth_radius_m: float = EARTH_RADIUS_M) -> float:
        """Perigee altitude [m] above a spherical Earth."""
        return self.perigee_radius_m - earth_radius_m

    def apogee_altitude_m(self, earth_radius_m: float = EARTH_RADIUS_M) -> float:
        """Apogee altitude [m] above a spherical Earth (``inf`` if open)."""
        return self.apogee_radius_m - earth_radius_m


def elements_from_vectors(position_m: Sequence[float], velocity_m_per_s: Sequence[float],
                          mu_m3_per_s2: float = MU_EARTH_M3_PER_S2) -> OrbitElements:
    """Semimajor axis, eccentricity and apsides from an inertial position and velocity.

    Parameters
    ----------
    position_m : sequence of float
        Position r [m], Earth-centred inertial.
    velocity_m_per_s : sequence of float
        Velocity v [m/s].
    mu_m3_per_s2 : float
        Gravitational parameter μ [m³/s²].

    Returns
    -------
    OrbitElements

    Notes
    -----
    Vis-viva a = 1/(2/r − v²/μ) and the eccentricity vector e = ((v² − μ/r) r − (r·v) v)/μ (Vallado,
    *Fundamentals of Astrodynamics*, algorithm 9); the perigee radius is h²/(μ(1 + e)), which stays accurate
    for e → 0 and for open orbits.
    """
    r = np.asarray(position_m, dtype=float)
    v = np.asarray(velocity_m_per_s, dtype=float)
    rn = norm3(r)
    v2 = dot3(v, v)
    rv = dot3(r, v)
    e_vec = ((v2 - mu_m3_per_s2 / rn) * r - rv * v) / mu_m3_per_s2
    e = norm3(e_vec)
    h = cross3(r, v)
    h2 = dot3(h, h)
    inv_a = 2.0 / rn - v2 / mu_m3_per_s2
    a = math.inf if inv_a == 0.0 else 1.0 / inv_a
    rp = h2 / (mu_m3_per_s2 * (1.0 + e))
    ra = a * (1.0 + e) if e < 1.0 else math.inf
    return OrbitElements(a, e, rp, ra)


def time_from_perigee_s(true_anomaly_rad: float, perigee_radius_m: float, eccentricity: float,
                        mu_m3_per_s2: float = MU_EARTH_M3_PER_S2) -> float:
    """Time of flight [s] from perigee to a true anomaly on an ellipse (Kepler's equation).

    Parameters
    ----------
    true_anomaly_rad : float
        ν in [0, 2π) [rad].
    perigee_radius_m : float
        r_p [m].
    eccentricity : float
        e in [0, 1).
    mu_m3_per_s2 : float
        μ [m³/s²].

    Notes
    -----
    E = 2 atan(√((1 − e)/(1 + e)) tan(ν/2)), M = E − e sin E, t = M/n (Vallado, algorithm 5).
    """
    a = perigee_radius_m / (1.0 - eccentricity)
    n = math.sqrt(mu_m3_per_s2 / a**3)
    ecc_anomaly = 2.0 * math.atan2(math.sqrt(1.0 - eccentricity) * math.sin(0.5 * true_anomaly_rad),
                                   math.sqrt(1.0 + eccentricity) * math.cos(0.5 * true_anomaly_rad))
    if ecc_anomaly < 0.0:
        ecc_anomaly += 2.0 * math.pi
    return (ecc_anomaly - eccentricity * math.sin(ecc_anomaly)) / n


def flight_path_angle_rad(position_m: NDArray[np.float64], velocity_m_per_s: NDArray[np.float64]) -> float:
    """Flight-path angle γ [rad] of the velocity above the local horizontal (asin(r·v/(|r||v|)))."""
    rv = dot3(position_m, velocity_m_per_s)
    return math.asin(max(-1.0, min(1.0, rv / (norm3(position_m) * norm3(velocity_m_per_s)))))


class KeplerFlight:
    """A body after the cut on its own two-body orbit (closed-form propagation), same interface as ``EntryFlight``.

    Parameters
    ----------
    t0_s : float
        Time of the cut [s].
    position_m, velocity_m_per_s : sequence of float
        Inertial state at the cut in the S-XYZ frame of Eq. (2) [m], [m/s].
    mu_m3_per_s2, earth_radius_m : float
        μ [m³/s²] and R_E [m].

    Notes
    -----
    Attributes ``t_s, position_m, velocity_m_per_s, altitude_m, speed_m_per_s, flight_path_angle_rad`` and
    ``entry_complete`` (always False: no atmosphere here) follow the state after each :meth:`advance`. The
    propagation is from the cut every time (no accumulation of error); altitudes below zero are reported as they
    come (a two-body orbit does not stop at the ground).
    """

    entry_complete: bool = False

    def __init__(self, t0_s: float, position_m: Sequence[float], velocity_m_per_s: Sequence[float],
                 mu_m3_per_s2: float = MU_EARTH_M3_PER_S2, earth_radius_m: float = EARTH_RADIUS_M) -> None:
        self._t0 = float(t0_s)
        self._r0 = np.asarray(position_m, dtype=float).copy()
        self._v0 = np.asarray(velocity_m_per_s, dtype=float).copy()
        self._orbit = KeplerOrbit(self._r0, self._v0, mu_m3_per_s2)
        self._re = earth_radius_m
        self.entry_complete = False
        self._set(self._t0, self._r0, self._v0)

    def _set(self, t: float, r: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        self.t_s = t
        self.position_m = r
        self.velocity_m_per_s = v
        self.altitude_m = norm3(r) - self._re
        self.speed_m_per_s = norm3(v)
        self.flight_path_angle_rad = flight_path_angle_rad(r, v)

    def advance(self, t_end_s: float) -> None:
        """Propagate to ``t_end_s`` [s] (closed form)."""
        r, v = self._orbit.state_after(t_end_s - self._t0)
        self._set(float(t_end_s), r, v)
