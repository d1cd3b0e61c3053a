"""The built helio FMU end to end (fmpy, in a subprocess) against the direct physics, and fmpy validate.

The reference is ``spacecosim_helio.FlybyTrajectory`` computed in this process from the same dates; the FMU
runs in a fresh interpreter (built FMUs share ``sys.modules`` with their host, docs/architecture.md).
The EVE 2010 dates are scenarios/eve2010.toml's; the epoch is set 10 days before departure so that every
phase (0 before departure ... 4 after return) occurs.
"""

import json
import tomllib

import numpy as np
import pytest
from helpers import REPO_ROOT, run_python
from spacecosim_helio import FlybyTrajectory
from spacecosim_helio.constants import AU_KM
from spacecosim_helio.dates import tt_jd_to_utc, utc_to_tt_jd

STEP_S = 21600.0
OUTPUTS = ["x_au", "y_au", "z_au", "vx_km_per_s", "vy_km_per_s", "vz_km_per_s", "solar_distance_au",
           "speed_km_per_s", "mission_day", "min_solar_distance_au", "min_solar_distance_day", "phase",
           "c3_km2_per_s2", "flyby_altitude_km"]

RUN = """
import json
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
path, params, stop, step, outputs, debug = json.loads(ARGS)
problems = validate_fmu(path)
try:
    res = simulate_fmu(path, fmi_type="CoSimulation", start_time=0.0, stop_time=stop, step_size=step,
                       output_interval=step, start_values=params, output=outputs, debug_logging=debug)
except Exception as exc:
    print(json.dumps({"problems": problems, "error": str(exc)}))
else:
    print(json.dumps({"problems": problems, "columns": {n: res[n].tolist() for n in ("time", *outputs)}}))
"""


def run_fmu(run_python, path, params, stop_s, debug=False):
    """Simulate the FMU in a fresh interpreter; the last stdout line is JSON, the rest is the FMU log."""
    args = json.dumps([str(path), params, stop_s, STEP_S, OUTPUTS, debug])
    done = run_python(f"ARGS = {args!r}\n" + RUN, timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    return {**json.loads(lines[-1]), "log": "\n".join(lines[:-1]) + done.stderr}


@pytest.fixture(scope="module")
def eve_params():
    p = tomllib.loads((REPO_ROOT / "scenarios" / "eve2010.toml").read_text())["fmus"]["trajectory"]["parameters"]
    return {**p, "epoch_utc": tt_jd_to_utc(utc_to_tt_jd(p["departure_utc"]) - 10.0)}


@pytest.fixture(scope="module")
def eve_run(built_fmu, eve_params):
    return run_fmu(run_python, built_fmu("helio"), eve_params, 400 * 86400.0)


def test_fmpy_validate_reports_nothing(eve_run):
    assert eve_run["problems"] == []


def test_fmu_matches_the_direct_physics(eve_run, eve_params):
    cols = {k: np.asarray(v) for k, v in eve_run["columns"].items()}
    traj = FlybyTrajectory.from_dates(*(utc_to_tt_jd(eve_params[k]) for k in ("departure_utc", "flyby_utc",
                                                                               "return_utc")), "venus")
    epoch = utc_to_tt_jd(eve_params["epoch_utc"])
    jd = epoch + cols["time"] / 86400.0
    ref = np.array([np.concatenate(traj.state_at(j)) for j in jd])
    pos = np.stack([cols["x_au"], cols["y_au"], cols["z_au"]], axis=-1)
    vel = np.stack([cols["vx_km_per_s"], cols["vy_km_per_s"], cols["vz_km_per_s"]], axis=-1)
    assert np.max(np.abs(pos - ref[:, :3] / AU_KM)) < 1e-9  # AU (0.15 km)
    assert np.max(np.abs(vel - ref[:, 3:])) < 1e-8  # km/s
    assert np.allclose(cols["solar_distance_au"], np.linalg.norm(ref[:, :3], axis=-1) / AU_KM, atol=1e-9)
    assert np.allclose(cols["speed_km_per_s"], np.linalg.norm(ref[:, 3:], axis=-1), atol=1e-8)
    assert np.allclose(cols["mission_day"], jd - traj.departure_tt_jd, atol=1e-6)
    assert np.allclose(cols["phase"], [int(traj.phase_at(j)) for j in jd])
    s = traj.summary()
    assert cols["c3_km2_per_s2"][-1] == pytest.approx(s.c3_km2_per_s2, rel=1e-12)
    assert cols["flyby_altitude_km"][-1] == pytest.approx(s.flyby_altitude_km, rel=1e-9)


def test_phases_and_running_minimum(eve_run, eve_params):
    cols = {k: np.asarray(v) for k, v in eve_run["columns"].items()}
    assert set(cols["phase"].astype(int)) == {0, 1, 2, 3, 4}
    assert np.all(np.diff(cols["phase"]) >= 0)
    # the running minimum is exact (the Venus flyby falls between communication points) and never rises
    traj_min = min(cols["solar_distance_au"])
    final = cols["min_solar_distance_au"][-1]
    assert final <= traj_min
    assert final == pytest.approx(0.7196, abs=1e-4)
    assert cols["min_solar_distance_day"][-1] == pytest.approx(122.84, abs=0.01)
    assert np.all(np.diff(cols["min_solar_distance_au"]) <= 0)


def test_bad_parameter_is_a_clear_error(built_fmu, eve_params):
    out = run_fmu(run_python, built_fmu("helio"), {**eve_params, "flyby_utc": "2010-13-45"}, 86400.0, True)
    assert "ExitInitializationMode" in out["error"]
    assert "parameter flyby_utc = '2010-13-45': not an ISO 8601 date" in out["log"]
    out = run_fmu(run_python, built_fmu("helio"), {**eve_params, "flyby_planet": "jupiter"}, 86400.0, True)
    assert "error" in out and "parameter flyby_planet = 'jupiter': must be one of venus, mars" in out["log"]
    # the model refuses its argument return_tt_jd; the FMU names the parameter that fed it, with its value
    out = run_fmu(run_python, built_fmu("helio"), {**eve_params, "return_utc": "2010-11-01T00:00:00Z"}, 86400.0,
                  True)
    assert "error" in out and "parameter return_utc = '2010-11-01T00:00:00Z': must be after the flyby" in out["log"]
