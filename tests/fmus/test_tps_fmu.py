"""The built TPS FMU end to end: fmpy drives it over a synthetic trajectory (in a subprocess); the outputs equal
the plain-Python physics, and fmpy's validator finds nothing."""

from __future__ import annotations

import json
import math

import pytest
from helpers import run_python
from spacecosim_tps import TpsZone, kelvin_to_fahrenheit, radiative_equilibrium_temperature

DT, STEPS = 2.0, 300


def trajectory(t: float) -> tuple[float, float]:
    """Synthetic entry: altitude 130 → 30 km and speed 7.6 → 1.6 km/s over 600 s (altitude km, speed m/s)."""
    return 130.0 - 100.0 * t / 600.0, 7600.0 - 6000.0 * (t / 600.0) ** 2


DRIVER = """
import json
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

path = {path!r}
problems = validate_fmu(path)
md = read_model_description(path)
vr = {{v.name: v.valueReference for v in md.modelVariables}}
unzipdir = extract(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="tps")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setReal([vr["acreage_heating_fraction"], vr["tps_area_ft2"]], [0.3, 500.0])
fmu.exitInitializationMode()
reals = ["heat_flux_W_per_m2", "wall_temperature_K", "wall_temperature_F", "peak_wall_temperature_K",
         "peak_wall_temperature_F", "zone_peak_wall_temperature_F", "heat_load_J_per_m2",
         "cheapest_cost_per_ft2_flight", "cheapest_cost_per_flight"]
rows = []
dt, steps = {dt!r}, {steps!r}
for k in range(steps):
    t = k * dt
    altitude_km = 130.0 - 100.0 * t / 600.0
    speed = 7600.0 - 6000.0 * (t / 600.0) ** 2
    fmu.setReal([vr["altitude_km"], vr["speed_m_per_s"]], [altitude_km, speed])
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
    row = dict(zip(reals, fmu.getReal([vr[n] for n in reals])))
    row["count"] = fmu.getInteger([vr["feasible_material_count"]])[0]
    row["in_atmosphere"] = fmu.getBoolean([vr["in_atmosphere"]])[0]
    row["cheapest"], row["surviving"] = (s.decode() if isinstance(s, bytes) else s
                                         for s in fmu.getString([vr["cheapest_material"],
                                                                 vr["surviving_materials"]]))
    rows.append(row)
fmu.terminate()
fmu.freeInstance()
print(json.dumps({{"problems": problems, "rows": rows}}))
"""


@pytest.fixture(scope="module")
def driven(built_fmu):
    path = built_fmu("tps")
    done = run_python(DRIVER.format(path=str(path), dt=DT, steps=STEPS), timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_fmpy_validate_reports_nothing(driven):
    assert driven["problems"] == []


def test_outputs_equal_direct_physics(driven):
    """The façade copies spacecosim_tps.TpsZone: every output equals the zone advanced on the same samples."""
    zone = TpsZone(nose_radius_m=0.6, emissivity=0.85, heating_fraction=0.3, area_ft2=500.0)
    for k, row in enumerate(driven["rows"]):
        t = k * DT
        altitude_km, speed = trajectory(t)
        zone.advance(t, altitude_km * 1e3, speed)
        assert row["heat_flux_W_per_m2"] == zone.heat_flux_W_per_m2
        assert row["wall_temperature_K"] == zone.wall_temperature_K
        assert row["wall_temperature_F"] == kelvin_to_fahrenheit(zone.wall_temperature_K)
        assert row["peak_wall_temperature_K"] == zone.peak_wall_temperature_K
        assert row["zone_peak_wall_temperature_F"] == kelvin_to_fahrenheit(zone.zone_peak_wall_temperature_K)
        assert row["heat_load_J_per_m2"] == zone.heat_load_J_per_m2
        assert row["count"] == len(zone.feasible)
        assert row["surviving"] == ", ".join(c.material for c in zone.feasible)
        assert row["cheapest"] == (zone.cheapest.material if zone.cheapest else "")
        assert row["cheapest_cost_per_ft2_flight"] == (zone.cheapest.total_per_ft2_flight if zone.cheapest else 0.0)
        assert row["cheapest_cost_per_flight"] == zone.cheapest_cost_per_flight_USD
        assert row["in_atmosphere"] == (altitude_km < 120.0)


def test_the_trajectory_heats_and_eliminates_materials(driven):
    rows = driven["rows"]
    last = rows[-1]
    peak_q = max(r["heat_flux_W_per_m2"] for r in rows)
    assert 1e5 < peak_q < 1e7  # tens to hundreds of W/cm²
    assert last["peak_wall_temperature_K"] == pytest.approx(
        radiative_equilibrium_temperature(peak_q, 0.85), rel=1e-12)
    assert 0 < last["count"] < 13 and last["cheapest"] in last["surviving"]
    assert math.isfinite(last["heat_load_J_per_m2"]) and last["heat_load_J_per_m2"] > 0.0


@pytest.mark.parametrize("name, value, expected", [
    # CostParameters refuses its interest_rate_per_year, TpsZone its interface_altitude_m: named as the FMU
    # declares the parameters, with the values the FMU was given
    ("interest_rate_percent_per_year", "-5.0", "parameter interest_rate_percent_per_year = -5.0: must be >= 0"),
    ("interface_altitude_km", "float('nan')", "parameter interface_altitude_km = nan: is out of range"),
    ("flights", "0", "parameter flights = 0: must be a whole number >= 1"),
])
def test_bad_parameter_is_an_error_naming_it(built_fmu, name, value, expected):
    code = f"""
import fmpy
try:
    fmpy.simulate_fmu({str(built_fmu("tps"))!r}, stop_time=4.0, step_size=2.0, start_values={{{name!r}: {value}}},
                      debug_logging=True)
except Exception as exc:
    print("FAILED", type(exc).__name__)
"""
    done = run_python(code, timeout_s=120, warm=True)
    assert "FAILED" in done.stdout
    assert expected in done.stdout + done.stderr
