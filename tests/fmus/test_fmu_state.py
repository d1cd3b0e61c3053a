"""Complete FMU state of the four built FMUs, through fmpy's FMI 2.0 calls (each run in a fresh subprocess).

Per FMU, one reference run steps from t = 0 and takes the FMU state at a few steps (fmi2GetFMUstate, then
fmi2SerializeFMUstate). From each state the same instance is set back (fmi2SetFMUstate) and redoes the next N
steps; a fresh instance in another process, initialised with the default parameters, deserializes the state,
sets it and does the same N steps. Both must reproduce the reference run's every variable bit for bit. The
windows are chosen to contain the events whose trackers the state must carry: the tether's cut and the end of
the RLV's entry (Table 1 row 9, EA: the RLV perigee falls to ~15 km), an SPE onset, the TPS's falling count of
surviving materials, the helio FMU's flyby phase and its running minimum of the solar distance.
"""

from __future__ import annotations

import json
import math

import pytest
from helpers import run_python

# The parts of the FMU scripts that do not depend on the FMI version (test_fmi3_builds.py reuses them)
DESCRIPTION = """\
case = json.loads(sys.argv[1])
md = read_model_description(case["fmu"])
by_type = {}
for v in md.modelVariables:
    by_type.setdefault(v.type, []).append(v)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzipped = extract(case["fmu"])
"""

INPUTS = """\
def inputs(t):
    return eval(case["inputs"], {"math": math, "t": t}) if case["inputs"] else {}
"""

STEP = """\
def step(fmu, k):
    t = k * case["step"]
    for key, value in inputs(t).items():
        fmu.setReal([vr[key]], [value])
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=case["step"])
    return values(fmu)
"""

COMMON = """
import json, math, os, sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

""" + DESCRIPTION + """

def instance(name, parameters):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for key, value in parameters.items():
        setter = {float: fmu.setReal, str: fmu.setString, bool: fmu.setBoolean, int: fmu.setInteger}[type(value)]
        setter([vr[key]], [value])
    fmu.exitInitializationMode()
    return fmu


""" + INPUTS + """

def values(fmu):
    row = {}
    for kind, get in (("Real", fmu.getReal), ("Integer", fmu.getInteger), ("Boolean", fmu.getBoolean),
                      ("String", fmu.getString)):
        names = [v.name for v in by_type.get(kind, [])]
        got = get([vr[n] for n in names]) if names else []
        row.update({n: (x.decode() if isinstance(x, bytes) else x) for n, x in zip(names, got)})
    return row


""" + STEP

REFERENCE = COMMON + """
fmu = instance("reference", case["parameters"])
n, snaps = case["n"], case["snapshots"]
rows, states = [], {}
for k in range(max(snaps) + n):
    if k in snaps:
        state = fmu.getFMUstate()
        states[k] = state
        Path(case["dir"], f"state_{k}.bin").write_bytes(fmu.serializeFMUstate(state))
    rows.append(step(fmu, k))
redone = {}
for k, state in states.items():  # set back, redo the same steps, twice (a state can be set again)
    redone[k] = []
    for _ in range(2):
        fmu.setFMUstate(state)
        redone[k].append([step(fmu, j) for j in range(k, k + n)])
    fmu.freeFMUstate(state)
fmu.terminate()
fmu.freeInstance()
print(json.dumps({"rows": rows, "redone": redone}), flush=True)
os._exit(0)  # pythonfmu's C++ statics can abort the process at exit (docs/orchestrator.md)
"""

FRESH = COMMON + """
continued = {}
for k in case["snapshots"]:
    fmu = instance(f"fresh{k}", {})  # the defaults: the parameters must come from the state
    state = fmu.deSerializeFMUstate(Path(case["dir"], f"state_{k}.bin").read_bytes())
    fmu.setFMUstate(state)
    fmu.freeFMUstate(state)
    continued[k] = [step(fmu, j) for j in range(k, k + case["n"])]
    fmu.terminate()
    fmu.freeInstance()
print(json.dumps({"continued": continued}), flush=True)
os._exit(0)
"""

ROW9_EA = {"payload_mass_kg": 4000.0, "tether_length_km": 106.0, "start_eccentricity": 0.0606,
           "predeployment_true_anomaly_deg": 38.9, "release_orbits": 2.5}
EVE_2010 = {"departure_utc": "2010-08-01T21:18:00Z", "flyby_utc": "2010-12-02T17:23:00Z",
            "return_utc": "2011-08-19T18:48:00Z", "flyby_planet": "venus", "epoch_utc": "2010-08-01T21:18:00Z"}

CASES = {
    # 60 s steps: the release rule has decided at step 246 (the cut inside step 247), the entry ends in step 296
    "tether": dict(parameters=ROW9_EA, inputs="", step=60.0, snapshots=[240, 246, 260], n=40),
    # hourly, SPE onset on day 1 (step 24), a solar distance that keeps changing
    "radiation": dict(parameters={"spe_onset_day": 1.0}, step=3600.0, snapshots=[10, 30], n=40,
                      inputs="{'solar_distance_au': 1.0 - 0.25 * math.sin(t / 86400.0)}"),
    # a synthetic entry: 130 -> 30 km and 7.6 -> 1.6 km/s over 600 s
    "tps": dict(parameters={"acreage_heating_fraction": 0.3}, step=2.0, snapshots=[100, 180], n=100,
                inputs="{'altitude_km': 130.0 - 100.0 * t / 600.0, "
                       "'speed_m_per_s': 7600.0 - 6000.0 * (t / 600.0) ** 2}"),
    # daily, around the Venus flyby of mission day 122.8
    "helio": dict(parameters=EVE_2010, inputs="", step=86400.0, snapshots=[100, 120], n=40),
}
EVENTS = {  # (variable, what the window must see it do) for each snapshot
    "tether": {240: ("released", "turns true"), 246: ("released", "turns true"), 260: ("entry_complete", "turns true")},
    "radiation": {10: ("spe_dose_rem", "rises"), 30: ("dose_30day_max_rem", "rises")},
    "tps": {100: ("feasible_material_count", "falls"), 180: ("zone_peak_wall_temperature_K", "rises")},
    "helio": {100: ("min_solar_distance_au", "falls"), 120: ("phase", "changes")},
}


def _same(a, b) -> bool:
    """Equal bit for bit (JSON keeps a float's shortest repr); NaN equals NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and a == b


def _differences(expected: list[dict], got: list[dict]) -> list[str]:
    if len(expected) != len(got):
        return [f"{len(got)} steps instead of {len(expected)}"]
    return [f"step {i}: {name} {row[name]!r} != {other[name]!r}"
            for i, (row, other) in enumerate(zip(expected, got, strict=True))
            for name in row if not _same(row[name], other[name])]


@pytest.mark.parametrize("name", sorted(CASES))
def test_state_set_back_and_deserialized_in_a_fresh_process_continue_bit_for_bit(name, built_fmu, tmp_path):
    case = {**CASES[name], "fmu": str(built_fmu(name)), "dir": str(tmp_path)}
    argv = f"import sys; sys.argv = ['state', {json.dumps(case)!r}]\n"
    done = run_python(argv + REFERENCE, timeout_s=600, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    reference = json.loads(done.stdout.strip().splitlines()[-1])
    rows, n = reference["rows"], case["n"]
    done = run_python(argv + FRESH, timeout_s=600, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    continued = json.loads(done.stdout.strip().splitlines()[-1])["continued"]
    for k in case["snapshots"]:
        window = rows[k:k + n]
        variable, change = EVENTS[name][k]
        before, seen = rows[k - 1][variable], [row[variable] for row in window]
        assert {"turns true": not before and seen[-1], "rises": seen[-1] > before, "falls": seen[-1] < before,
                "changes": len(set(seen)) > 1}[change], f"the window from step {k} misses: {variable} {change}"
        for attempt in reference["redone"][str(k)]:
            assert not _differences(window, attempt), (k, _differences(window, attempt)[:5])
        assert not _differences(window, continued[str(k)]), (k, _differences(window, continued[str(k)])[:5])
