"""Eq. (1) of the tether note: the ten-state equations of motion of the elastic dumbbell, as pure functions.

State vector ``y = [R, Ṙ, θ, θ̇, β, β̇, η, η̇, L, L̇]`` in m, m/s, rad, rad/s (index constants below).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from spacecosim_twobody import MU_EARTH_M3_PER_S2


def state_floats(y: Sequence[float]) -> list[float]:
    """The state as a list of Python floats (fast scalar math)."""
    return y.tolist() if isinstance(y, np.ndarray) else [float(v) for v in y]


ITH, IB, IBD = 2, 4, 5
"""Indices of θ, β and β̇ in the state vector (the ones the stepper's events read)."""


def tension_N(length_m: float, unstretched_length_m: float, stiffness_EA_N: float) -> float:
    """Tether tension T = EA·ε·U(ε) [N] with the strain ε = L/L0 − 1 (zero when slack).

    Notes
    -----
    Eq. (1), term (EA/Me) ε_t U(ε_t), U(ε) = 1 for ε ≥ 0 and 0 otherwise.
    """
    strain = length_m / unstretched_length_m - 1.0
    return stiffness_EA_N * strain if strain > 0.0 else 0.0


def damping_accel_m_per_s2(length_rate_m_per_s: float, unstretched_rate_m_per_s: float, damping_ratio: float,
                           stiffness_EA_N: float, equivalent_mass_kg: float, unstretched_length_m: float) -> float:
    """Axial damping acceleration 2ζ·√(EA/(Me·L0))·(L̇ − L̇0) [m/s²].

    Notes
    -----
    Misprint resolved (docs/tether.md, "The misprints and where each is resolved", item 3): the print's
    2ζ(EA/Me)(L̇ − L̇0) has the dimension N/(kg)·(m/s), not an acceleration; ζ is a damping ratio of the axial
    mode, whose angular frequency is √(EA/(Me·L0)). The note uses ζ = 0, so it never acts in Table 1. Applied
    only while the tether is taut (ε > 0): a slack tether transmits no force, elastic or viscous (our choice;
    irrelevant for ζ = 0).
    """
    if damping_ratio == 0.0:
        return 0.0
    omega = math.sqrt(stiffness_EA_N / (equivalent_mass_kg * unstretched_length_m))
    return 2.0 * damping_ratio * omega * (length_rate_m_per_s - unstretched_rate_m_per_s)


def eq1_rhs(y: Sequence[float], unstretched_length_m: float, unstretched_rate_m_per_s: float,
            rlv_mass_kg: float, payload_mass_kg: float, tether_density_kg_per_m: float,
            stiffness_EA_N: float, damping_ratio: float = 0.0,
            mu_m3_per_s2: float = MU_EARTH_M3_PER_S2) -> NDArray[np.float64]:
    """Time derivative of the ten states, Eq. (1) of the note with its misprints resolved, as an array (the
    equations and their parameters: :func:`eq1_derivatives`, which gives the same numbers as Python floats)."""
    return np.array(eq1_derivatives(state_floats(y), unstretched_length_m, unstretched_rate_m_per_s, rlv_mass_kg,
                                    payload_mass_kg, tether_density_kg_per_m, stiffness_EA_N, damping_ratio,
                                    mu_m3_per_s2))


def eq1_derivatives(y: list[float], unstretched_length_m: float, unstretched_rate_m_per_s: float,
                    rlv_mass_kg: float, payload_mass_kg: float, tether_density_kg_per_m: float,
                    stiffness_EA_N: float, damping_ratio: float = 0.0,
                    mu_m3_per_s2: float = MU_EARTH_M3_PER_S2) -> list[float]:
    """Time derivative of the ten states, Eq. (1) of the note with its misprints resolved, as a list of Python
    floats from a list of Python floats: the form the tether's own DOP853 integrates (no array made and read back
    at each of its evaluations; :func:`eq1_rhs` takes any sequence and gives an array).

    Parameters
    ----------
    y : list of float, length 10
        ``[R, Ṙ, θ, θ̇, β, β̇, η, η̇, L, L̇]`` [m, m/s, rad, rad/s, rad, rad/s, rad, rad/s, m, m/s].
    unstretched_length_m, unstretched_rate_m_per_s : float
        L0 [m] and L̇0 [m/s] from the deployment law at this time.
    rlv_mass_kg, payload_mass_kg : float
        m1, m2 [kg].
    tether_density_kg_per_m : float
        ρ_t [kg/m]; m_t = ρ_t·L0.
    stiffness_EA_N : float
        EA [N].
    damping_ratio : float
        ζ [1].
    mu_m3_per_s2 : float
        μ [m³/s²].

    Returns
    -------
    list of float, length 10
        dy/dt.

    Notes
    -----
    With k = (Me/M)(L/R)², Ω = θ̇ + β̇, c² = cos²β cos²η (docs/tether.md, "The misprints and where each is resolved")::

        R̈ = R θ̇² − μ/R² + (3/2)(μ/R²) k (1 − 3c²)
        θ̈ = −2(Ṙ/R) θ̇ + (3/2)(μ/R³) k sin2β cos²η
        β̈ = 2(Ṙ/R) θ̇ − Ω[(2 + μ_c) L̇/L − 2η̇ tanη] − (3/2)(μ/R³)(sin2β + k sin2β cos²η)
        η̈ = −(2 + μ_c)(L̇/L) η̇ − ½Ω² sin2η − (3/2)(μ/R³) cos²β sin2η
        L̈ = w² L − μ_c (L/2)[3(L̇/L)² + w²] − T/Me − 2ζ√(EA/(Me L0))(L̇ − L̇0),
        w² = Ω² cos²η + η̇² − (μ/R³)(1 − 3c²)

    Misprints of Eq. (1) resolved here:

    1. The print's (Me/M) L/R² is not dimensionless: k = (Me/M)(L/R)² (R̈, θ̈, β̈).
    2. The sign of the gravity-gradient coupling in θ̈ and of its companion in β̈ is printed the other way;
       as printed the total angular momentum h = R²θ̇ + (Me/M)L²cos²η Ω is not conserved. With the signs above
       θ̈ + β̈ carries no k-term and dh/dt = 0 exactly for a massless tether (tested).
    3. The damping term's form: see :func:`damping_accel_m_per_s2`.
    4. μ_c lacks 1/M in the print: see :func:`spacecosim_tether.mass.mass_properties`.
    """
    r, rd, _th, thd, b, bd, et, etd, length, ld = y
    l0 = unstretched_length_m
    m1, m2 = rlv_mass_kg, payload_mass_kg
    mt = tether_density_kg_per_m * l0
    a_ = m1 + 0.5 * mt
    b_ = m2 + 0.5 * mt
    m = m1 + m2 + mt
    me = a_ * b_ / m - mt / 6.0
    mu_c = mt * (b_ - 2.0 * a_) / (3.0 * m * me)
    mu_r2 = mu_m3_per_s2 / (r * r)
    mu_r3 = mu_r2 / r
    lr = length / r
    k = me / m * lr * lr
    cb = math.cos(b)
    ce = math.cos(et)
    ce2 = ce * ce
    c2 = cb * cb * ce2
    s2b = math.sin(2.0 * b)
    s2e = math.sin(2.0 * et)
    om = thd + bd
    ld_l = ld / length
    one_3c2 = 1.0 - 3.0 * c2
    rdd = r * thd * thd - mu_r2 + 1.5 * mu_r2 * k * one_3c2
    gg = 1.5 * mu_r3 * k * s2b * ce2
    rd_r_thd = rd / r * thd
    thdd = -2.0 * rd_r_thd + gg
    bdd = 2.0 * rd_r_thd - om * ((2.0 + mu_c) * ld_l - 2.0 * etd * math.tan(et)) - 1.5 * mu_r3 * s2b - gg
    etdd = -(2.0 + mu_c) * ld_l * etd - 0.5 * om * om * s2e - 1.5 * mu_r3 * cb * cb * s2e
    w2 = om * om * ce2 + etd * etd - mu_r3 * one_3c2
    strain = length / l0 - 1.0
    ldd = w2 * length - mu_c * 0.5 * length * (3.0 * ld_l * ld_l + w2)
    if strain > 0.0:
        ldd -= stiffness_EA_N * strain / me
        if damping_ratio != 0.0:
            ldd -= damping_accel_m_per_s2(ld, unstretched_rate_m_per_s, damping_ratio, stiffness_EA_N, me, l0)
    return [rd, rdd, thd, thdd, bd, bdd, etd, etdd, ld, ldd]
