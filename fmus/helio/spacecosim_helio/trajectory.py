"""A ballistic Earth–planet–Earth flyby trajectory: two Lambert arcs patched at the planet, propagated exactly.

The trajectory is defined by three dates (TT Julian dates): departure from Earth, flyby of the planet, return
to Earth. The outbound arc is the zero-revolution prograde Lambert conic from Earth's position at departure
to the planet's position at the flyby, the return arc likewise from the planet to Earth at return (patched
conics: the heliocentric path passes through the planet's centre; inside the planet's sphere of influence,
≈ 0.004 AU, the planet-relative hyperbola is not modelled). Each arc is propagated in closed form
(:func:`spacecosim_twobody.propagate`), so the state at any date is exact two-body motion about the Sun.

Before departure and after return the spacecraft is taken to be with the Earth (Earth's ephemeris state).

Frame: heliocentric J2000 mean ecliptic and equinox (:mod:`.ephemeris`). Units: km, s, km/s inside; the
summary gives AU, days and km/s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray
from spacecosim_twobody import propagate
from spacecosim_twobody.vectors import dot3, norm3

from .closest_approach import min_distance_on_interval
from .constants import AU_KM, DAY_S, EARTH, FLYBY_PLANETS, GM_SUN_KM3_PER_S2, Planet, planet, spe_scale_factor
from .dates import tt_jd_to_utc
from .ephemeris import planet_state_km
from .flyby import max_turn_angle_rad, periapsis_radius_km, soi_crossing_half_time_s, turn_angle_rad
from .lambert import solve_lambert


class TrajectoryParameterError(ValueError):
    """A trajectory input the model refuses: ``parameter`` (the argument's name), ``value`` and ``reason``."""

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        super().__init__(f"{parameter} = {value!r}: {reason}")
        self.parameter = parameter
        self.value = value
        self.reason = reason


class Phase(IntEnum):
    """Mission phase (the FMU's ``phase`` output)."""

    BEFORE_DEPARTURE = 0
    OUTBOUND = 1
    FLYBY = 2
    RETURN = 3
    AFTER_RETURN = 4


@dataclass(frozen=True)
class Arc:
    """One heliocentric conic arc between two dates, with its end states.

    Attributes
    ----------
    start_tt_jd, end_tt_jd : float
        TT Julian dates of the ends [day].
    r1_km, v1_km_per_s, r2_km, v2_km_per_s : ndarray
        Position [km] and velocity [km/s] at the start and at the end.
    """

    start_tt_jd: float
    end_tt_jd: float
    r1_km: NDArray[np.float64]
    v1_km_per_s: NDArray[np.float64]
    r2_km: NDArray[np.float64]
    v2_km_per_s: NDArray[np.float64]

    @classmethod
    def lambert(cls, start_tt_jd: float, end_tt_jd: float, r1_km: NDArray, r2_km: NDArray) -> Arc:
        """The prograde zero-revolution Lambert arc from ``r1_km`` at the start to ``r2_km`` at the end."""
        v1, v2 = solve_lambert(r1_km, r2_km, (end_tt_jd - start_tt_jd) * DAY_S)
        return cls(start_tt_jd, end_tt_jd, np.asarray(r1_km, float), v1, np.asarray(r2_km, float), v2)

    @property
    def duration_s(self) -> float:
        """Time of flight [s]."""
        return (self.end_tt_jd - self.start_tt_jd) * DAY_S

    def state_at(self, jd_tt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position [km] and velocity [km/s] on the arc's conic at ``jd_tt`` (extrapolates outside)."""
        return propagate(self.r1_km, self.v1_km_per_s, (jd_tt - self.start_tt_jd) * DAY_S, GM_SUN_KM3_PER_S2)

    def min_solar_distance(self, from_tt_jd: float | None = None,
                           to_tt_jd: float | None = None) -> tuple[float, float]:
        """Exact closest approach to the Sun on ``[from, to]`` ∩ the arc: (r_min [km], TT Julian date)."""
        a = self.start_tt_jd if from_tt_jd is None else max(from_tt_jd, self.start_tt_jd)
        b = self.end_tt_jd if to_tt_jd is None else min(to_tt_jd, self.end_tt_jd)
        if b < a:
            raise ValueError("the interval does not overlap the arc")
        r_min_km, t_s = min_distance_on_interval(self.r1_km, self.v1_km_per_s, GM_SUN_KM3_PER_S2,
                                                 (a - self.start_tt_jd) * DAY_S, (b - self.start_tt_jd) * DAY_S)
        return r_min_km, self.start_tt_jd + t_s / DAY_S


@dataclass(frozen=True)
class TrajectorySummary:
    """The figures of merit of a flyby trajectory (what ``flyby-search`` reports).

    All speeds [km/s], C3 [km^2/s^2], distances [AU] or [km] as named, durations and mission days [day].
    """

    planet: str
    departure_utc: str
    flyby_utc: str
    return_utc: str
    outbound_days: float
    return_days: float
    duration_days: float
    c3_km2_per_s2: float
    vinf_departure_km_per_s: float
    vinf_in_km_per_s: float
    vinf_out_km_per_s: float
    vinf_mismatch_km_per_s: float
    turn_angle_deg: float
    max_turn_angle_deg: float
    flyby_altitude_km: float
    vinf_return_km_per_s: float
    r_min_au: float
    r_min_mission_day: float
    r_min_utc: str
    spe_scale_factor: float

    def as_dict(self) -> dict:
        """The summary as a JSON-ready dict."""
        return asdict(self)


@dataclass(frozen=True)
class FlybyTrajectory:
    """An Earth → planet → Earth ballistic patched-conic trajectory.

    Build it with :meth:`from_dates`. Attributes are the dates (TT Julian dates), the planet and the two arcs.
    """

    planet: Planet
    departure_tt_jd: float
    flyby_tt_jd: float
    return_tt_jd: float
    outbound: Arc
    inbound: Arc
    earth_departure_v_km_per_s: NDArray[np.float64]
    planet_flyby_v_km_per_s: NDArray[np.float64]
    earth_return_v_km_per_s: NDArray[np.float64]

    @classmethod
    def from_dates(cls, departure_tt_jd: float, flyby_tt_jd: float, return_tt_jd: float,
                   flyby_planet: str) -> FlybyTrajectory:
        """Solve the two Lambert arcs of the trajectory with the given dates (TT Julian dates [day]).

        Raises :class:`TrajectoryParameterError` (a ``ValueError``) for a planet that is not a flyby planet or a
        date not after the one before it, :class:`~spacecosim_helio.lambert.LambertError` for an arc Lambert
        cannot solve.
        """
        name = str(flyby_planet).strip().lower()
        if name not in FLYBY_PLANETS:
            raise TrajectoryParameterError("flyby_planet", flyby_planet,
                                           f"must be one of {', '.join(FLYBY_PLANETS)}")
        body = planet(name)
        if not departure_tt_jd < flyby_tt_jd:
            raise TrajectoryParameterError("flyby_tt_jd", flyby_tt_jd, "must be after the departure")
        if not flyby_tt_jd < return_tt_jd:
            raise TrajectoryParameterError("return_tt_jd", return_tt_jd, "must be after the flyby")
        r_e0, v_e0 = planet_state_km(EARTH.name, departure_tt_jd)
        r_p, v_p = planet_state_km(body.name, flyby_tt_jd)
        r_e1, v_e1 = planet_state_km(EARTH.name, return_tt_jd)
        outbound = Arc.lambert(departure_tt_jd, flyby_tt_jd, r_e0, r_p)
        inbound = Arc.lambert(flyby_tt_jd, return_tt_jd, r_p, r_e1)
        return cls(body, float(departure_tt_jd), float(flyby_tt_jd), float(return_tt_jd), outbound, inbound,
                   v_e0, v_p, v_e1)

    # --- hyperbolic excess velocities (km/s vectors) -------------------------------------------------------
    @property
    def vinf_departure_km_per_s(self) -> NDArray[np.float64]:
        return self.outbound.v1_km_per_s - self.earth_departure_v_km_per_s

    @property
    def vinf_in_km_per_s(self) -> NDArray[np.float64]:
        return self.outbound.v2_km_per_s - self.planet_flyby_v_km_per_s

    @property
    def vinf_out_km_per_s(self) -> NDArray[np.float64]:
        return self.inbound.v1_km_per_s - self.planet_flyby_v_km_per_s

    @property
    def vinf_return_km_per_s(self) -> NDArray[np.float64]:
        return self.inbound.v2_km_per_s - self.earth_return_v_km_per_s

    @property
    def c3_km2_per_s2(self) -> float:
        """Departure energy C3 = |v∞ departure|² [km^2/s^2]."""
        v = self.vinf_departure_km_per_s
        return dot3(v, v)

    def flyby_periapsis_km(self) -> float:
        """Periapsis radius of the flyby that makes the turn between v∞ in and v∞ out [km]."""
        vin, vout = (norm3(v) for v in (self.vinf_in_km_per_s, self.vinf_out_km_per_s))
        turn = float(turn_angle_rad(self.vinf_in_km_per_s, self.vinf_out_km_per_s))
        return periapsis_radius_km(vin, vout, turn, self.planet.gm_km3_per_s2)

    @property
    def flyby_half_width_days(self) -> float:
        """Half-width of the flyby phase: sphere-of-influence radius / mean |v∞| [day]."""
        vinf = 0.5 * (norm3(self.vinf_in_km_per_s) + norm3(self.vinf_out_km_per_s))
        return soi_crossing_half_time_s(self.planet.soi_radius_km, float(vinf)) / DAY_S

    # --- state at a date --------------------------------------------------------------------------------
    def phase_at(self, jd_tt: float) -> Phase:
        """Mission phase at a TT Julian date (flyby: within r_SOI/v∞ of the flyby date)."""
        if jd_tt < self.departure_tt_jd:
            return Phase.BEFORE_DEPARTURE
        if jd_tt > self.return_tt_jd:
            return Phase.AFTER_RETURN
        if abs(jd_tt - self.flyby_tt_jd) <= self.flyby_half_width_days:
            return Phase.FLYBY
        return Phase.OUTBOUND if jd_tt < self.flyby_tt_jd else Phase.RETURN

    def state_at(self, jd_tt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Heliocentric position [km] and velocity [km/s] at a TT Julian date (ecliptic J2000).

        On the outbound arc up to the flyby date, on the return arc after it, with the Earth outside the
        flight.
        """
        if jd_tt < self.departure_tt_jd or jd_tt > self.return_tt_jd:
            return planet_state_km(EARTH.name, jd_tt)
        arc = self.outbound if jd_tt < self.flyby_tt_jd else self.inbound
        return arc.state_at(jd_tt)

    def mission_day(self, jd_tt: float) -> float:
        """Days since departure [day]."""
        return jd_tt - self.departure_tt_jd

    def min_solar_distance_km(self, from_tt_jd: float | None = None,
                              to_tt_jd: float | None = None) -> tuple[float, float]:
        """Exact closest approach to the Sun during the flight, or its part in [from, to].

        Returns (r_min [km], TT Julian date). Outside the flight (with the Earth) the interval contributes
        nothing here; callers sample the Earth's distance if they need it.
        """
        a = self.departure_tt_jd if from_tt_jd is None else max(from_tt_jd, self.departure_tt_jd)
        b = self.return_tt_jd if to_tt_jd is None else min(to_tt_jd, self.return_tt_jd)
        if b < a:
            raise ValueError("the interval does not overlap the flight")
        found = []
        for arc in (self.outbound, self.inbound):
            if a <= arc.end_tt_jd and b >= arc.start_tt_jd:
                found.append(arc.min_solar_distance(a, b))
        return min(found)

    def summary(self, min_flyby_altitude_km: float = 300.0) -> TrajectorySummary:
        """The figures of merit; ``min_flyby_altitude_km`` sets the reported maximum turn angle."""
        vin, vout = (norm3(v) for v in (self.vinf_in_km_per_s, self.vinf_out_km_per_s))
        r_min_km, jd_min = self.min_solar_distance_km()
        r_min_au = r_min_km / AU_KM
        rp_min = self.planet.radius_km + min_flyby_altitude_km
        return TrajectorySummary(
            planet=self.planet.name,
            departure_utc=tt_jd_to_utc(self.departure_tt_jd),
            flyby_utc=tt_jd_to_utc(self.flyby_tt_jd),
            return_utc=tt_jd_to_utc(self.return_tt_jd),
            outbound_days=self.flyby_tt_jd - self.departure_tt_jd,
            return_days=self.return_tt_jd - self.flyby_tt_jd,
            duration_days=self.return_tt_jd - self.departure_tt_jd,
            c3_km2_per_s2=self.c3_km2_per_s2,
            vinf_departure_km_per_s=math.sqrt(self.c3_km2_per_s2),
            vinf_in_km_per_s=vin,
            vinf_out_km_per_s=vout,
            vinf_mismatch_km_per_s=vout - vin,
            turn_angle_deg=math.degrees(float(turn_angle_rad(self.vinf_in_km_per_s, self.vinf_out_km_per_s))),
            max_turn_angle_deg=math.degrees(float(max_turn_angle_rad(vin, vout, rp_min, self.planet.gm_km3_per_s2))),
            flyby_altitude_km=self.flyby_periapsis_km() - self.planet.radius_km,
            vinf_return_km_per_s=norm3(self.vinf_return_km_per_s),
            r_min_au=r_min_au,
            r_min_mission_day=jd_min - self.departure_tt_jd,
            r_min_utc=tt_jd_to_utc(jd_min),
            spe_scale_factor=spe_scale_factor(r_min_au),
        )
