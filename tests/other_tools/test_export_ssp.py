"""``spacecosim export-ssp``: the package's layout and XML follow SSP 1.0, and fmpy's SSP reader reads it."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree

import pytest
from helpers import REPO_ROOT, run_cli

from orchestrator.scenario import load_scenario
from orchestrator.ssp import NAMESPACES, SSD_NAME, export_ssp, si_unit

NS = {k: NAMESPACES[k] for k in ("ssd", "ssc", "ssv", "osp")}
EVE = REPO_ROOT / "scenarios" / "eve2010.toml"


def read_ssd(package):
    with zipfile.ZipFile(package) as archive:
        return archive.namelist(), ElementTree.fromstring(archive.read(SSD_NAME))


def test_cli_writes_a_package_with_the_structure_parameters_and_experiment(tmp_path):
    package = tmp_path / "eve.ssp"
    done = run_cli("export-ssp", EVE, "--set", "simulation.stop=2592000.0", "-o", package)
    assert done.returncode == 0, done.stderr
    assert "gauss-seidel" in done.stderr  # what SSP cannot carry is said
    names, root = read_ssd(package)
    assert names[0] == SSD_NAME and sorted(names[1:]) == ["resources/helio.fmu", "resources/radiation.fmu"]
    assert root.tag == f"{{{NS['ssd']}}}SystemStructureDescription" and root.get("version") == "1.0"
    components = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert components["trajectory"].get("source") == "resources/helio.fmu"
    radiation = components["radiation"]
    connectors = {c.get("name"): c for c in radiation.iterfind("ssd:Connectors/ssd:Connector", NS)}
    assert connectors["solar_distance_au"].get("kind") == "input"
    assert connectors["solar_distance_au"].find("ssc:Real", NS).get("unit") == "AU"
    assert connectors["cumulative_dose_rem"].get("kind") == "output"
    assert connectors["mission_limit_exceeded"].find("ssc:Boolean", NS) is not None
    assert connectors["epoch_utc"].get("kind") == "parameter" and connectors["epoch_utc"].find("ssc:String", NS) \
        is not None
    parameters = {p.get("name"): p[0] for p in radiation.iterfind(
        "ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/"
        "ssv:Parameter", NS)}
    assert parameters["spe_onset_day"].tag == f"{{{NS['ssv']}}}Real"
    assert float(parameters["spe_onset_day"].get("value")) == 115.0
    assert parameters["spe_onset_day"].get("unit") == "d"
    assert parameters["epoch_utc"].get("value") == "2010-08-01T21:18:00Z"  # from [simulation] epoch
    (connection,) = root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert dict(connection.attrib) == {"startElement": "trajectory", "startConnector": "solar_distance_au",
                                       "endElement": "radiation", "endConnector": "solar_distance_au"}
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (float(experiment.get("startTime")), float(experiment.get("stopTime"))) == (0.0, 2592000.0)
    step = experiment.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == 21600.0
    units = {u.get("name"): u.find("ssc:BaseUnit", NS).attrib for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert units["AU"] == {"m": "1", "factor": "149597870700.0"}
    assert units["rem/d"]["m"] == "2" and units["rem/d"]["s"] == "-3"


def test_fmpy_reader_validates_and_reads_the_package(tmp_path):
    from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd  # validates against the SSP 1.0 XML schemas

    package = tmp_path / "eve.ssp"
    export_ssp(load_scenario(EVE, {"simulation.stop": 2592000.0}), package)
    ssd = fmpy_read_ssd(str(package))
    assert [c.name for c in ssd.system.elements] == ["trajectory", "radiation"]
    assert [(c.startElement, c.endElement) for c in ssd.system.connections] == [("trajectory", "radiation")]
    (values,) = ssd.system.elements[1].parameterBindings[0].parameterValues
    assert {p.name: p.value for p in values.parameters}["spe_onset_day"] == "115.0"


def test_one_resource_per_fmu_file_and_step_multiple_as_step_size_hint(tmp_path, oscillator):
    scenario = load_scenario(REPO_ROOT / "scenarios" / "rlv_release_entry.toml", {"simulation.stop": 1200.0})
    result = export_ssp(scenario, tmp_path / "rlv.ssp")
    assert any("stop_when" in note for note in result.notes)
    _, root = read_ssd(result.path)
    hint = root.find("ssd:System/ssd:Elements/ssd:Component[@name='radiation']/ssd:Annotations/ssc:Annotation/"
                     "osp:StepSizeHint", NS)
    assert float(hint.get("value")) == 60.0  # 30 × 2 s
    twins = export_ssp(load_scenario(oscillator()), tmp_path / "osc.ssp")
    assert twins.resources == {"a": "resources/lin.fmu", "b": "resources/lin.fmu"}
    assert read_ssd(twins.path)[0] == [SSD_NAME, "resources/lin.fmu"]


@pytest.mark.parametrize(("unit", "expected"), [
    ("km2/s2", (1e6, 0.0, {"m": 2, "s": -2})), ("1/AU", (1 / 149_597_870_700.0, 0.0, {"m": -1})),
    ("degF", (5 / 9, 459.67 * 5 / 9, {"K": 1})), ("rem/yr", (0.01 / 31_557_600.0, 0.0, {"m": 2, "s": -3})),
    ("USD/lbm", (1 / 0.45359237, 0.0, {"kg": -1})), ("1", (1.0, 0.0, {})), ("furlong", None),
])
def test_units_as_si_base_units(unit, expected):
    found = si_unit(unit)
    if expected is None:
        assert found is None
    else:
        assert found[0] == pytest.approx(expected[0], rel=1e-15)
        assert found[1] == pytest.approx(expected[1], rel=1e-15)
        assert found[2] == expected[2]


def test_unwritable_target_is_a_clear_error(tmp_path):
    (tmp_path / "file").write_text("")
    done = run_cli("export-ssp", EVE, "-o", tmp_path / "file" / "x.ssp")
    # checked before anything is written (outputs.check_outputs): the option's problem, exit 2
    assert done.returncode == 2 and f"-o: {tmp_path / 'file'} is a file, not a folder" in done.stderr
    assert "Traceback" not in done.stderr
