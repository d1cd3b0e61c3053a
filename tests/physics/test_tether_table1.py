"""Table 1 of the tether note (scenarios/table1.csv), reproduced to the tolerances of docs/tether.md.

docs/tether.md, "The tolerances the tests hold, and why":
- EA: payload release altitude within 4 km in all rows; RLV altitude within 1 km for the 400 km rows (1, 4, 7)
  and within about 6 km for the 800/1200 km rows (issue 2 allows 7 km); maximum tension within 5 % in rows
  1, 3, 4, 5, 8, 9 (rows 2, 6, 7 differ by 11–34 %); row 9's RLV perigee falls to about 15 km.
- EAED: rows 1, 2, 4, 7 within 1 km and 5 %; rows 3 and 5 within 4 km; rows 6 and 8 have no forward crossing
  near the printed release time.
- Eq. (13) with δ at the cut and the stretched L predicts the RLV perigee drop to about 1 km (issue 2: 1.5 km).
"""

from __future__ import annotations

import csv
import functools
import math
from pathlib import Path

import pytest
from spacecosim_tether import TetherParameters, TetherSimulation, simulate_case

pytestmark = pytest.mark.slow  # 36 tether runs of Table 1 (0.6 s each): 25 s of CPU

TABLE1 = Path(__file__).resolve().parents[2] / "scenarios" / "table1.csv"
ROWS = {(int(r["row"]), r["scheme"]): r for r in csv.DictReader(TABLE1.open())}

TENSION_ROWS = {"EA": {1, 3, 4, 5, 8, 9}, "EAED": {1, 2, 4, 7}}
RLV_TOLERANCE_KM = {"EA": {1: 1.0, 4: 1.0, 7: 1.0}, "EAED": {1: 1.0, 2: 1.0, 4: 1.0, 7: 1.0, 3: 4.0, 5: 4.0}}
PAYLOAD_4KM = {"EA": set(range(1, 10)), "EAED": {1, 2, 3, 4, 7}}
NO_CROSSING_NEAR_TARGET = {("EAED", 6), ("EAED", 8)}


def case_params(row: int, scheme: str, **overrides) -> TetherParameters:
    r = ROWS[(row, scheme)]
    values = dict(payload_mass_kg=float(r["payload_mass_kg"]), scheme=scheme,
                  tether_length_km=float(r["tether_length_km"]), start_eccentricity=float(r["start_eccentricity"]),
                  predeployment_true_anomaly_deg=float(r["predeployment_true_anomaly_deg"]),
                  release_orbits=float(r["release_orbits"]))
    return TetherParameters.from_mission_units(**{**values, **overrides})


@functools.cache
def case(row: int, scheme: str):
    return simulate_case(case_params(row, scheme))


ALL = sorted(ROWS, key=lambda k: (k[1], k[0]))


@pytest.mark.parametrize(("row", "scheme"), ALL, ids=[f"{s}-{r}" for r, s in ALL])
def test_table1_row(row, scheme):
    paper = ROWS[(row, scheme)]
    result = case(row, scheme)
    rel = result.release
    assert rel is not None
    target = float(paper["release_orbits"])
    # Release rule: forward-swing zero crossing (β = 0, β̇ > 0), EA nearest the target, EAED last before it.
    assert abs(rel.state[4]) < 1e-9 and rel.state[5] > 0.0
    if scheme == "EA":
        assert abs(rel.time_orbits - target) < 0.3
    else:
        assert rel.time_orbits <= target
    if (scheme, row) in NO_CROSSING_NEAR_TARGET:
        # no forward crossing near the printed release time (the last one is over 0.3 orbits before it)
        assert target - rel.time_orbits > 0.3
        return
    if row in PAYLOAD_4KM[scheme]:
        assert rel.payload_release_altitude_m / 1e3 == pytest.approx(float(paper["payload_altitude_km"]), abs=4.0)
    if paper["rlv_altitude_km"]:
        tolerance = RLV_TOLERANCE_KM[scheme].get(row, 7.0)
        assert rel.rlv_perigee_altitude_m / 1e3 == pytest.approx(float(paper["rlv_altitude_km"]), abs=tolerance)
    elif scheme == "EA":
        # row 9: missing in print; the RLV perigee falls to about 15 km (docs/tether.md, "Table 1 as data")
        assert rel.rlv_perigee_altitude_m / 1e3 == pytest.approx(15.0, abs=5.0)
    if row in TENSION_ROWS[scheme]:
        assert rel.max_tension_N == pytest.approx(float(paper["max_tension_N"]), rel=0.05)


EQ13_CASES = [(r, "EA") for r in range(1, 10)] + [(r, "EAED") for r in (1, 2, 3, 4, 5, 7)]


@pytest.mark.parametrize(("row", "scheme"), EQ13_CASES, ids=[f"{s}-{r}" for r, s in EQ13_CASES])
def test_eq13_predicts_rlv_perigee_drop(row, scheme):
    # Eq. (13) with δ = β̇/n0 at the cut and the stretched L: within about 1 km (issue 2: 1.5 km).
    rel = case(row, scheme).release
    assert rel.rlv_perigee_drop_m == pytest.approx(rel.eq13_rlv_perigee_drop_m, abs=1.5e3)


def test_eq13_with_unstretched_length_is_worse():
    # With L_max instead of the stretched L, Eq. (13) is off by up to 27 km (long tethers).
    from spacecosim_tether.eq13 import eq13_apsis_change_m
    from spacecosim_tether.mass import mass_properties

    worst = 0.0
    for row in (6, 8, 9):
        result = case(row, "EA")
        rel, p = result.release, result.params
        fraction = mass_properties(p.rlv_mass_kg, p.payload_mass_kg, p.tether_density_kg_per_m
                                   * rel.unstretched_length_m).rlv_fraction
        drop = eq13_apsis_change_m(1, fraction * p.tether_length_m, rel.delta, p.start_eccentricity)
        worst = max(worst, abs(drop - rel.rlv_perigee_drop_m))
    assert 20e3 < worst < 35e3  # measured: 27.0 km (row 8)


def test_axial_velocity_option_moves_payload_not_rlv():
    # Keeping L̇ at the cut changes the payload's apsides by tens of km for long tethers, the RLV perigee
    # by under 0.5 km. Row 6, EA (124 km stretched tether).
    base = case(6, "EA").release
    full = simulate_case(case_params(6, "EA", include_axial_velocity_at_release=True)).release
    assert full.time_s == base.time_s
    assert abs(full.rlv_perigee_altitude_m - base.rlv_perigee_altitude_m) < 0.5e3
    payload_shift = max(abs(full.payload_apogee_altitude_m - base.payload_apogee_altitude_m),
                        abs(full.payload_perigee_altitude_m - base.payload_perigee_altitude_m))
    assert payload_shift > 5e3


@pytest.mark.parametrize("step_s", [7.0, 600.0])
def test_stepper_results_do_not_depend_on_communication_step(step_s):
    # The solver's steps are its own: advancing by any grid gives the release of the one-call run bit for bit.
    p = case_params(7, "EAED")
    reference = case(7, "EAED").release
    sim = TetherSimulation(p)
    t = 0.0
    while not sim.released:
        t += step_s
        sim.advance(t)
    assert sim.release.time_s == reference.time_s
    assert sim.release.rlv_perigee_altitude_m == reference.rlv_perigee_altitude_m
    assert sim.release.max_tension_N == reference.max_tension_N
    assert sim.t_s == t and sim.rlv.altitude_m != sim.release.rlv_perigee_altitude_m
    assert math.isfinite(sim.payload.altitude_m)
