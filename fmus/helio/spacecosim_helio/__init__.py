"""spacecosim_helio: heliocentric patched-conic flyby trajectories in plain Python (no FMI imports).

Modules: :mod:`.constants` (units, planets, sources), :mod:`.dates` (UTC ↔ TT), :mod:`.ephemeris` (pyerfa
planets in the J2000 ecliptic frame), :mod:`.closest_approach` (closest approach on an arc, with energy and
angular momentum; the arcs are propagated by :mod:`spacecosim_twobody`), :mod:`.lambert` (lamberthub Izzo
2015), :mod:`.flyby` (unpowered flyby geometry), :mod:`.trajectory` (Earth–planet–Earth trajectory),
:mod:`.search` and :mod:`.cli` (``spacecosim flyby-search``). See docs/trajectories.md.
"""

from .trajectory import FlybyTrajectory, Phase, TrajectorySummary

__all__ = ["FlybyTrajectory", "Phase", "TrajectorySummary"]
