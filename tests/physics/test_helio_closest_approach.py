"""Universal-variable Kepler propagation (``spacecosim_twobody``) on heliocentric arcs: closed-form checks and
invariants, and the exact closest approach.

Sources: the circular-orbit and period checks are closed form (T = 2π√(a³/μ)); Curtis, *Orbital Mechanics for
Engineering Students* (3rd ed.), Example 3.7 (r0 = [7000, -12124, 0] km, v0 = [2.6679, 4.6210, 0] km/s,
μ = 398600 km³/s², after 60 min: r = [-3297.8, 7413.4, 0] km, v = [-8.2977, -0.96309, 0] km/s); energy
v²/2 − μ/r and angular momentum r × v are two-body invariants.
"""

import math

import numpy as np
import pytest
from spacecosim_helio.closest_approach import (
    angular_momentum,
    arc_min_distance,
    min_distance_on_interval,
    next_periapsis,
    specific_energy,
)
from spacecosim_helio.constants import AU_KM, DAY_S, GM_SUN_KM3_PER_S2
from spacecosim_twobody import propagate

MU_EARTH_CURTIS = 398600.0


def test_curtis_example_3_7():
    r, v = propagate([7000.0, -12124.0, 0.0], [2.6679, 4.6210, 0.0], 3600.0, MU_EARTH_CURTIS)
    assert r == pytest.approx([-3297.8, 7413.4, 0.0], abs=1.0)
    assert v == pytest.approx([-8.2977, -0.96309, 0.0], abs=1e-3)


def test_circular_orbit_closed_form():
    r0 = AU_KM
    v_circ = math.sqrt(GM_SUN_KM3_PER_S2 / r0)
    period = 2 * math.pi * math.sqrt(r0**3 / GM_SUN_KM3_PER_S2)
    t = np.linspace(0.0, period, 13)
    r, v = propagate([r0, 0.0, 0.0], [0.0, v_circ, 0.0], t, GM_SUN_KM3_PER_S2)
    angle = 2 * math.pi * t / period
    expected = r0 * np.stack([np.cos(angle), np.sin(angle), 0 * angle], axis=-1)
    assert np.max(np.linalg.norm(r - expected, axis=-1)) < 1e-3  # km, of 1.5e8 km
    assert np.allclose(np.linalg.norm(v, axis=-1), v_circ, rtol=1e-12)


# elliptic (Venus-transfer-like), near-parabolic and hyperbolic heliocentric states
STATES = {
    "elliptic": ([AU_KM, 0.0, 0.0], [0.0, 27.0, 1.0]),
    "near-parabolic": ([AU_KM, 0.0, 0.0], [0.0, math.sqrt(2 * GM_SUN_KM3_PER_S2 / AU_KM) * (1 - 1e-9), 0.5]),
    "hyperbolic": ([AU_KM, 0.0, 0.0], [5.0, 45.0, 2.0]),
}


@pytest.mark.parametrize("name", STATES)
def test_energy_and_angular_momentum_constant_along_an_arc(name):
    r0, v0 = STATES[name]
    t = np.linspace(-200.0, 400.0, 61) * DAY_S
    r, v = propagate(r0, v0, t, GM_SUN_KM3_PER_S2)
    energy = specific_energy(r, v, GM_SUN_KM3_PER_S2)
    e0 = float(specific_energy(r0, v0, GM_SUN_KM3_PER_S2))
    scale = GM_SUN_KM3_PER_S2 / AU_KM  # km²/s², energy scale (the near-parabolic energy is ~0)
    assert np.max(np.abs(energy - e0)) / scale < 1e-11
    h = angular_momentum(r, v)
    h0 = angular_momentum(r0, v0)
    assert np.max(np.linalg.norm(h - h0, axis=-1)) / np.linalg.norm(h0) < 1e-11


@pytest.mark.parametrize("name", STATES)
def test_forward_then_back_returns_to_start(name):
    r0, v0 = STATES[name]
    r1, v1 = propagate(r0, v0, 300 * DAY_S, GM_SUN_KM3_PER_S2)
    r2, v2 = propagate(r1, v1, -300 * DAY_S, GM_SUN_KM3_PER_S2)
    assert np.linalg.norm(r2 - r0) < 1e-3 and np.linalg.norm(v2 - v0) < 1e-9


def test_period_of_an_ellipse():
    r0, v0 = STATES["elliptic"]
    a = -GM_SUN_KM3_PER_S2 / (2 * float(specific_energy(r0, v0, GM_SUN_KM3_PER_S2)))
    period = 2 * math.pi * math.sqrt(a**3 / GM_SUN_KM3_PER_S2)
    r, v = propagate(r0, v0, period, GM_SUN_KM3_PER_S2)
    assert np.linalg.norm(r - r0) < 1e-2 and np.linalg.norm(v - v0) < 1e-9
    assert next_periapsis(r0, v0, GM_SUN_KM3_PER_S2).period_s == pytest.approx(period, rel=1e-12)


@pytest.mark.parametrize("name", ["elliptic", "hyperbolic"])
def test_closest_approach_against_dense_sampling(name):
    r0, v0 = STATES[name]
    t = np.linspace(0.0, 300 * DAY_S, 30001)
    r, _ = propagate(r0, v0, t, GM_SUN_KM3_PER_S2)
    d = np.linalg.norm(r, axis=-1)
    r_min, t_min = min_distance_on_interval(r0, v0, GM_SUN_KM3_PER_S2, 0.0, t[-1])
    assert r_min <= d.min() + 1e-6
    assert r_min == pytest.approx(d.min(), rel=1e-9)
    assert t_min == pytest.approx(t[np.argmin(d)], abs=2 * (t[1] - t[0]))
    # the vectorised arc form agrees
    rv, tv = arc_min_distance(np.array(r0), np.array(v0), r[-1], t[-1], GM_SUN_KM3_PER_S2)
    assert float(rv) == pytest.approx(r_min, rel=1e-12) and float(tv) == pytest.approx(t_min, rel=1e-9)


def test_periapsis_behind_a_hyperbola_is_never_reached():
    r0, v0 = STATES["hyperbolic"]  # moving outwards (r·v > 0)
    assert next_periapsis(r0, v0, GM_SUN_KM3_PER_S2).time_to_s == math.inf
    r_min, t_min = min_distance_on_interval(r0, v0, GM_SUN_KM3_PER_S2, 0.0, 100 * DAY_S)
    assert t_min == 0.0 and r_min == pytest.approx(AU_KM)
