"""FMI 3.0 builds of the built-in FMUs (``spacecosim build --fmi 3``): spacecosim_fmukit.fmi3 hosts each FMI 2.0
façade in a pythonfmu3 slave, so both builds come from one declaration and compute with the same code.

Checked: the adapter without a build (its variables are the FMI 2.0 façade's, in order, of the FMI 3.0 types
FMI 2.0's map to; values read and written through; lifecycle, log and end of run passed on); each FMI 3.0 build
validates (``fmpy validate``) and declares the same variables, causalities, variabilities, units, SI base units
and descriptions as its FMI 2.0 twin; the shipped scenarios run with the FMI 3.0 builds give the pinned outputs
of tests/fixtures/pinned/summaries.json bit for bit (subprocesses: built physics FMUs never load in pytest).
"""

from __future__ import annotations

import json
import math

import pytest
import test_fmu_state as fmi2_state
from helpers import REPO_ROOT, run_cli, run_python
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3Variability
from spacecosim_fmukit.fmi3 import Fmi3Facade

from orchestrator.build import builtin_fmu_path, builtin_reference, builtin_sources, ensure_built
from orchestrator.modeldescription import read_fmu_model

PINNED = json.loads((REPO_ROOT / "tests" / "fixtures" / "pinned" / "summaries.json").read_text())
BUILTIN = ("tether", "radiation", "tps", "helio")


class _Facade(Fmi2Slave):
    """A small FMI 2.0 façade: x' = u integrated by the step, an Integer, a Boolean and a String."""

    description = "test façade"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain, self.u, self.x, self.steps, self.flag, self.label = 2.0, 0.0, 1.0, 0, False, "start"
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                    description="Gain [1/s]"))
        self.register_variable(Real("u", causality=Fmi2Causality.input, description="Input [1]"))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
        self.register_variable(String("label", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                      initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.label = f"gain {self.gain}"

    def do_step(self, current_time, step_size):
        self.x += step_size * self.gain * self.u
        self.steps += 1
        self.flag = self.x < 0
        self.log(f"step {self.steps}", Fmi2Status.warning)
        return self.steps < 3  # the model ends after three steps


class _Fmi3(Fmi3Facade, Fmi3Slave):
    facade = _Facade


def test_the_fmi3_slave_declares_the_fmi2_facade_s_variables_in_order():
    slave = _Fmi3(instance_name="t")
    variables = list(slave.vars.values())
    assert [v.name for v in variables] == ["gain", "u", "x", "steps", "flag", "label", "time"]
    assert [v.value_reference for v in variables] == list(range(7))  # the FMI 2.0 value references, time last
    assert [type(v).__name__ for v in variables] == ["Float64", "Float64", "Float64", "Int32", "Boolean", "String",
                                                     "Float64"]
    assert variables[0].causality is Fmi3Causality.parameter and variables[0].variability is Fmi3Variability.tunable
    assert variables[0].description == "Gain [1/s]"
    assert variables[2].initial is Fmi3Initial.exact and variables[3].variability is Fmi3Variability.discrete
    assert variables[6].causality is Fmi3Causality.independent
    assert slave.description == "test façade"


def test_values_lifecycle_log_and_end_pass_through_the_fmi2_facade():
    slave = _Fmi3(instance_name="t")
    slave.set_float64([0, 1], [0.5, -4.0])
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.model.gain == 0.5 and slave.get_string([5]) == ["gain 0.5"]
    results = [slave.do_step(0.1 * k, 0.1) for k in range(3)]
    x = 1.0
    for _ in range(3):
        x += 0.1 * 0.5 * -4.0  # the façade's own arithmetic, in its order
    assert slave.get_float64([2, 6]) == [x, pytest.approx(0.3)] and slave.get_int32([3]) == [3]
    assert slave.get_boolean([4]) == [False]
    assert [r.terminateSimulation for r in results] == [False, False, True]  # False from do_step: the model ended
    assert [(m.msg, m.status) for m in slave.log_queue] == [(f"step {n}", Fmi3Status.warning) for n in (1, 2, 3)]


def test_references_name_a_build_of_one_version():
    assert builtin_reference("tps") == ("tps", 2) and builtin_reference("tps", 3) == ("tps", 3)
    assert builtin_reference("tps@fmi3") == ("tps", 3) and builtin_reference("tps@fmi2", 3) == ("tps", 2)
    assert builtin_reference("tps@fmi4") is None and builtin_reference("nothing@fmi3") is None
    assert builtin_fmu_path("tps", 3) == builtin_fmu_path("tps").parent / "fmi3" / "tps.fmu"
    assert all(source.fmi3_script is not None for source in builtin_sources().values())


@pytest.fixture(scope="module")
def builds():
    """Both builds of every built-in FMU (built once if missing or stale)."""
    return {name: (ensure_built(name), ensure_built(name, 3)) for name in BUILTIN}


@pytest.mark.parametrize("name", BUILTIN)
def test_each_fmi3_build_validates_and_declares_what_its_fmi2_twin_does(builds, name):
    from fmpy.validation import validate_fmu

    fmi2_path, fmi3_path = builds[name]
    assert validate_fmu(str(fmi3_path)) == []
    fmi2, fmi3 = read_fmu_model(fmi2_path), read_fmu_model(fmi3_path)
    assert (fmi3.fmi_version, fmi3.model_identifier) == ("3.0", fmi2.model_identifier)
    assert (fmi3.can_get_and_set_state, fmi3.can_serialize_state) == (fmi2.can_get_and_set_state,
                                                                       fmi2.can_serialize_state) == (True, True)
    assert list(fmi3.variables) == [*fmi2.variables, "time"]
    for variable, twin in zip(fmi2.variables.values(), fmi3.variables.values(), strict=False):
        assert (twin.name, twin.value_reference, twin.type, twin.causality, twin.variability, twin.unit,
                twin.description, twin.si) == (variable.name, variable.value_reference, variable.type,
                                               variable.causality, variable.variability, variable.unit,
                                               variable.description, variable.si)
        assert twin.fmi_type == {"Real": "Float64", "Integer": "Int32"}.get(variable.fmi_type, variable.fmi_type)
        assert twin.start == variable.start or (isinstance(variable.start, float) and math.isclose(
            twin.start, variable.start, rel_tol=1e-15))  # pythonfmu3 writes starts with 16 digits
    assert fmi3.variables["time"].causality == "independent" and fmi3.variables["time"].unit == "s"


def _same(recorded, now) -> bool:
    if isinstance(recorded, float) and isinstance(now, float) and math.isnan(recorded):
        return math.isnan(now)
    return type(recorded) is type(now) and recorded == now


@pytest.mark.slow
@pytest.mark.parametrize("case", ["rlv_release_entry", "eme2006", "table1_row1_eaed"])
def test_shipped_scenarios_with_the_fmi3_builds_give_the_pinned_outputs(case, builds, tmp_path):
    """tether, tps and radiation (rlv_release_entry), helio and radiation (eme2006), a Table 1 row with
    overrides: every output bit for bit as pinned from the FMI 2.0 builds."""
    pinned = PINNED[case]
    summary_file = tmp_path / "summary.json"
    sets = [arg for text in pinned["set"] for arg in ("--set", text)]
    done = run_cli("run", REPO_ROOT / pinned["scenario"], "--fmi", "3", "--no-record", "-q", "--summary-json",
                   summary_file, *sets)
    assert done.returncode == 0, done.stderr
    summary = json.loads(summary_file.read_text())
    assert all(fmu["path"].endswith(f"fmi3/{fmu['path'].rsplit('/', 1)[1]}") for fmu in summary["fmus"].values())
    assert (summary["status"], summary["message"]) == (pinned["status"], pinned["message"])
    assert summary["statistics"]["steps"] == pinned["steps"]
    assert sorted(summary["outputs"]) == sorted(pinned["outputs"])
    changed = {key: (value, summary["outputs"][key]) for key, value in pinned["outputs"].items()
               if not _same(value, summary["outputs"][key])}
    assert not changed, f"outputs changed (pinned, now): {changed}"


def test_a_scenario_names_an_fmi3_build_beside_fmi2_ones(builds, tmp_path):
    """``fmu = "tether@fmi3"`` in a scenario (here over the shipped Table 1 case): that FMU is the FMI 3.0 build,
    its results the pinned ones; a bad parameter is an error naming the FMI 3.0 call and the parameter."""
    scenario = tmp_path / "tether3.toml"
    scenario.write_text(f'base = "{REPO_ROOT / "scenarios" / "table1_case.toml"}"\n\n'
                        '[fmus.tether]\nfmu = "tether@fmi3"\n')
    summary_file = tmp_path / "summary.json"
    done = run_cli("run", scenario, "--no-record", "-q", "--summary-json", summary_file)
    assert done.returncode == 0, done.stderr
    summary = json.loads(summary_file.read_text())
    assert summary["fmus"]["tether"]["path"] == str(builds["tether"][1])
    assert summary["outputs"] == PINNED["table1_case"]["outputs"]
    done = run_cli("run", scenario, "--no-record", "-q", "--set", "tether.payload_mass_kg=-1")
    assert done.returncode != 0
    assert "fmi3" in done.stderr and "payload_mass_kg" in done.stderr and "Traceback" not in done.stderr


# The complete FMU state of the FMI 3.0 builds: tests/fmus/test_fmu_state.py's reference and fresh-process runs
# (its cases, windows and events) through fmpy's FMI 3.0 calls instead of its FMI 2.0 ones.
COMMON3 = """
import ctypes, json, math, os, sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3FMUState

""" + fmi2_state.DESCRIPTION + """

class Instance:
    \"\"\"An FMU3Slave under the names of the FMI 2.0 calls the shared scripts make.\"\"\"

    def __init__(self, name, parameters):
        fmu = self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped,
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
        for key, value in parameters.items():
            setter = {float: fmu.setFloat64, str: fmu.setString, bool: fmu.setBoolean, int: fmu.setInt32}[type(value)]
            setter([vr[key]], [value])
        fmu.exitInitializationMode()
        self.setReal, self.terminate = fmu.setFloat64, fmu.terminate
        self.getFMUstate, self.setFMUstate, self.freeFMUstate = fmu.getFMUState, fmu.setFMUState, fmu.freeFMUState
        self.serializeFMUstate = fmu.serializeFMUState

    def doStep(self, currentCommunicationPoint, communicationStepSize):
        self.fmu.doStep(currentCommunicationPoint, communicationStepSize)

    def deSerializeFMUstate(self, data):
        state, buffer = fmi3FMUState(), ctypes.create_string_buffer(data, len(data))
        self.fmu.fmi3DeserializeFMUState(self.fmu.component, ctypes.cast(buffer, ctypes.POINTER(ctypes.c_uint8)),
                                         len(data), ctypes.byref(state))
        return state

    def freeInstance(self):
        self.fmu.fmi3FreeInstance(self.fmu.component)  # not fmpy's freeInstance: the library stays loaded


def instance(name, parameters):
    return Instance(name, parameters)


""" + fmi2_state.INPUTS + """

def values(instance):
    row, fmu = {}, instance.fmu
    for kind, get in (("Float64", fmu.getFloat64), ("Int32", fmu.getInt32), ("Boolean", fmu.getBoolean),
                      ("String", fmu.getString)):
        names = [v.name for v in by_type.get(kind, [])]
        row.update(zip(names, get([vr[n] for n in names]) if names else []))
    return row


""" + fmi2_state.STEP


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILTIN)
def test_fmi3_state_set_back_and_deserialized_in_a_fresh_process_continue_bit_for_bit(name, builds, tmp_path):
    model = read_fmu_model(builds[name][1])
    assert model.can_get_and_set_state and model.can_serialize_state
    case = {**fmi2_state.CASES[name], "fmu": str(builds[name][1]), "dir": str(tmp_path)}
    argv = f"import sys; sys.argv = ['state', {json.dumps(case)!r}]\n"
    reference_script = COMMON3 + fmi2_state.REFERENCE.removeprefix(fmi2_state.COMMON)
    fresh_script = COMMON3 + fmi2_state.FRESH.removeprefix(fmi2_state.COMMON)
    done = run_python(argv + reference_script, timeout_s=600, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    reference = json.loads(done.stdout.strip().splitlines()[-1])
    rows, n = reference["rows"], case["n"]
    done = run_python(argv + fresh_script, timeout_s=600, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    continued = json.loads(done.stdout.strip().splitlines()[-1])["continued"]
    for k in case["snapshots"]:
        window = rows[k:k + n]
        variable, _ = fmi2_state.EVENTS[name][k]
        assert len({str(row[variable]) for row in rows[k - 1:k + n]}) > 1  # the window sees its event
        for attempt in reference["redone"][str(k)]:
            assert not fmi2_state._differences(window, attempt), (k, fmi2_state._differences(window, attempt)[:5])
        assert not fmi2_state._differences(window, continued[str(k)]), k
