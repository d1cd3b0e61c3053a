"""Exact two-body propagation in universal variables (any conic), for one time of flight or many.

Universal-variable formulation with Stumpff functions, as in Curtis, *Orbital Mechanics for Engineering
Students* (3rd ed., 2014), Algorithms 3.3–3.4, and Vallado, *Fundamentals of Astrodynamics and Applications*
(4th ed., 2013), Algorithm 8 (KEPLER) for the starting guesses. Valid for elliptic, parabolic and hyperbolic
arcs alike. Units: any consistent set; the helio model uses km, s, km/s and km³/s², the tether model m, s, m/s
and m³/s².

One algorithm for a scalar time of flight and for an array of them. A scalar goes through exactly the IEEE
operations of a one-element array (the transcendental functions and the cube are numpy's, whose float64 loops
serve a scalar and an array element alike; squares are products), without the masks of the Stumpff functions
and the array bookkeeping: about eight times cheaper, and the FMUs propagate one date per communication step
(``tests/physics/test_twobody.py`` checks the two bit for bit). In a longer array Newton's method iterates
until every element has converged, so an element may take an iteration more than alone (a change in the last
bits only).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .vectors import dot3, norm3, norms

_MAX_ITERATIONS = 60
_RELATIVE_TOLERANCE = 1e-12  # on χ: ≈ 1e-4 s of flight at 1 AU, far above round-off
_SERIES_BELOW = 1e-3  # |z| below which the Stumpff functions are their Taylor series

Real = float | NDArray[np.float64]


def _cube(x: Real) -> Real:
    """x³ by numpy's float64 power loop (not x·x·x, which rounds differently)."""
    return np.power(x, 3.0)


# The branches of C(z) and S(z); ``root`` is √|z|, ``cube`` z³ (series) or root³.
def _c_series(z: Real, cube: Real) -> Real:
    return 0.5 - z / 24.0 + z * z / 720.0 - cube / 40320.0


def _s_series(z: Real, cube: Real) -> Real:
    return 1.0 / 6.0 - z / 120.0 + z * z / 5040.0 - cube / 362880.0


def _c_positive(z: Real, root: Real) -> Real:
    return (1.0 - np.cos(root)) / z


def _s_positive(root: Real, cube: Real) -> Real:
    return (root - np.sin(root)) / cube


def _c_negative(z: Real, root: Real) -> Real:
    return (np.cosh(root) - 1.0) / (-z)


def _s_negative(root: Real, cube: Real) -> Real:
    return (np.sinh(root) - root) / cube


def _stumpff(z: Real) -> tuple[Real, Real]:
    """(C(z), S(z)): their Taylor series for |z| < 1e-3 (4 terms, error < 1e-17), else the closed forms.

    A float gives floats by the operations that a one-element array goes through (√ is exact in both).
    """
    if isinstance(z, float):
        if abs(z) < _SERIES_BELOW:
            cube = float(_cube(z))
            return float(_c_series(z, cube)), float(_s_series(z, cube))
        if z > 0.0:
            root = math.sqrt(z)
            return float(_c_positive(z, root)), float(_s_positive(root, float(_cube(root))))
        root = math.sqrt(-z)
        return float(_c_negative(z, root)), float(_s_negative(root, float(_cube(root))))
    c, s = np.empty_like(z), np.empty_like(z)
    small = np.abs(z) < _SERIES_BELOW
    pos, neg = (z > 0) & ~small, (z < 0) & ~small
    zs = z[small]
    cube = _cube(zs)
    c[small], s[small] = _c_series(zs, cube), _s_series(zs, cube)
    zp = z[pos]
    root = np.sqrt(zp)
    c[pos], s[pos] = _c_positive(zp, root), _s_positive(root, _cube(root))
    zn = z[neg]
    root = np.sqrt(-zn)
    c[neg], s[neg] = _c_negative(zn, root), _s_negative(root, _cube(root))
    return c, s


def stumpff_c(z: ArrayLike) -> Real:
    """Stumpff function C(z) = (1 − cos √z)/z (continued through z ≤ 0) [1]; a float for a float."""
    return _stumpff(z if isinstance(z, float) else np.asarray(z, dtype=float))[0]


def stumpff_s(z: ArrayLike) -> Real:
    """Stumpff function S(z) = (√z − sin √z)/z^(3/2) (continued through z ≤ 0) [1]; a float for a float."""
    return _stumpff(z if isinstance(z, float) else np.asarray(z, dtype=float))[1]


class KeplerOrbit:
    """The two-body orbit through the state (``r0``, ``v0``): states at any time from it, in closed form.

    Parameters
    ----------
    r0 : array_like, shape (3,)
        Initial position [km or m].
    v0 : array_like, shape (3,)
        Initial velocity [km/s or m/s].
    mu : float
        Gravitational parameter of the central body [km³/s² or m³/s²].

    Notes
    -----
    Holds what every propagation from the same state shares (|r0|, r0·v0, α = 1/a); :meth:`state_after`
    then costs the Newton iterations alone. Attributes ``r0``, ``v0`` (float arrays) and ``mu`` as given.
    """

    __slots__ = ("r0", "v0", "mu", "_r0_list", "_v0_list", "_sqrt_mu", "_r0n", "_rv0", "_alpha", "_sigma0")

    def __init__(self, r0: ArrayLike, v0: ArrayLike, mu: float) -> None:
        self.r0 = np.asarray(r0, dtype=float)
        self.v0 = np.asarray(v0, dtype=float)
        self.mu = mu
        self._r0_list = self.r0.tolist()
        self._v0_list = self.v0.tolist()
        self._sqrt_mu = math.sqrt(mu)
        self._r0n = norm3(self._r0_list)
        self._rv0 = dot3(self._r0_list, self._v0_list)
        self._alpha = 2.0 / self._r0n - dot3(self._v0_list, self._v0_list) / mu  # 1/a
        self._sigma0 = self._r0n * (self._rv0 / self._r0n) / self._sqrt_mu  # r0·vr0/√μ

    def state_after(self, dt_s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position and velocity after ``dt_s`` [s] (any sign; float or array), shape ``np.shape(dt_s) + (3,)``.

        Raises
        ------
        RuntimeError
            If the universal Kepler equation does not converge (not seen for physical input).

        Notes
        -----
        Newton's method on the universal Kepler equation
        F(χ) = σ0 χ² C + (1 − α r0) χ³ S + r0 χ − √μ Δt = 0 with σ0 = r0·v0/√μ, α = 1/a, z = α χ²,
        dF/dχ = r (Curtis, Algorithm 3.3); then the Lagrange coefficients f, g, ḟ, ġ (Algorithm 3.4).
        """
        scalar = isinstance(dt_s, float | int)
        if not scalar:
            dt_array = np.asarray(dt_s, dtype=float)
            scalar = dt_array.ndim == 0
        dt = float(dt_s) if scalar else dt_array.reshape(-1)
        sqrt_mu, r0n, alpha, sigma0 = self._sqrt_mu, self._r0n, self._alpha, self._sigma0
        chi = _initial_guess(self._rv0, r0n, alpha, dt, self.mu)
        for _ in range(_MAX_ITERATIONS):
            chi2 = chi * chi
            z = alpha * chi2
            c, s = _stumpff(z)
            chi3 = float(_cube(chi)) if scalar else _cube(chi)
            f = sigma0 * chi2 * c + (1.0 - alpha * r0n) * chi3 * s + r0n * chi - sqrt_mu * dt
            r = sigma0 * chi * (1.0 - z * s) + (1.0 - alpha * r0n) * chi2 * c + r0n  # dF/dχ = r > 0
            step = f / r
            chi = chi - step
            if scalar:
                if abs(step) <= _RELATIVE_TOLERANCE * max(1.0, abs(chi)):
                    break
            elif np.all(np.abs(step) <= _RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(chi))):
                break
        else:
            raise RuntimeError("universal Kepler equation did not converge")
        chi2 = chi * chi
        z = alpha * chi2
        c, s = _stumpff(z)
        f = 1.0 - chi2 / r0n * c
        g = dt - (float(_cube(chi)) if scalar else _cube(chi)) / sqrt_mu * s
        if scalar:  # the element-wise products and sums of the array form, on floats
            r_vec = np.array([f * x + g * y for x, y in zip(self._r0_list, self._v0_list, strict=True)])
        else:
            r_vec = f[:, None] * self.r0 + g[:, None] * self.v0
        rn = norms(r_vec)
        fdot = sqrt_mu / (rn * r0n) * (z * s - 1.0) * chi
        gdot = 1.0 - chi2 / rn * c
        if scalar:
            fdot, gdot = float(fdot), float(gdot)
            return r_vec, np.array([fdot * x + gdot * y for x, y in zip(self._r0_list, self._v0_list, strict=True)])
        v_vec = fdot[:, None] * self.r0 + gdot[:, None] * self.v0
        shape = np.shape(dt_s) + (3,)
        return r_vec.reshape(shape), v_vec.reshape(shape)


def propagate(r0: ArrayLike, v0: ArrayLike, dt_s: ArrayLike,
              mu: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two-body state after ``dt_s`` from the state (``r0``, ``v0``): ``KeplerOrbit(r0, v0, mu).state_after(dt_s)``.

    Parameters
    ----------
    r0 : array_like, shape (3,)
        Initial position [km or m].
    v0 : array_like, shape (3,)
        Initial velocity [km/s or m/s].
    dt_s : float or array_like
        Time(s) of flight from the initial state [s], any sign.
    mu : float
        Gravitational parameter of the central body [km³/s² or m³/s²].

    Returns
    -------
    r, v : ndarray
        Position and velocity, shape ``np.shape(dt_s) + (3,)``, in the units of ``r0`` and ``v0``.

    Raises
    ------
    RuntimeError
        If the universal Kepler equation does not converge (not seen for physical input).
    """
    return KeplerOrbit(r0, v0, mu).state_after(dt_s)


def _initial_guess(rv0: float, r0n: float, alpha: float, dt: Real, mu: float) -> Real:
    """Vallado (2013) Algorithm 8 starting values of the universal variable χ [√km or √m]; rv0 = r0·v0."""
    sqrt_mu = math.sqrt(mu)
    if alpha > 1e-12 / r0n:  # ellipse
        return sqrt_mu * dt * alpha
    if alpha < -1e-12 / r0n:  # hyperbola
        a = 1.0 / alpha
        sign = np.sign(dt)
        sign = np.where(sign == 0, 1.0, sign)
        arg = (-2.0 * mu * alpha * dt) / (rv0 + sign * math.sqrt(-mu * a) * (1.0 - r0n * alpha))
        with np.errstate(invalid="ignore", divide="ignore"):
            guess = sign * math.sqrt(-a) * np.log(arg)
        fallback = sqrt_mu * dt / r0n
        # the logarithmic guess is for clearly hyperbolic arcs; near-parabolic ones may give the wrong sign
        chosen = np.where(np.isfinite(guess) & (arg > 0) & (guess * sign > 0), guess, fallback)
        return float(chosen) if np.ndim(dt) == 0 else chosen
    return sqrt_mu * dt / r0n  # near-parabolic: first-order guess, Newton does the rest
