"""Ecos (``ecospy``, a C++ co-simulation engine with Python bindings) hosts the FMUs in the Python process
that drives it, so every FMU of a system shares that one interpreter, as in fmpy and libcosim.

Checked, in one process of its own (forked from tests/warm_cli.py's warm interpreter; docs/other-tools.md, "Ecos
(ecospy)"):

- two instances of the TPS FMU with different nose radii in one system, run twice and then as the FMI 3.0
  build: each instance's heat load equals ``spacecosim_tps.TpsZone`` advanced on the same samples in the pytest
  process (an independent computation: the plain physics, no FMI), in every run;
- helio → radiation built through Ecos' structure API from ``scenarios/eve2010.toml`` (its parameter values as
  one parameter set): after 10 days, the outputs equal ``spacecosim run --set simulation.algorithm=jacobi``
  (Ecos' fixed-step algorithm steps every model from t_k with the inputs of t_k, spacecosim's ``jacobi``).

ecospy 0.7.2's library needs ``libtbb.so.12`` (the ``tbb`` wheel, loaded here from this Python's lib folder
before ecospy: the library's own search path does not include it).
"""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest
from helpers import REPO_ROOT, run_cli, run_python
from spacecosim_tps import TpsZone

if importlib.util.find_spec("ecospy") is None:  # found, not imported: its library loads only with libtbb loaded
    pytest.skip("ecospy (pip install ecospy tbb) is not installed", allow_module_level=True)

PRELOAD = f"""
import ctypes, os
tbb = os.path.join({sys.prefix!r}, "lib", "libtbb.so.12")
if os.path.exists(tbb):
    ctypes.CDLL(tbb, mode=ctypes.RTLD_GLOBAL)  # ecospy's libecosc.so links libtbb.so.12
from ecospy import EcosSimulation, EcosSimulationStructure
"""

TPS_PAIR = PRELOAD + """
import json, sys
found = []
for path in sys.argv[1:]:
    with EcosSimulationStructure() as structure:
        structure.add_model("a", path)
        structure.add_model("b", path)
        structure.add_parameter_set("start", {"a::altitude_km": 60.0, "a::speed_m_per_s": 6000.0,
                                              "b::altitude_km": 60.0, "b::speed_m_per_s": 6000.0,
                                              "b::nose_radius_m": 1.5})
        with EcosSimulation(structure=structure, step_size=1.0) as sim:
            assert sim.init(parameter_set="start")
            sim.step(100)
            found.append([sim.get_time(), sim.get_real("a::heat_load_J_per_m2"),
                          sim.get_real("b::heat_load_J_per_m2"), sim.get_bool("a::in_atmosphere")])
            sim.terminate()
print(json.dumps(found))
"""


def ecos(code: str, *args: str) -> list:
    done = run_python(f"import sys\nsys.argv = ['ecos', *{list(args)!r}]\n" + code, timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def test_two_tps_instances_in_one_ecos_system_run_twice_and_as_fmi3_as_the_plain_physics(built_fmu):
    from orchestrator.build import ensure_built

    fmi2, fmi3 = built_fmu("tps"), ensure_built("tps", fmi=3)
    runs = ecos(TPS_PAIR, str(fmi2), str(fmi2), str(fmi3))
    expected = []
    for nose_radius_m in (0.6, 1.5):  # the façade's zone: its defaults, the nose radius of each instance
        zone = TpsZone(nose_radius_m=nose_radius_m, heating_fraction=0.3, area_ft2=1000.0)
        for k in range(100):
            zone.advance(k * 1.0, 60e3, 6000.0)  # do_step(t_k, 1 s) takes the inputs held over the step
        expected.append(zone.heat_load_J_per_m2)
    assert expected[0] != expected[1]
    for time_s, a, b, in_atmosphere in runs:
        assert (time_s, [a, b], in_atmosphere) == (100.0, expected, True)


EVE = PRELOAD + """
import json, sys
helio, radiation, parameters = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
with EcosSimulationStructure() as structure:
    structure.add_model("trajectory", helio)
    structure.add_model("radiation", radiation)
    structure.make_real_connection("trajectory::solar_distance_au", "radiation::solar_distance_au")
    structure.add_parameter_set("scenario", parameters)
    with EcosSimulation(structure=structure, step_size=21600.0) as sim:
        assert sim.init(parameter_set="scenario")
        sim.step(40)
        print(json.dumps([sim.get_time(), sim.get_real("radiation::cumulative_dose_rem"),
                          sim.get_real("trajectory::solar_distance_au"), sim.get_real("radiation::gcr_dose_rem")]))
        sim.terminate()
"""


def test_helio_radiation_in_ecos_agrees_with_spacecosim_jacobi_bit_for_bit(tmp_path, built_fmu):
    from orchestrator.scenario import load_scenario

    path = REPO_ROOT / "scenarios" / "eve2010.toml"
    scenario = load_scenario(path, {"simulation.stop": 864_000.0, "simulation.algorithm": "jacobi"})
    parameters = {f"{fmu}::{name}": value for fmu, instance in scenario.fmus.items()
                  for name, value in instance.parameters.items()}
    time_s, dose, distance, gcr = ecos(EVE, str(built_fmu("helio")), str(built_fmu("radiation")),
                                       json.dumps(parameters))[:4]
    summary = tmp_path / "summary.json"
    done = run_cli("run", path, "--set", "simulation.stop=864000.0", "--set", "simulation.algorithm=jacobi",
                   "--no-record", "-q", "--summary-json", summary)
    assert done.returncode == 0, done.stderr
    ours = json.loads(summary.read_text())["outputs"]
    assert time_s == 864_000.0
    assert [dose, distance, gcr] == [ours["radiation.cumulative_dose_rem"], ours["trajectory.solar_distance_au"],
                                     ours["radiation.gcr_dose_rem"]]
