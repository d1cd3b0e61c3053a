"""The built radiation FMU end to end: fmpy validation, a synthetic trajectory with an SPE against the direct
physics (``spacecosim_radiation.mission_dose_profile``), and a non-physical parameter reported in the FMU log.

The FMU runs in a subprocess (``run_python``): built FMUs share the host's ``sys.modules`` (docs/architecture.md).
The synthetic r(t) is the EVE stand-in of docs/radiation.md, "The SPE study (definition; the co-simulation
wiring is the orchestrator's)" (1 AU → 0.72 AU at day 115 → 1 AU).
"""

import json

import numpy as np
import pytest
from helpers import run_python
from spacecosim_radiation import DEFAULT_PARAMETERS, mission_dose_profile

EPOCH = "2010-07-01T00:00:00Z"
STEP_S = 3 * 3600.0
DAYS = 150
ONSET_DAY = 114.6

DRIVER = r"""
import json, shutil, sys
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

path, epoch, step, days, onset = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
problems = validate_fmu(path)
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
units = {v.name: v.unit for v in md.modelVariables}
outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
flags = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Boolean"]
where = extract(path)

def r_of_day(d):
    return 1 - 0.28 * 0.5 * (1 - np.cos(np.pi * d / 115)) if d <= 115 else \
        0.72 + 0.28 * 0.5 * (1 - np.cos(np.pi * (d - 115) / 250))

def instance(name, settings, logging=False):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate(loggingOn=logging)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setString([vr["epoch_utc"]], [epoch])
    for key, value in settings.items():
        fmu.setReal([vr[key]], [value])
    return fmu

fmu = instance("rad", {"spe_onset_day": onset, "solar_distance_au": 1.0})
fmu.exitInitializationMode()
rows, n = [], int(round(days * 86400 / step))
rows.append(fmu.getReal([vr[k] for k in outputs]) + [float(b) for b in fmu.getBoolean([vr[k] for k in flags])])
for k in range(n):
    fmu.setReal([vr["solar_distance_au"]], [float(r_of_day(k * step / 86400))])
    fmu.doStep(k * step, step)
    rows.append(fmu.getReal([vr[k] for k in outputs]) + [float(b) for b in fmu.getBoolean([vr[k] for k in flags])])
fmu.terminate(); fmu.freeInstance()

bad_errors = []
for name, settings in (("bad", {"shield_areal_density_g_per_cm2": -5.0}),
                       ("bad_cycle", {"solar_cycle24_min_year": 2000.0})):
    bad = instance(name, settings, logging=True)
    try:
        bad.exitInitializationMode()
        bad_errors.append(None)
    except Exception as exc:
        bad_errors.append(type(exc).__name__)
shutil.rmtree(where, ignore_errors=True)
print(json.dumps({"problems": [str(p) for p in problems], "names": outputs + flags, "rows": rows,
                  "units": units, "bad_errors": bad_errors}))
"""


@pytest.fixture(scope="module")
def fmu_run(built_fmu):
    path = built_fmu("radiation")
    done = run_python(f"import sys; sys.argv = ['driver', {str(path)!r}, {EPOCH!r}, '{STEP_S}', '{DAYS}', "
                      f"'{ONSET_DAY}']\n" + DRIVER, timeout_s=120, warm=True)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result["log"] = "\n".join(done.stdout.strip().splitlines()[:-1]) + done.stderr  # all but the JSON line
    return result


def test_fmpy_validate_finds_no_problem(fmu_run):
    assert fmu_run["problems"] == []


def test_units_written_from_descriptions(fmu_run):
    units = fmu_run["units"]
    assert units["cumulative_dose_rem"] == "rem" and units["total_rate_rem_per_day"] == "rem/d"
    assert units["solar_distance_au"] == "AU" and units["spe_scale_factor"] == "1"


def test_fmu_matches_direct_physics(fmu_run):
    names = fmu_run["names"]
    rows = np.array(fmu_run["rows"])
    col = {name: rows[:, i] for i, name in enumerate(names)}
    times = np.arange(rows.shape[0]) * STEP_S
    r = np.array([float(x) for x in
                  [1 - 0.28 * 0.5 * (1 - np.cos(np.pi * d / 115)) if d <= 115 else
                   0.72 + 0.28 * 0.5 * (1 - np.cos(np.pi * (d - 115) / 250)) for d in times / 86400]])
    direct = mission_dose_profile(times, r, DEFAULT_PARAMETERS, ONSET_DAY, epoch_utc=EPOCH)
    for name in ("cumulative_dose_rem", "gcr_dose_rem", "spe_dose_rem", "dose_30day_rem", "dose_365day_rem"):
        assert np.allclose(col[name], getattr(direct, name), rtol=1e-10, atol=1e-12), name
    for name in ("gcr_rate_rem_per_day", "spe_rate_rem_per_day", "spe_scale_factor"):
        assert np.allclose(col[name][1:], getattr(direct, name)[1:], rtol=1e-10, atol=1e-14), name
    assert np.allclose(col["total_rate_rem_per_day"], col["gcr_rate_rem_per_day"] + col["spe_rate_rem_per_day"])
    assert np.allclose(col["solar_activity_index"], direct.solar_activity_index, rtol=1e-12)
    assert np.allclose(col["mission_day"], times / 86400.0)
    # margins and flags
    assert np.allclose(col["mission_limit_margin_rem"], 50.0 - col["cumulative_dose_rem"])
    assert np.allclose(col["bfo_30day_margin_rem"], 25.0 - np.maximum.accumulate(col["dose_30day_rem"]))
    assert np.array_equal(col["mission_limit_exceeded"] > 0.5, col["mission_limit_margin_rem"] < 0)
    # the SPE: about D_ref·(1/0.72)² ≈ 19.3 rem delivered near day 115, the 30-day limit not exceeded
    assert col["spe_dose_rem"][-1] == pytest.approx(10.0 / 0.72**2, rel=3e-3)
    assert col["bfo_30day_limit_exceeded"][-1] == 0.0 and col["dose_30day_max_rem"][-1] < 25.0


def test_non_physical_parameter_is_an_fmi_error_naming_it(fmu_run):
    assert None not in fmu_run["bad_errors"]
    assert "parameter shield_areal_density_g_per_cm2 = -5.0: must be >= 0" in fmu_run["log"]
    # the model refuses its solar_cycle.extrema_year[2]: the FMU names the parameter that fed it
    assert "parameter solar_cycle24_min_year = 2000.0: must be later than the previous extremum" in fmu_run["log"]
