"""The tether cut: inertial states of both bodies by Eq. (2), their orbits, and the release summary."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from spacecosim_twobody.vectors import norm3

from .dynamics import state_floats as _floats
from .eq13 import eq13_apsis_change_m
from .mass import mass_properties
from .orbits import OrbitElements, elements_from_vectors
from .parameters import TetherParameters


def body_state_eq2(y: Sequence[float], r_i_m: float, r_i_dot_m_per_s: float = 0.0,
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inertial position and velocity of an end body, Eq. (2) of the note, S-XYZ frame.

    Parameters
    ----------
    y : sequence of float, length 10
        The state ``[R, Ṙ, θ, θ̇, β, β̇, η, η̇, L, L̇]``.
    r_i_m : float
        Signed distance of the body from the centre of mass along the tether [m] (r1 < 0, r2 > 0).
    r_i_dot_m_per_s : float
        ṙ_i [m/s]; 0 is the note's convention ("reel-in/reel-out operations have ended prior to the tether
        being cut (ṙ_i = 0)").

    Returns
    -------
    tuple of ndarray, shape (3,)
        Position [m] and velocity [m/s]: components along Î (out of the orbit plane), Ĵ, K̂ (orbit plane,
        θ measured from Ĵ towards K̂).

    Notes
    -----
    R_i = −r_i sinη Î + [R cosθ + r_i cosη cos(θ+β)] Ĵ + [R sinθ + r_i cosη sin(θ+β)] K̂ and V_i its time
    derivative. Misprint 4 resolved (docs/tether.md, "The misprints and where each is resolved"): the J
    component of V_i in the print reads
    Ṙ cosθ − Rθ̇ cosθ; the derivative of R cosθ is Ṙ cosθ − Rθ̇ sinθ. The ṙ_i term,
    ṙ_i[−sinη Î + cosη cos(θ+β) Ĵ + cosη sin(θ+β) K̂], is added when ``r_i_dot_m_per_s`` is non-zero.
    """
    r, rd, th, thd, b, bd, et, etd, _, _ = _floats(y)
    ri, rid = r_i_m, r_i_dot_m_per_s
    om = thd + bd
    ce, se = math.cos(et), math.sin(et)
    ct, st = math.cos(th), math.sin(th)
    ca, sa = math.cos(th + b), math.sin(th + b)
    position = np.array((-ri * se, r * ct + ri * ce * ca, r * st + ri * ce * sa))
    velocity = np.array((
        -ri * etd * ce - rid * se,
        rd * ct - r * thd * st - ri * etd * se * ca - ri * om * ce * sa + rid * ce * ca,
        rd * st + r * thd * ct - ri * etd * se * sa + ri * om * ce * ca + rid * ce * sa,
    ))
    return position, velocity


@dataclass(frozen=True)
class ReleaseResult:
    """Everything about one tether cut.

    Attributes
    ----------
    time_s, time_orbits : float
        Time of the cut [s] and in periods of the starting orbit [1].
    state : ndarray, shape (10,)
        The ten states at the cut.
    unstretched_length_m, tether_length_at_release_m : float
        L0 and the stretched L at the cut [m].
    delta : float
        δ = β̇/n0 at the cut [1].
    rlv_position_m, rlv_velocity_m_per_s, payload_position_m, payload_velocity_m_per_s : ndarray
        Inertial states after the cut (Eq. 2), S-XYZ frame [m], [m/s].
    rlv_orbit, payload_orbit : OrbitElements
        Osculating two-body orbits after the cut.
    rlv_perigee_altitude_m : float
        "RLV placed at altitude" of Table 1 [m].
    payload_release_altitude_m : float
        "Payload deployed at altitude" of Table 1: the payload's altitude at the cut [m].
    payload_perigee_altitude_m, payload_apogee_altitude_m : float
        Apsides of the payload's orbit [m].
    max_tension_N : float
        Largest tension from t = 0 to the cut, the cut included [N].
    rlv_perigee_drop_m : float
        Starting perigee radius r_p minus the RLV's perigee radius after the cut [m]: the integrated
        counterpart of Eq. (13)'s (ΔR_h1)max (Eq. (12) at φ = π has the baseline a(1 − e) = r_p).
    eq13_rlv_perigee_drop_m : float
        Eq. (13) prediction of the RLV perigee drop with the stretched L and δ at the cut [m].
    cm_perigee_radius_m : float
        Osculating perigee radius of the centre of mass S at the cut [m] (R, Ṙ, θ̇ as a point mass).
    """

    time_s: float
    time_orbits: float
    state: NDArray[np.float64]
    unstretched_length_m: float
    tether_length_at_release_m: float
    delta: float
    rlv_position_m: NDArray[np.float64]
    rlv_velocity_m_per_s: NDArray[np.float64]
    payload_position_m: NDArray[np.float64]
    payload_velocity_m_per_s: NDArray[np.float64]
    rlv_orbit: OrbitElements
    payload_orbit: OrbitElements
    rlv_perigee_altitude_m: float
    payload_release_altitude_m: float
    payload_perigee_altitude_m: float
    payload_apogee_altitude_m: float
    max_tension_N: float
    rlv_perigee_drop_m: float
    eq13_rlv_perigee_drop_m: float
    cm_perigee_radius_m: float


def release_result(params: TetherParameters, time_s: float, y: Sequence[float], unstretched_length_m: float,
                   unstretched_rate_m_per_s: float, max_tension_N: float) -> ReleaseResult:
    """Cut the tether at ``time_s``: the bodies' inertial states, orbits and the Table 1 quantities.

    Parameters
    ----------
    params : TetherParameters
    time_s : float
        Time of the cut [s].
    y : sequence of float, length 10
        States at the cut.
    unstretched_length_m, unstretched_rate_m_per_s : float
        L0 [m], L̇0 [m/s] at the cut.
    max_tension_N : float
        Largest tension up to and including the cut [N].

    Notes
    -----
    r1 = −(B/M)L, r2 = (A/M)L (under Eq. 3) with the stretched L at the cut (docs/tether.md, "Choices where the
    note is silent or ambiguous", item 6). With
    ``include_axial_velocity_at_release``, ṙ_i = d/dt[(r_i/L)·L], which includes the slow change of B/M, A/M
    with the deployed tether mass (ṁ_t = ρ_t L̇0). Orbital elements come from the vectors, not from Eq. (4)/(12)
    (misprint 6).
    """
    y = np.asarray(y, dtype=float).copy()
    length, ld = float(y[8]), float(y[9])
    mdot = params.tether_density_kg_per_m * unstretched_rate_m_per_s
    mp = mass_properties(params.rlv_mass_kg, params.payload_mass_kg,
                         params.tether_density_kg_per_m * unstretched_length_m)
    r1, r2 = mp.rlv_fraction * length, mp.payload_fraction * length
    if params.include_axial_velocity_at_release:
        m = mp.total_kg
        a_ = params.rlv_mass_kg + 0.5 * params.tether_density_kg_per_m * unstretched_length_m
        b_ = params.payload_mass_kg + 0.5 * params.tether_density_kg_per_m * unstretched_length_m
        f1_dot = -mdot * (0.5 * m - b_) / m**2
        f2_dot = mdot * (0.5 * m - a_) / m**2
        r1_dot = mp.rlv_fraction * ld + f1_dot * length
        r2_dot = mp.payload_fraction * ld + f2_dot * length
    else:
        r1_dot = r2_dot = 0.0
    p1, v1 = body_state_eq2(y, r1, r1_dot)
    p2, v2 = body_state_eq2(y, r2, r2_dot)
    mu, re = params.mu_m3_per_s2, params.earth_radius_m
    o1 = elements_from_vectors(p1, v1, mu)
    o2 = elements_from_vectors(p2, v2, mu)
    delta = float(y[5]) / params.start_mean_motion_rad_per_s
    r, rd, thd = float(y[0]), float(y[1]), float(y[3])
    cm = elements_from_vectors(np.array((0.0, r, 0.0)), np.array((0.0, rd, r * thd)), mu)
    return ReleaseResult(
        time_s=time_s, time_orbits=time_s / params.orbit_period_s, state=y,
        unstretched_length_m=unstretched_length_m, tether_length_at_release_m=length, delta=delta,
        rlv_position_m=p1, rlv_velocity_m_per_s=v1, payload_position_m=p2, payload_velocity_m_per_s=v2,
        rlv_orbit=o1, payload_orbit=o2, rlv_perigee_altitude_m=o1.perigee_altitude_m(re),
        payload_release_altitude_m=norm3(p2) - re,
        payload_perigee_altitude_m=o2.perigee_altitude_m(re), payload_apogee_altitude_m=o2.apogee_altitude_m(re),
        max_tension_N=max_tension_N, rlv_perigee_drop_m=params.perigee_radius_m - o1.perigee_radius_m,
        eq13_rlv_perigee_drop_m=eq13_apsis_change_m(1, r1, delta, params.start_eccentricity),
        cm_perigee_radius_m=cm.perigee_radius_m,
    )
