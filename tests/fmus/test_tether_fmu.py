"""The tether FMU end to end: built, validated, run with fmpy in a subprocess, against the direct physics.

Built pythonfmu FMUs share the host interpreter's modules, so every run of the FMU is in a fresh subprocess
(tests/conftest.py: run_python); the direct physics runs in the pytest process.
"""

from __future__ import annotations

import json

import fmpy
import pytest
from spacecosim_tether import TetherParameters, simulate_case

# Table 1 row 4, EA (2000 kg to 400 km): L_max = 15.8 km, e = 0.0102, Ψ0 = 238.1°, release at 2.5 orbits.
ROW4_EA = dict(payload_mass_kg=2000.0, tether_length_km=15.8, start_eccentricity=0.0102,
               predeployment_true_anomaly_deg=238.1, release_orbits=2.5)
RELEASE_OUTPUTS = ["release_time_orbits", "tether_length_at_release_km", "delta_at_release",
                   "rlv_perigee_altitude_km", "payload_release_altitude_km", "payload_perigee_altitude_km",
                   "payload_apogee_altitude_km", "max_tension_N"]
OUTPUTS = ["released", "entry_complete", "rlv_altitude_km", "payload_altitude_km", "rlv_speed_m_per_s",
           "solar_distance_au", "tension_N", "L_m", *RELEASE_OUTPUTS]

RUN = """
import json, sys
import fmpy
fmu, start, stop, steps, outputs = json.loads(sys.argv[1]) if len(sys.argv) > 1 else json.loads({args!r})
result = {{}}
for step in steps:
    res = fmpy.simulate_fmu(fmu, start_values=start, stop_time=stop, step_size=step, output_interval=step,
                            output=outputs)
    last = res[-1]
    result[str(step)] = {{"final": {{n: (bool(last[n]) if n in ("released", "entry_complete") else float(last[n]))
                                   for n in outputs}},
                         "released_at": float(res["time"][res["released"].argmax()]), "n": int(res.size)}}
print(json.dumps(result))
"""


def run_fmu(run_python, path, start, stop_s, steps, outputs=OUTPUTS):
    args = json.dumps([str(path), start, stop_s, steps, outputs])
    done = run_python(RUN.format(args=args), timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def direct(**values):
    return simulate_case(TetherParameters.from_mission_units(**values)).release


def test_fmu_validates(built_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_fmu("tether"))) == []


def test_model_description_units_and_defaults(built_fmu):
    md = fmpy.read_model_description(str(built_fmu("tether")))
    variables = {v.name: v for v in md.modelVariables}
    assert variables["tension_N"].unit == "N" and variables["rlv_altitude_km"].unit == "km"
    for name in ("scheme", "epoch_utc"):
        assert variables[name].type == "String"
    assert variables["scheme"].start == "EA"  # defaults: the note's data and Table 1 row 8, EA
    assert float(variables["tether_length_km"].start) == 62.2
    assert float(variables["payload_mass_kg"].start) == 4000.0
    for v in md.modelVariables:
        if v.causality == "output":
            assert v.initial == "exact"
        if v.type == "Real":
            assert v.description.rstrip().endswith("]"), v.name


def test_fmu_release_matches_direct_physics_and_step_size(built_fmu, run_python):
    # Row 4 EA run to 2.7 orbits with 1 s, 10 s and 50 s communication steps: the release (located inside a
    # step on the dense output) is the same for all and equals the direct physics call.
    p = TetherParameters.from_mission_units(**ROW4_EA)
    stop = 2.7 * p.orbit_period_s
    runs = run_fmu(run_python, built_fmu("tether"), ROW4_EA, stop, [1.0, 10.0, 50.0])
    reference = direct(**ROW4_EA)
    expected = {
        "release_time_orbits": reference.time_orbits,
        "tether_length_at_release_km": reference.tether_length_at_release_m / 1e3,
        "delta_at_release": reference.delta,
        "rlv_perigee_altitude_km": reference.rlv_perigee_altitude_m / 1e3,
        "payload_release_altitude_km": reference.payload_release_altitude_m / 1e3,
        "payload_perigee_altitude_km": reference.payload_perigee_altitude_m / 1e3,
        "payload_apogee_altitude_km": reference.payload_apogee_altitude_m / 1e3,
        "max_tension_N": reference.max_tension_N,
    }
    for step, run in runs.items():
        final = run["final"]
        assert final["released"] and final["tension_N"] == 0.0
        for name, value in expected.items():
            assert final[name] == pytest.approx(value, rel=1e-12, abs=1e-12), (step, name)
        # the release shows in the first communication point at or after the cut
        released_at = run["released_at"]
        assert released_at - float(step) < reference.time_s <= released_at
        assert 0.97 < final["solar_distance_au"] < 1.02
    # after the cut both bodies fly on: RLV (entry flight, still high here) and payload at different heights
    finals = [run["final"] for run in runs.values()]
    for name in ("rlv_altitude_km", "payload_altitude_km", "rlv_speed_m_per_s"):
        assert max(f[name] for f in finals) - min(f[name] for f in finals) < 1e-6
    assert finals[0]["payload_altitude_km"] - finals[0]["rlv_altitude_km"] > 5.0


def test_fmu_rlv_entry_after_cut(built_fmu, run_python):
    # Row 9 EA: the RLV perigee falls to ~15 km (docs/tether.md, "Table 1 reproduced"), so the RLV enters the
    # atmosphere and the entry flight (spacecosim_tether.entry.EntryFlight, wired into the façade) ends; the
    # payload stays in orbit.
    row9 = dict(payload_mass_kg=4000.0, tether_length_km=106.0, start_eccentricity=0.0606,
                predeployment_true_anomaly_deg=38.9, release_orbits=2.5)
    p = TetherParameters.from_mission_units(**row9)
    runs = run_fmu(run_python, built_fmu("tether"), row9, 3.2 * p.orbit_period_s, [20.0])
    final = runs["20.0"]["final"]
    assert final["released"] and final["entry_complete"]
    assert final["rlv_altitude_km"] < 100.0 and final["payload_altitude_km"] > 1000.0
    assert final["rlv_perigee_altitude_km"] == pytest.approx(direct(**row9).rlv_perigee_altitude_m / 1e3, rel=1e-12)


def test_fmu_bad_parameter_is_an_error_naming_it(built_fmu, run_python):
    code = f"""
import fmpy
try:
    fmpy.simulate_fmu({str(built_fmu("tether"))!r}, stop_time=10.0, start_values={{"payload_mass_kg": -1.0}},
                      debug_logging=True)
except Exception as exc:
    print("FAILED", type(exc).__name__)
"""
    done = run_python(code, timeout_s=120, warm=True)
    assert "FAILED" in done.stdout
    assert "parameter payload_mass_kg = -1.0: must be a finite number > 0" in done.stdout + done.stderr


@pytest.mark.parametrize("name, value, expected", [
    # EntryVehicle refuses its ballistic_coefficient_kg_per_m2: named as the FMU declares the parameter
    ("rlv_ballistic_coefficient_kg_per_m2", "-1.0",
     "parameter rlv_ballistic_coefficient_kg_per_m2 = -1.0: must be > 0"),
    ("rlv_bank_angle_deg", "float('inf')", "parameter rlv_bank_angle_deg = inf: must be finite"),
    ("entry_end_altitude_km", "float('nan')", "parameter entry_end_altitude_km = nan: must be a finite value >= 0"),
])
def test_fmu_checks_the_entry_parameters_at_initialization(built_fmu, run_python, name, value, expected):
    """Bad entry parameters fail at once, named as the FMU names them, not at the cut hours later."""
    code = f"""
import fmpy
try:
    fmpy.simulate_fmu({str(built_fmu("tether"))!r}, stop_time=10.0, start_values={{{name!r}: {value}}},
                      debug_logging=True)
except Exception as exc:
    print("FAILED", type(exc).__name__)
"""
    done = run_python(code, timeout_s=120, warm=True)
    assert "FAILED" in done.stdout
    assert expected in done.stdout + done.stderr
