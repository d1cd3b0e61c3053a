"""The tether model's own DOP853 (spacecosim_tether.dop853) against closed forms and against scipy's DOP853.

Independent references: the harmonic oscillator's and the Kepler orbit's closed-form solutions, and scipy's
``DOP853``, a separate implementation of the same method (Hairer, Nørsett & Wanner 1993, Sec. II.5–II.6) with
the same step-size controller: both must take nearly the same steps and agree to the integration tolerance.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy.integrate import DOP853
from spacecosim_tether.dop853 import Dop853
from spacecosim_twobody import KeplerOrbit


def _oscillator(t, y):
    return [y[1], -y[0]]


def _run(solver, t_end):
    while solver.t < t_end and solver.status == "running":
        solver.step()
    return solver


def test_harmonic_oscillator_matches_the_closed_form_at_the_tolerance():
    solver = _run(Dop853(_oscillator, 0.0, [1.0, 0.0], 20.0 * math.pi, rtol=1e-10, atol=1e-12), 20.0 * math.pi)
    assert solver.status == "finished" and solver.t == 20.0 * math.pi
    # y = (cos t, −sin t): ten periods at rtol 1e-10 stay within 1e-8 (global error ≈ steps × local tolerance)
    assert abs(solver.y[0] - 1.0) < 1e-8 and abs(solver.y[1]) < 1e-8


def test_dense_output_is_the_solution_inside_each_step():
    solver = Dop853(_oscillator, 0.0, [1.0, 0.0], 10.0, rtol=1e-10, atol=1e-12)
    worst = 0.0
    while solver.status == "running":
        solver.step()
        interp = solver.dense_output()
        for x in (0.1, 0.37, 0.5, 0.81):
            t = interp.t_old + x * (interp.t - interp.t_old)
            worst = max(worst, abs(interp(t)[0] - math.cos(t)), abs(interp(t)[1] + math.sin(t)))
        assert interp(interp.t_old).tolist() == pytest.approx([math.cos(interp.t_old), -math.sin(interp.t_old)],
                                                               abs=1e-8)
    # the interpolant is of order 7: its error stays of the order of the step's own error
    assert worst < 1e-8


def test_kepler_orbit_against_the_universal_variable_closed_form():
    mu = 3.986004418e14
    r0, v0 = np.array([7.0e6, 0.0, 0.0]), np.array([0.0, 7.9e3, 1.0e3])

    def rhs(t, y):
        r3 = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) ** 1.5
        return [y[3], y[4], y[5], -mu * y[0] / r3, -mu * y[1] / r3, -mu * y[2] / r3]

    t_end = 20000.0
    solver = _run(Dop853(rhs, 0.0, [*r0, *v0], t_end, rtol=1e-11, atol=1e-6), t_end)
    r_exact, v_exact = KeplerOrbit(r0, v0, mu).state_after(t_end)
    assert np.max(np.abs(solver.y[:3] - r_exact)) < 1e-2  # m, over ~3.5 orbits
    assert np.max(np.abs(solver.y[3:] - v_exact)) < 1e-5  # m/s


def test_same_steps_and_results_as_scipys_dop853():
    """Same method and controller: the step sequences agree in count to a few steps and the states to rtol."""
    mu = 3.986004418e14

    def rhs(t, y):
        r3 = (y[0] * y[0] + y[1] * y[1]) ** 1.5
        return [y[2], y[3], -mu * y[0] / r3, -mu * y[1] / r3]

    y0, t_end = [6.6e6, 0.0, 0.0, 8.5e3], 30000.0
    ours = Dop853(rhs, 0.0, y0, t_end, rtol=1e-10, atol=1e-6)
    theirs = DOP853(lambda t, y: np.array(rhs(t, y)), 0.0, y0, t_end, rtol=1e-10, atol=1e-6)
    n_ours = n_theirs = 0
    while ours.status == "running":
        ours.step()
        n_ours += 1
    while theirs.status == "running":
        theirs.step()
        n_theirs += 1
    assert abs(n_ours - n_theirs) <= max(2, n_theirs // 100)
    assert np.allclose(ours.y, theirs.y, rtol=1e-7, atol=1e-3)


def test_pickled_solver_continues_bit_for_bit():
    solver = Dop853(_oscillator, 0.0, [1.0, 0.0], 50.0, rtol=1e-10, atol=1e-12)
    for _ in range(7):
        solver.step()
    copy = pickle.loads(pickle.dumps(solver))
    assert copy.fun is None  # the right-hand side is its owner's closure: set again after loading
    copy.fun = _oscillator
    for _ in range(20):
        solver.step()
        copy.step()
    assert copy.y.tolist() == solver.y.tolist() and copy.t == solver.t
    assert copy.dense_output()(copy.t - 0.01).tolist() == solver.dense_output()(solver.t - 0.01).tolist()


def test_stops_at_t_bound_and_refuses_bad_arguments():
    solver = _run(Dop853(_oscillator, 0.0, [1.0, 0.0], 1.5, rtol=1e-8, atol=1e-10), math.inf)
    assert solver.status == "finished" and solver.t == 1.5
    with pytest.raises(RuntimeError):
        solver.step()
    for kwargs in ({"rtol": 0.0, "atol": 1e-6}, {"rtol": 1e-6, "atol": -1.0}, {"rtol": 1e-6, "atol": [1e-6]}):
        with pytest.raises(ValueError):
            Dop853(_oscillator, 0.0, [1.0, 0.0], 1.0, **kwargs)
    with pytest.raises(ValueError):
        Dop853(_oscillator, 1.0, [1.0, 0.0], 0.0, rtol=1e-6, atol=1e-6)
