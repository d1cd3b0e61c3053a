"""Heliocentric planet states from pyerfa's analytic ephemerides, in the J2000 ecliptic frame, km and km/s.

Frames
------
``erfa.plan94`` (Simon et al. 1994, Astron. Astrophys. 282, 663) gives heliocentric positions and velocities
of Mercury ... Neptune (index 3 is the Earth–Moon *barycentre*) referred to the mean equator and equinox of
J2000.0; ``erfa.epv00`` (VSOP2000-based, Earth itself, not the barycentre) gives the heliocentric Earth in the
BCRS, i.e. ICRS axes. The two equatorial frames differ by the ICRS frame bias (≈ 23 mas), far below the
accuracy of plan94 (≈ 1 arcsec for Venus, a few arcsec for Mars over 1800–2050), and both are treated as ICRS.

The model's one frame is the **heliocentric J2000 mean ecliptic and equinox** (``ECLIPJ2000``): x towards the
mean equinox of J2000.0, z along the J2000 mean ecliptic pole. The rotation from ICRS is
``erfa.ecm06(J2000)`` (IAU 2006 obliquity ε₀ = 84381.406″ with frame bias). The ecliptic frame is used because
Lambert's prograde sense (``lamberthub`` tests the sign of the transfer's angular momentum along z) is only
right when z is near the orbit normal of the planets.

Units: pyerfa returns AU and AU/day; this module converts to km and km/s (the model's units) once.
Dates are TT Julian dates (see :mod:`.dates`).
"""

from __future__ import annotations

import warnings

import erfa
import numpy as np
from numpy.typing import ArrayLike, NDArray
from spacecosim_twobody.vectors import rotate

from .constants import AU_KM, AU_PER_DAY_IN_KM_PER_S, planet

J2000_JD: float = 2_451_545.0
"""J2000.0 epoch as a TT Julian date [day]."""

_PLAN94_INDEX = {"mercury": 1, "venus": 2, "mars": 4, "jupiter": 5, "saturn": 6, "uranus": 7, "neptune": 8}

ICRS_TO_ECLIPJ2000: NDArray[np.float64] = np.asarray(erfa.ecm06(J2000_JD, 0.0), dtype=float)
"""Rotation matrix from ICRS (equatorial) to the J2000 mean ecliptic and equinox [1]."""


def _to_ecliptic(p_au: NDArray, v_au_per_day: NDArray) -> tuple[NDArray, NDArray]:
    r_km = rotate(ICRS_TO_ECLIPJ2000, p_au) * AU_KM
    v_km_per_s = rotate(ICRS_TO_ECLIPJ2000, v_au_per_day) * AU_PER_DAY_IN_KM_PER_S
    return r_km, v_km_per_s


def planet_state_km(name: str, jd_tt: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Heliocentric position [km] and velocity [km/s] of a planet, J2000 ecliptic frame.

    Parameters
    ----------
    name : str
        ``"earth"`` (``erfa.epv00``, the Earth itself), ``"venus"`` or ``"mars"`` (``erfa.plan94``).
    jd_tt : array_like
        TT Julian date(s) [day]; epv00 is valid 1900–2100, plan94 1000–3000 AD (outside: a ``ValueError``).

    Returns
    -------
    r_km, v_km_per_s : ndarray
        Shape ``jd_tt.shape + (3,)``.
    """
    key = planet(name).name
    jd = np.asarray(jd_tt, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("error", erfa.ErfaWarning)
        try:
            if key == "earth":
                pvh, _ = erfa.epv00(jd, 0.0)
                p, v = pvh["p"], pvh["v"]
            else:
                pv = erfa.plan94(jd, 0.0, _PLAN94_INDEX[key])
                p, v = pv["p"], pv["v"]
        except erfa.ErfaWarning as exc:
            raise ValueError(f"ephemeris of {key} outside its validity: {exc}") from None
    return _to_ecliptic(p, v)
