"""Point-mass flight of the RLV after the tether cut: gravity, drag and lift in a non-rotating atmosphere.

Frame: the Earth-centred inertial S-XYZ frame of Eq. (2) of the tether note (orbit in the Y–Z plane, Î out of
the plane), 3-D vectors in metres and m/s. Forces per unit mass:

- gravity ``-μ r / |r|³`` (point-mass Earth, μ = 3.986004418e14 m³/s²);
- drag ``-ρ V² / (2β) · v̂`` with the ballistic coefficient β = m / (C_D·A) [kg/m²];
- lift ``(L/D) · ρ V² / (2β)`` along ``cos σ · û + sin σ · ŝ``, where σ is the bank angle, û the unit vector
  normal to the velocity in the plane of r and v, pointing away from the Earth ("lift up"), and ŝ = v̂ × û
  (a positive bank turns the lift to the right of the flight direction, seen with û as "up").

The atmosphere does not rotate with the Earth: the velocity relative to the air is the inertial velocity. The
note gives no orbit inclination, so the Earth's rotation (up to 465 m/s at the equator, about 6 % of the entry
speed) cannot be placed; it is neglected. The Earth is a sphere of radius R_E = 6378 km (the note's value) and
the altitude is ``|r| − R_E``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from spacecosim_atmosphere import density_kg_per_m3
from spacecosim_twobody import EARTH_RADIUS_M, MU_EARTH_M3_PER_S2
from spacecosim_twobody.vectors import cross3, dot3, norm3

from .dop853 import Dop853
from .parameters import TetherParameterError

ENTRY_INTERFACE_ALTITUDE_M = 120e3
"""Conventional entry-interface altitude [m] (400 000 ft for the Space Shuttle, ~122 km)."""

DEFAULT_BANK_ANGLE_DEG = 70.0
"""Default bank angle [deg]: cos 70° = 0.34 of the lift acts upward.

The mid-range of the Space Shuttle's entry bank angles (about 80° at entry interface, 50–70° through peak
heating), which control the sink rate. Lift up (σ = 0) lifts the L/D = 1 vehicle back out after each perigee
pass of a grazing orbit and stretches the final plunge; lift down (σ = 180°) dives it into the dense
atmosphere. Measured on a release with a 101 km perigee and 720 km apogee (the 4 000 kg / 800 km case),
β = 350 kg/m², r_n = 0.6 m: σ = 0° ends entry after 9.1 orbits with a stagnation peak of 44 W/cm² and 1.3 g;
45°: 8.5 orbits, 53 W/cm², 1.7 g; 70°: 7.7 orbits, 71 W/cm², 3.1 g; 90°: 7.3 orbits, 128 W/cm², 12 g;
180°: 5.5 orbits, 312 W/cm², 90 g (docs/tps.md).
"""


@dataclass(frozen=True)
class EntryVehicle:
    """Aerodynamic parameters of the RLV as a point mass.

    Attributes
    ----------
    ballistic_coefficient_kg_per_m2 : float
        β = m / (C_D·A) [kg/m²]; default 350 kg/m² (a 14 t winged RLV; docs/tps.md, "RLV flight after the
        cut").
    lift_to_drag : float
        Hypersonic lift-to-drag ratio L/D [1]; default 1.0.
    bank_angle_deg : float
        Constant bank angle σ [deg] of the lift vector about the velocity, 0 = lift up; default 70°
        (see :data:`DEFAULT_BANK_ANGLE_DEG`).
    nose_radius_m : float
        Nose radius [m] for stagnation heating (not used by the flight itself); default 0.6 m.

    A value out of range raises :class:`~spacecosim_tether.parameters.TetherParameterError` naming the field.
    """

    ballistic_coefficient_kg_per_m2: float = 350.0
    lift_to_drag: float = 1.0
    bank_angle_deg: float = DEFAULT_BANK_ANGLE_DEG
    nose_radius_m: float = 0.6

    def __post_init__(self) -> None:
        for name, ok, reason in (
                ("ballistic_coefficient_kg_per_m2", self.ballistic_coefficient_kg_per_m2 > 0.0, "must be > 0"),
                ("lift_to_drag", self.lift_to_drag >= 0.0, "must be >= 0"),
                ("bank_angle_deg", True, "must be finite"),
                ("nose_radius_m", self.nose_radius_m > 0.0, "must be > 0")):
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise TetherParameterError(name, value, reason)


def perigee_radius_m(position_m: Sequence[float], velocity_m_per_s: Sequence[float],
                     mu_m3_per_s2: float = MU_EARTH_M3_PER_S2) -> float:
    """Radius of perigee [m] of the osculating Kepler orbit of a state (any conic).

    Notes
    -----
    r_p = h² / (μ (1 + e)) with h = |r × v| and the eccentricity vector e = (v × h)/μ − r̂ (Vallado 2013,
    Algorithm 9); valid for ellipses, parabolas and hyperbolas.
    """
    r = np.asarray(position_m, dtype=float)
    v = np.asarray(velocity_m_per_s, dtype=float)
    h = cross3(r, v)
    e = cross3(v, h) / mu_m3_per_s2 - r / norm3(r)
    return dot3(h, h) / (mu_m3_per_s2 * (1.0 + norm3(e)))


def perigee_enters_atmosphere(position_m: Sequence[float], velocity_m_per_s: Sequence[float],
                              interface_altitude_m: float = ENTRY_INTERFACE_ALTITUDE_M, *,
                              mu_m3_per_s2: float = MU_EARTH_M3_PER_S2,
                              earth_radius_m: float = EARTH_RADIUS_M) -> bool:
    """Whether the osculating orbit of a state reaches below the entry interface.

    Parameters
    ----------
    position_m, velocity_m_per_s : sequence of 3 floats
        Inertial state [m, m/s].
    interface_altitude_m : float
        Altitude of the top of the sensible atmosphere [m]; default 120 km.

    Returns
    -------
    bool
        True if the perigee altitude is below the interface or the vehicle is already below it. False means
        the release does not enter: there is no entry heating to compute (never invent one).
    """
    interface_radius = earth_radius_m + interface_altitude_m
    if norm3(position_m) < interface_radius:
        return True
    return perigee_radius_m(position_m, velocity_m_per_s, mu_m3_per_s2) < interface_radius


def flight_path_angle_rad(position_m: Sequence[float], velocity_m_per_s: Sequence[float]) -> float:
    """Flight-path angle γ [rad] of the velocity above the local horizontal (negative when descending)."""
    r, v = position_m, velocity_m_per_s
    rv = r[0] * v[0] + r[1] * v[1] + r[2] * v[2]
    speed = norm3(v)
    if speed == 0.0:
        return 0.0
    return math.asin(max(-1.0, min(1.0, rv / (norm3(r) * speed))))


class EntryFlight:
    """Continuous point-mass flight of the RLV from the cut to the end of entry.

    One DOP853 solver is kept across :meth:`advance` calls (never restarted at a communication point); its
    dense output places the state exactly at each requested time. The end condition (speed below
    ``end_speed_m_per_s`` or altitude below ``end_altitude_m``) is located by root-finding on the dense
    output; from then on ``entry_complete`` is True and the state is frozen at the end point.

    Parameters
    ----------
    t0_s : float
        Time of the initial state [s] (scenario time).
    position_m, velocity_m_per_s : sequence of 3 floats
        Inertial state at ``t0_s`` [m, m/s], S-XYZ frame.
    vehicle : EntryVehicle
        Ballistic coefficient, L/D and bank angle.
    end_speed_m_per_s : float
        Entry ends when the speed falls below this [m/s]; default 1000 m/s (the end of hypersonic heating:
        q ∝ V³ is then below 1 % of its value at 4.6 km/s).
    end_altitude_m : float
        Entry ends when the altitude falls below this [m]; default 20 km.
    density : callable, optional
        Density [kg/m³] as a function of altitude [m]; default the Vallado (2013) piecewise-exponential
        atmosphere of :mod:`spacecosim_atmosphere` (evaluated at 0 m for trial points below the surface).
    mu_m3_per_s2, earth_radius_m : float
        Gravitational parameter [m³/s²] and Earth radius [m].
    rtol : float
        Relative tolerance of the integrator; absolute tolerances are 1e-3 m and 1e-6 m/s.
    """

    def __init__(self, t0_s: float, position_m: Sequence[float], velocity_m_per_s: Sequence[float],
                 vehicle: EntryVehicle | None = None, end_speed_m_per_s: float = 1000.0,
                 end_altitude_m: float = 20e3, *, density: Callable[[float], float] | None = None,
                 mu_m3_per_s2: float = MU_EARTH_M3_PER_S2, earth_radius_m: float = EARTH_RADIUS_M,
                 rtol: float = 1e-10) -> None:
        self.vehicle = vehicle or EntryVehicle()
        y0 = np.concatenate([np.asarray(position_m, dtype=float), np.asarray(velocity_m_per_s, dtype=float)])
        if y0.shape != (6,) or not np.all(np.isfinite(y0)):
            raise ValueError("position_m and velocity_m_per_s must be finite 3-vectors")
        if not norm3(y0[:3]) > 0.0:
            raise ValueError("position_m must not be the Earth's centre")
        if not end_speed_m_per_s >= 0.0:
            raise ValueError(f"end_speed_m_per_s must be >= 0, got {end_speed_m_per_s!r}")
        self.end_speed_m_per_s = float(end_speed_m_per_s)
        self.end_altitude_m = float(end_altitude_m)
        self.mu_m3_per_s2 = float(mu_m3_per_s2)
        self.earth_radius_m = float(earth_radius_m)
        self._density = density or self._default_density
        self._half_over_beta = 0.5 / self.vehicle.ballistic_coefficient_kg_per_m2
        bank = math.radians(self.vehicle.bank_angle_deg)
        self._lift_up = self.vehicle.lift_to_drag * math.cos(bank)
        self._lift_side = self.vehicle.lift_to_drag * math.sin(bank)
        self._solver = Dop853(self._rhs, float(t0_s), y0, t_bound=math.inf, rtol=rtol,
                              atol=np.array([1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6]))
        self._dense = None
        self._event_s: float | None = None
        self.entry_complete = False
        self._set_state(float(t0_s), y0)
        if self._end_margin(y0) <= 0.0:
            self.entry_complete = True

    # -- state (pickle, copy.deepcopy) -----------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, object]:
        """The flight's complete state (the solver without its right-hand side, :class:`~.dop853.Dop853`):
        the state at ``time_s``, the last step's interpolant, the located end of entry."""
        return self.__dict__.copy()

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._solver.fun = self._rhs

    # -- physics ---------------------------------------------------------------------------------------------
    @staticmethod
    def _default_density(altitude_m: float) -> float:
        return density_kg_per_m3(altitude_m if altitude_m > 0.0 else 0.0)

    def _aero(self, y: Sequence[float]) -> tuple[float, float, float]:
        """Aerodynamic acceleration [m/s²] (drag + lift) of state y."""
        x, yy, z, vx, vy, vz = y
        r = math.sqrt(x * x + yy * yy + z * z)
        v2 = vx * vx + vy * vy + vz * vz
        if v2 == 0.0:
            return 0.0, 0.0, 0.0
        v = math.sqrt(v2)
        drag = self._density(r - self.earth_radius_m) * v2 * self._half_over_beta  # magnitude [m/s²]
        ux, uy, uz = vx / v, vy / v, vz / v
        ax, ay, az = -drag * ux, -drag * uy, -drag * uz
        if self._lift_up or self._lift_side:
            # "up": the component of r̂ normal to v̂; "side": v̂ × up.
            rx, ry, rz = x / r, yy / r, z / r
            c = rx * ux + ry * uy + rz * uz
            nx, ny, nz = rx - c * ux, ry - c * uy, rz - c * uz
            n = math.sqrt(nx * nx + ny * ny + nz * nz)
            if n > 1e-12:  # no defined "up" for purely radial flight: no lift
                nx, ny, nz = nx / n, ny / n, nz / n
                sx, sy, sz = uy * nz - uz * ny, uz * nx - ux * nz, ux * ny - uy * nx
                lu, ls = drag * self._lift_up, drag * self._lift_side
                ax += lu * nx + ls * sx
                ay += lu * ny + ls * sy
                az += lu * nz + ls * sz
        return ax, ay, az

    def _rhs(self, t: float, y: NDArray[np.float64]) -> list[float]:
        x, yy, z, vx, vy, vz = y
        r2 = x * x + yy * yy + z * z
        g = -self.mu_m3_per_s2 / (r2 * math.sqrt(r2))
        ax, ay, az = self._aero(y)
        return [vx, vy, vz, g * x + ax, g * yy + ay, g * z + az]

    def _end_margin(self, y: Sequence[float]) -> float:
        """min(speed − end speed, altitude − end altitude): the end condition is met when it is <= 0."""
        altitude = norm3(y[:3]) - self.earth_radius_m
        return min(norm3(y[3:6]) - self.end_speed_m_per_s, altitude - self.end_altitude_m)

    # -- state -----------------------------------------------------------------------------------------------
    def _set_state(self, t: float, y: NDArray[np.float64]) -> None:
        self.time_s = t
        self.position_m = np.array(y[:3])
        self.velocity_m_per_s = np.array(y[3:6])
        self.altitude_m = float(norm3(y[:3]) - self.earth_radius_m)
        self.speed_m_per_s = float(norm3(y[3:6]))
        self.flight_path_angle_rad = flight_path_angle_rad(y[:3], y[3:6])
        # The magnitude of the aerodynamic (drag + lift) acceleration: the sensed deceleration [m/s²].
        self.deceleration_m_per_s2 = float(norm3(self._aero(y)))

    def advance(self, t_end_s: float) -> None:
        """Integrate to ``t_end_s`` [s], or to the end of entry if that comes first (then the state freezes).

        Raises
        ------
        ValueError
            If ``t_end_s`` is before the current time.
        RuntimeError
            If the integrator fails.
        """
        if t_end_s < self.time_s:
            raise ValueError(f"cannot advance backwards: t_end_s={t_end_s} s < time_s={self.time_s} s")
        if self.entry_complete:
            return
        while True:
            if self._event_s is not None and self._event_s <= t_end_s:
                self._set_state(self._event_s, self._dense(self._event_s))
                self.entry_complete = True
                return
            if self._dense is not None and t_end_s <= self._solver.t:
                self._set_state(t_end_s, self._dense(t_end_s))
                return
            if t_end_s == self._solver.t:
                self._set_state(t_end_s, self._solver.y)
                return
            self._step()

    def _step(self) -> None:
        solver = self._solver
        t_old = solver.t
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"entry flight integration failed at t = {t_old} s: {message}")
        self._dense = solver.dense_output()
        if self._end_margin(solver.y) <= 0.0:
            dense = self._dense
            self._event_s = brentq(lambda t: self._end_margin(dense(t)), t_old, solver.t,
                                   xtol=1e-9, rtol=1e-14)
