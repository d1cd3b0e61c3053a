"""SSP import: packages written by hand here (as another tool would write them) run in spacecosim, what a scenario
cannot hold is refused by name, and spacecosim's own exports of the shipped scenarios come back identical.

The hand-written system is the coupled oscillator of tests/conftest.py (two linear test FMUs, x1' = x2,
x2' = −x1) under Jacobi with the FMUs' exact zero-order-hold step: x1 ← x1 + h·x2, x2 ← x2 − h·x1, i.e.
z_k = (1 − i·h)^k with z = x1 + i·x2 and z_0 = 1 — the closed form the run is checked against.
"""

from __future__ import annotations

import json
import tomllib
import zipfile
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st

from orchestrator.errors import ScenarioError, SspImportError
from orchestrator.execution import run_scenario
from orchestrator.ssp_import import conversion, import_ssp, load_ssp

HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="{name}"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
"""

OSCILLATOR_SSD = HEAD + """
  <ssd:System name="Oscillator" description="two first-order systems in a ring">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding prefix="mass a.">
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="system level: the outer binding wins">
            <ssv:Parameters>
              <ssv:Parameter name="b_per_s"><ssv:Real value="1.0"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="mass a" source="resources/linear.fmu" implementation="CoSimulation">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="%"/></ssd:Connector>
          <ssd:Connector name="b_per_s" kind="parameter"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ElementGeometry x1="0" y1="0" x2="10" y2="10"/>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="a">
                <ssv:Parameters>
                  <ssv:Parameter name="b_per_s"><ssv:Real value="-1000" unit="per_ks"/></ssv:Parameter>
                  <ssv:Parameter name="x0"><ssv:Real value="1.0"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="b" source="resources/linear.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="1"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/b.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="b" startConnector="y" endElement="mass a" endConnector="u">
        <ssc:LinearTransformation factor="1" offset="0"/>
      </ssd:Connection>
      <ssd:Connection startElement="mass a" startConnector="y" endElement="b" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="per_ks"><ssc:BaseUnit s="-1" factor="0.001"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop}">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step}"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

B_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="b" xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssv:Parameters>
    <ssv:Parameter name="b_per_s"><ssv:Real value="-60" unit="1/min"/></ssv:Parameter>
    <ssv:Parameter name="x0"><ssv:Real value="0.0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def write_package(path: Path, ssd: str, files: dict[str, Path | str]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", ssd)
        for name, content in files.items():
            if isinstance(content, Path):
                archive.write(content, name)
            else:
                archive.writestr(name, content)
    return path


@pytest.fixture
def oscillator_ssp(tmp_path, linear_fmu):
    def write(stop="1.0", step="0.01", name="oscillator") -> Path:
        return write_package(tmp_path / f"{name}.ssp", OSCILLATOR_SSD.format(name=name, stop=stop, step=step),
                             {"resources/linear.fmu": linear_fmu, "resources/b.ssv": B_SSV})
    return write


def jacobi_oscillator(steps: int, h: float) -> tuple[float, float]:
    z = (1 - 1j * h) ** steps  # z_k = (1 − i·h)^k, z = x1 + i·x2 (module docstring)
    return z.real, z.imag


def test_fmpy_validates_the_hand_written_package_against_the_ssp_schemas(oscillator_ssp):
    from fmpy.ssp.ssd import read_ssd

    assert [c.name for c in read_ssd(str(oscillator_ssp())).system.elements] == ["mass a", "b"]


def test_hand_written_package_runs_the_jacobi_recurrence(oscillator_ssp):
    scenario, notes = load_ssp(oscillator_ssp())
    assert scenario.simulation.name == "oscillator" and scenario.simulation.algorithm == "jacobi"
    assert (scenario.simulation.step_ns, scenario.simulation.stop_ns) == (10_000_000, 1_000_000_000)
    assert list(scenario.fmus) == ["mass_a", "b"]
    # the system-level binding (prefix "mass a.") overrides the component's; units converted: -60 1/min = -1 1/s
    assert scenario.fmus["mass_a"].parameters == {"b_per_s": 1.0, "x0": 1.0}
    assert scenario.fmus["b"].parameters == {"b_per_s": -1.0, "x0": 0.0}
    assert any("'mass a' is FMU instance 'mass_a'" in n for n in notes)
    assert any("b.b_per_s = -60 1/min converted to -1.0 1/s" in n for n in notes)
    assert [(str(c.source), str(c.target)) for c in scenario.connections] == [("b.y", "mass_a.u"),
                                                                              ("mass_a.y", "b.u")]
    summary = run_scenario(scenario, record=False)
    x1, x2 = jacobi_oscillator(100, 0.01)
    assert summary.steps == 100
    assert summary.outputs["mass_a.y"] == pytest.approx(x1, rel=1e-13)
    assert summary.outputs["b.y"] == pytest.approx(x2, rel=1e-13)


def test_a_linear_transformation_is_carried_and_applied_by_the_master(tmp_path, linear_fmu):
    """factor = 2 on b.y → a.u: x1' = 2·x2; the Jacobi recurrence x1' = x1 + 2h·x2, x2' = x2 − h·x1, by hand."""
    ssd = OSCILLATOR_SSD.format(name="scaled", stop="1.0", step="0.05").replace(
        '<ssc:LinearTransformation factor="1" offset="0"/>', '<ssc:LinearTransformation factor="2.0" offset="0"/>')
    package = write_package(tmp_path / "scaled.ssp", ssd,
                            {"resources/linear.fmu": linear_fmu, "resources/b.ssv": B_SSV})
    scenario, _ = load_ssp(package)
    scaled = [c for c in scenario.connections if str(c.target) == "mass_a.u"]
    assert [(c.factor, c.offset) for c in scaled] == [(2.0, 0.0)]
    summary = run_scenario(scenario, record=False)
    x1, x2, h = 1.0, 0.0, 0.05
    for _ in range(20):
        x1, x2 = x1 + h * 2.0 * x2, x2 - h * x1
    assert summary.outputs["mass_a.y"] == pytest.approx(x1, rel=1e-12)
    assert summary.outputs["b.y"] == pytest.approx(x2, rel=1e-12)


def test_import_ssp_writes_an_editable_scenario_that_runs_as_the_package_does(tmp_path, oscillator_ssp):
    package = oscillator_ssp()
    target = tmp_path / "out" / "osc.toml"
    done = run_cli("import-ssp", package, "-o", target)
    assert done.returncode == 0, done.stderr
    assert "2 FMU(s)" in done.stdout and "note: component 'mass a'" in done.stderr
    document = tomllib.loads(target.read_text())
    assert document["fmus"]["mass_a"]["fmu"] == "osc_fmus/linear.fmu"  # relative: the folder can move
    assert (target.parent / "osc_fmus" / "linear.fmu").is_file()
    assert document["connections"] == [{"from": "b.y", "to": "mass_a.u"}, {"from": "mass_a.y", "to": "b.u"}]
    summaries = []
    for source in (package, target):
        out = tmp_path / f"{source.suffix[1:]}.json"
        done = run_cli("run", source, "--no-record", "-q", "--summary-json", out, "--set", "b.x0=0.5")
        assert done.returncode == 0, done.stderr
        summaries.append(json.loads(out.read_text()))
    assert summaries[0]["outputs"] == summaries[1]["outputs"]
    assert summaries[0]["outputs"]["b.y"] != jacobi_oscillator(100, 0.01)[1]  # --set applies to a package too


def test_what_a_scenario_cannot_hold_is_refused_by_name(tmp_path, linear_fmu):
    ssd = HEAD.format(name="odd") + """
  <ssd:System name="odd">
    <ssd:Connectors><ssd:Connector name="drive" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="a" source="resources/linear.fmu"/>
      <ssd:Component name="b" source="resources/linear.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/missing.ssv"/>
          <ssd:ParameterBinding>
            <ssd:ParameterMapping><ssm:ParameterMapping version="1.0"
                xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"/></ssd:ParameterMapping>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="c" source="resources/other.fmu"/>
      <ssd:Component name="d" type="application/x-ssp-definition" source="sub.ssd"/>
      <ssd:System name="inner"/>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="a" startConnector="y" endElement="b" endConnector="u">
        <ssc:LinearTransformation factor="2.0" offset="0.5"/>
      </ssd:Connection>
      <ssd:Connection startConnector="drive" endElement="a" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""
    package = write_package(tmp_path / "odd.ssp", ssd, {"resources/linear.fmu": linear_fmu})
    with pytest.raises(SspImportError) as caught:
        import_ssp(package, tmp_path / "fmus")
    text = str(caught.value)
    for expected in ("Connection (system).drive → a.u: connects a connector of the system itself",
                     "ssd:ParameterMapping is not supported",
                     "the package has no file 'resources/missing.ssv'",
                     "Component 'c': source 'resources/other.fmu' is not a file of the package",
                     "Component 'd': type 'application/x-ssp-definition'",
                     "Elements/System 'inner': ssd:System is not supported"):
        assert expected in text, f"{expected!r} not in:\n{text}"
    assert text.startswith("6 problems in the SSP package:") and f"{package}!SystemStructure.ssd" in text
    assert "LinearTransformation" not in text  # carried as the connection's factor and offset


def test_a_connection_that_converts_units_is_refused(tmp_path, built_fmu):
    """Only model descriptions are read here: the built FMUs are not loaded into the test process."""
    ssd = HEAD.format(name="units") + """
  <ssd:System name="units">
    <ssd:Elements>
      <ssd:Component name="tether" source="resources/tether.fmu"/>
      <ssd:Component name="tps" source="resources/tps.fmu">
        <ssd:Connectors><ssd:Connector name="altitude_km" kind="input"><ssc:Real unit="m"/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="tether" startConnector="rlv_altitude_km" endElement="tps"
          endConnector="altitude_km"/>
      <ssd:Connection startElement="tether" startConnector="R_m" endElement="tps" endConnector="speed_m_per_s"/>
      <ssd:Connection startElement="tether" startConnector="tension_N" endElement="tps" endConnector="altitude_km"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""
    package = write_package(tmp_path / "units.ssp", ssd, {"resources/tether.fmu": built_fmu("tether"),
                                                          "resources/tps.fmu": built_fmu("tps")})
    with pytest.raises(SspImportError) as caught:
        import_ssp(package, tmp_path / "fmus")
    text = str(caught.value)
    assert text.startswith("2 problems")  # km → (connector m) → km is the identity: accepted
    assert "Connection tether.R_m → tps.speed_m_per_s: cannot pass m to m/s: 'm' and 'm/s' are not of the same " \
           "dimension" in text
    assert "Connection tether.tension_N → tps.altitude_km: cannot pass N to m: 'N' and 'm' are not" in text


@pytest.mark.parametrize(("source", "target", "expected"), [
    ("km", "m", (1000.0, 0.0)), ("degF", "K", (5 / 9, 459.67 * 5 / 9)), ("m", "km", (0.001, 0.0)),
    ("K", "degC", (1.0, -273.15)), ("AU", "km", (149_597_870.7, 0.0)),
])
def test_unit_conversions_from_the_base_units(source, target, expected):
    factor, offset = conversion(source, target, {})
    assert factor == pytest.approx(expected[0], rel=1e-15) and offset == pytest.approx(expected[1], rel=1e-13)


def test_step_size_hint_rounds_up_as_libcosim_does_and_missing_experiment_is_given_by_set(tmp_path, linear_fmu):
    ssd = HEAD.format(name="hint") + """
  <ssd:System name="hint">
    <ssd:Elements>
      <ssd:Component name="a" source="resources/linear.fmu">
        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint value="0.025"/>
        </ssc:Annotation><ssc:Annotation type="com.example.layout"/></ssd:Annotations>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment><ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
    <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>
  </ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
    package = write_package(tmp_path / "hint.ssp", ssd, {"resources/linear.fmu": linear_fmu})
    imported = import_ssp(package, tmp_path / "fmus")
    assert imported.document["fmus"]["a"]["step_multiple"] == 3  # ceil(0.025 / 0.01), libcosim's decimation
    assert any("steps every 3 steps (0.03 s), as libcosim does" in n for n in imported.notes)
    assert any("'com.example.layout' ignored" in n for n in imported.notes)
    with pytest.raises(ScenarioError) as caught:
        load_ssp(package)
    assert f"{package} (imported as" in str(caught.value) and "simulation.stop: missing" in str(caught.value)
    scenario, _ = load_ssp(package, {"simulation.stop": 0.06})
    assert scenario.simulation.stop_ns == 60_000_000 and scenario.fmus["a"].step_multiple == 3


def test_a_file_that_is_not_a_package_or_an_unwritable_target_is_a_clear_error(tmp_path, oscillator_ssp):
    (tmp_path / "x.ssp").write_text("not a zip")
    done = run_cli("run", tmp_path / "x.ssp")
    assert done.returncode == 1 and "not a readable SSP package" in done.stderr and "Traceback" not in done.stderr
    (tmp_path / "file").write_text("")
    # the scenario's file and the FMUs' folder are checked before anything is extracted (outputs.check_outputs)
    done = run_cli("import-ssp", oscillator_ssp(), "-o", tmp_path / "file" / "x.toml")
    assert done.returncode == 2 and f"-o: {tmp_path / 'file'} is a file, not a folder" in done.stderr
    assert "Traceback" not in done.stderr
    done = run_cli("import-ssp", oscillator_ssp(), "-o", tmp_path / "x.toml", "--fmu-dir", tmp_path / "file" / "f")
    assert done.returncode == 2 and "--fmu-dir: " in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.parametrize("command", ["export-ssp", "export-fmu"])
@pytest.mark.parametrize("where", ["/", ".", "folder", "file/x.out"])
def test_an_export_into_a_folder_or_under_a_file_is_one_error_before_anything_is_written(tmp_path, linear_fmu,
                                                                                         command, where, capsys):
    """``-o /`` was a traceback (``PosixPath('/') has an empty name``), ``-o FOLDER`` an error naming the
    half-written ``.FOLDER.part``: now each is the option's problem (outputs.check_output_file), exit 2."""
    from orchestrator.cli import main

    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("")
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[simulation]\nname = "s"\nstop = 0.1\nstep = 0.01\n[fmus.a]\nfmu = "{linear_fmu}"\n')
    target = where if where in ("/", ".") else str(tmp_path / where)
    code = main([command, str(scenario), "-o", target])
    err = capsys.readouterr().err
    assert code == 2 and f"spacecosim {command}: error: 1 problem in the output options:" in err, err
    assert "-o: " in err and ("is a folder" in err or "is a file, not a folder" in err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder", "s.toml"]  # nothing written


# ------------------------------------------------------------------------------------ round trips

ROUND_TRIPS = {  # shipped scenario -> overrides (shortened where the whole run adds nothing to the check)
    "rlv_release_entry.toml": (),  # stop_when, Gauss–Seidel and a step multiple: all carried by sc:Experiment
    "table1_case.toml": (),
    "eve2010.toml": ("simulation.stop=5184000.0",),  # 60 days
    "eme2006.toml": ("simulation.stop=5184000.0",),
}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n.startswith("rlv") else n
                                  for n in sorted(ROUND_TRIPS)])  # rlv: 20 s (a day and more of 2 s steps)
def test_export_import_round_trip_gives_the_identical_run(tmp_path, name, run_summary):
    scenario = REPO_ROOT / "scenarios" / name
    sets = [x for o in ROUND_TRIPS[name] for x in ("--set", o)]
    package = tmp_path / "exported.ssp"
    done = run_cli("export-ssp", scenario, *sets, "-o", package)
    assert done.returncode == 0, done.stderr
    scenario_run = run_summary(scenario, *ROUND_TRIPS[name])  # shared with test_pinned_results.py (conftest.py)
    assert scenario_run.returncode == 0, scenario_run.stderr
    out = tmp_path / "ssp.json"
    done = run_cli("run", package, "--no-record", "-q", "--summary-json", out)
    assert done.returncode == 0, done.stderr
    ours, back = scenario_run.summary, json.loads(out.read_text())
    assert (back["status"], back["message"], back["statistics"]["steps"]) == \
           (ours["status"], ours["message"], ours["statistics"]["steps"])
    assert back["outputs"] == ours["outputs"]  # every FMU output at the end, exactly


# ------------------------------------------------------------------------------------ unzipped packages


def test_an_unzipped_package_and_a_bare_ssd_run_as_the_package_does(tmp_path, oscillator_ssp):
    """As libcosim does (``CosimExecution.from_ssp_file`` of a folder or of a .ssd): the folder that holds
    SystemStructure.ssd, or an .ssd file of any name, with its FMUs and parameter sets beside it."""
    package = oscillator_ssp()
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(package) as archive:
        archive.extractall(folder)
    bare = folder / "oscillator_variant.ssd"
    bare.write_bytes((folder / "SystemStructure.ssd").read_bytes())
    x1, x2 = jacobi_oscillator(100, 0.01)  # the closed form (module docstring)
    for source in (package, folder, folder / "SystemStructure.ssd", bare):
        scenario, _ = load_ssp(source)
        assert scenario.fmus["b"].parameters == {"b_per_s": -1.0, "x0": 0.0}, source  # from resources/b.ssv
        summary = run_scenario(scenario, record=False)
        assert summary.outputs["mass_a.y"] == pytest.approx(x1, rel=1e-13), source
        assert summary.outputs["b.y"] == pytest.approx(x2, rel=1e-13), source
    imported = import_ssp(bare, tmp_path / "fmus")
    assert set(imported.fmus) == {"mass_a", "b"} and all(p.parent == tmp_path / "fmus" for p in imported.fmus.values())
    done = run_cli("run", f"{folder}/", "--no-record", "-q", "--set", "simulation.stop=0.5")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr


def test_a_changed_file_of_an_unzipped_package_is_read_again(tmp_path, oscillator_ssp):
    """The import of a folder is cached by the content of its system structure and of the files it names."""
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(oscillator_ssp()) as archive:
        archive.extractall(folder)
    assert load_ssp(folder)[0].fmus["b"].parameters["x0"] == 0.0
    (folder / "resources" / "b.ssv").write_text(B_SSV.replace('name="x0"><ssv:Real value="0.0"',
                                                              'name="x0"><ssv:Real value="0.25"'))
    assert load_ssp(folder)[0].fmus["b"].parameters["x0"] == 0.25


@pytest.mark.parametrize("unzipped", [False, True], ids=["package", "folder"])
def test_fmus_missing_from_a_package_are_one_problem_each(tmp_path, oscillator_ssp, unzipped):
    """Both components' FMU is missing: two problems, not also every connection and binding that names them."""
    source = write_package(tmp_path / "missing.ssp", OSCILLATOR_SSD.format(name="missing", stop="1", step="0.1"),
                           {"resources/b.ssv": B_SSV})
    if unzipped:
        with zipfile.ZipFile(source) as archive:
            archive.extractall(tmp_path / "missing")
        source = tmp_path / "missing"
    with pytest.raises(SspImportError) as caught:
        load_ssp(source)
    problems = caught.value.problems
    assert [p.key for p in problems] == ["Component 'mass a'", "Component 'b'"], problems
    assert all("source 'resources/linear.fmu' is not a file of the package" in p.message for p in problems)


@settings(max_examples=60, deadline=None)
@given(data=st.one_of(st.binary(max_size=400), st.text(max_size=400).map(str.encode),
                      st.sampled_from([OSCILLATOR_SSD.format(name="x", stop="1", step="0.1")]).flatmap(
                          lambda ssd: st.integers(0, len(ssd)).map(lambda n: ssd[:n].encode()))))
def test_any_bytes_as_a_bare_ssd_are_read_or_refused_by_name(tmp_path_factory, data):
    """Hostile input at the new entry point: a bare .ssd of random bytes, text, or the oscillator's cut anywhere
    (its FMUs absent) ends in the project's error, never a traceback."""
    folder = tmp_path_factory.mktemp("bare")
    ssd = folder / "system.ssd"
    ssd.write_bytes(data)
    with pytest.raises((SspImportError, ScenarioError)):
        load_ssp(ssd)
