"""``spacecosim export-fmu``: a scenario as one container FMU that passes ``fmpy validate`` and runs in fmpy and in
libcosim exactly as ``spacecosim run --set simulation.algorithm=jacobi`` runs the scenario.

The container (FMU Manipulation Toolbox) steps every embedded FMU from t_k with the inputs of t_k and then
transfers the outputs, which is spacecosim's Jacobi: same FMUs, same step, same order of floating-point
operations, so the comparison is exact (==), not to a tolerance. Each run is in its own process.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from compare import read_log
from helpers import REPO_ROOT, run_cli, run_python
from packaging.requirements import Requirement
from test_libcosim import libcosim

pytest.importorskip("fmu_manipulation_toolbox", reason="fmu-manipulation-toolbox (the container extra) is missing")

RLV = REPO_ROOT / "scenarios" / "rlv_release_entry.toml"
RLV_SIGNALS = ["tether.R_m", "tether.theta_rad", "tether.tension_N", "tether.rlv_altitude_km",
               "tps.heat_flux_W_per_m2", "tps.heat_load_J_per_m2", "tps.peak_wall_temperature_K",
               "radiation.cumulative_dose_rem"]


def export(tmp_path: Path, scenario: Path, *overrides: str) -> tuple[Path, str]:
    """``spacecosim export-fmu SCENARIO --set O...`` (an override starting with "--" is passed as an option with
    the next one as its value: ``"--fmi", "3"``)."""
    fmu = tmp_path / "system.fmu"
    arguments, items = [], iter(overrides)
    for item in items:
        arguments += [item, next(items)] if item.startswith("--") else ["--set", item]
    done = run_cli("export-fmu", scenario, *arguments, "-o", fmu)
    assert done.returncode == 0, done.stderr
    return fmu, done.stderr


def fmpy_run(tmp_path: Path, fmu: Path, stop_s: float, step_s: float, signals: list[str]) -> dict:
    """fmpy's ``simulate_fmu`` of the container, in a process of its own: ``{"time_s": [...], signal: [...]}`` after
    every step (t = 0 left out, as ``compare.read_log`` does)."""
    out = tmp_path / "fmpy.json"
    done = run_python(f"""
        import json
        from fmpy import simulate_fmu
        result = simulate_fmu({str(fmu)!r}, stop_time={stop_s!r}, output_interval={step_s!r},
                              output={signals!r})
        rows = [row for row in result if row["time"] > 0]
        series = {{"time_s": [float(row["time"]) for row in rows]}}
        series.update({{s: [float(row[s]) for row in rows] for s in {signals!r}}})
        with open({str(out)!r}, "w") as file:
            json.dump(series, file)
    """, timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


def spacecosim_jacobi(tmp_path: Path, scenario: Path, signals: list[str], *overrides: str) -> dict:
    log = tmp_path / "run.mcap"
    sets = [x for o in (*overrides, "simulation.algorithm=jacobi") for x in ("--set", o)]
    done = run_cli("run", scenario, *sets, "--log", log, "-q", timeout_s=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return read_log(log, signals)


def test_container_validates_and_exposes_the_recorded_outputs(tmp_path, oscillator):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu, _ = export(tmp_path, oscillator())
    assert validate_fmu(str(fmu)) == []  # the toolbox's own description fails on InitialUnknowns and names
    description = read_model_description(str(fmu))
    outputs = [v.name for v in description.modelVariables if v.causality == "output"]
    assert outputs == [f"{f}.{v}" for f in "ab" for v in ("y", "steps", "t_end_s")]
    assert {v.name for v in description.modelVariables if v.causality == "local"} == {"links.a.y", "links.b.y"}
    assert {v.name: v.unit for v in description.modelVariables if v.name in ("a.y", "a.t_end_s")} == \
        {"a.y": "1", "a.t_end_s": "s"}  # the embedded FMUs' units, which the toolbox drops
    experiment = description.defaultExperiment
    assert (experiment.startTime, experiment.stopTime, experiment.stepSize) == ("0.0", "1.0", "0.01")
    with zipfile.ZipFile(fmu) as archive:  # one embedded FMU per instance: a and b are two lin.fmu
        embedded = [ElementTree.fromstring(archive.read(n)).get("modelName") for n in archive.namelist()
                    if n.startswith("resources/") and n.endswith("/modelDescription.xml")]
    assert sorted(embedded) == ["ScTestLinear", "ScTestLinear"]


def test_oscillator_container_runs_in_fmpy_and_libcosim_exactly_as_spacecosim_jacobi(tmp_path, oscillator):
    scenario = oscillator(stop=1.0, step=0.01)
    fmu, _ = export(tmp_path, scenario)
    signals = ["a.y", "b.y", "a.steps"]
    ours = spacecosim_jacobi(tmp_path, scenario, signals)
    theirs = fmpy_run(tmp_path, fmu, 1.0, 0.01, signals)
    assert len(theirs["a.y"]) == 100
    assert {s: theirs[s] for s in signals} == {s: ours[s] for s in signals}
    cosim = libcosim(tmp_path, "--fmu", fmu, "--stop", "1", "--step", "0.01", "--signals",
                     *(f"fmu.{s}" for s in signals))
    assert {s: cosim[f"fmu.{s}"] for s in signals} == {s: ours[s] for s in signals}


@pytest.mark.slow
def test_tether_tps_radiation_container_runs_exactly_as_spacecosim_jacobi(tmp_path):
    """The demo scenario, 600 steps of 2 s, with radiation stepping every step (a container has no step
    multiples): the scenario file below inherits the shipped one and changes only that."""
    scenario = tmp_path / "rlv_every_step.toml"
    scenario.write_text(f'base = "{RLV}"\n\n[fmus.radiation]\nstep_multiple = 1\n')
    fmu, notes = export(tmp_path, scenario, "simulation.stop=1200.0")
    assert "stop_when = tether.entry_complete is not carried" in notes and "gauss-seidel" in notes
    ours = spacecosim_jacobi(tmp_path, scenario, RLV_SIGNALS, "simulation.stop=1200.0")
    theirs = fmpy_run(tmp_path, fmu, 1200.0, 2.0, RLV_SIGNALS)
    assert len(theirs["tether.R_m"]) == 600
    assert {s: theirs[s] for s in RLV_SIGNALS} == {s: ours[s] for s in RLV_SIGNALS}
    cosim = libcosim(tmp_path, "--fmu", fmu, "--stop", "1200", "--step", "2", "--signals",
                     *(f"fmu.{s}" for s in RLV_SIGNALS))
    assert {s: cosim[f"fmu.{s}"] for s in RLV_SIGNALS} == {s: ours[s] for s in RLV_SIGNALS}


def test_what_a_container_cannot_carry_is_reported(tmp_path):
    _, notes = export(tmp_path, RLV, "simulation.stop=1200.0")
    assert "step multiples are not carried: the container steps every FMU at the base step 2 s (radiation: 30)" \
        in notes
    assert "stop_when = tether.entry_complete is not carried" in notes
    assert "the scenario uses gauss-seidel" in notes


def fmpy_outputs(tmp_path: Path, containers: dict[str, tuple[Path, float, float]]) -> dict[str, dict]:
    """Every output fmpy's ``simulate_fmu`` gives (Real, Integer, Boolean; not String) of each container, all in one
    process of its own, forked from tests/warm_cli.py's warm interpreter (the containers' embedded FMUs load into
    its one interpreter): ``{key: {"time_s": [...], output: [...]}}`` after every step, t = 0 left out."""
    out = tmp_path / "fmpy_all.json"
    done = run_python(f"""
        import json
        from fmpy import simulate_fmu
        found = {{}}
        for key, (fmu, stop, step) in {({k: (str(p), a, b) for k, (p, a, b) in containers.items()})!r}.items():
            result = simulate_fmu(fmu, stop_time=stop, output_interval=step)
            rows = [row for row in result if row["time"] > 0]
            found[key] = {{"time_s": [float(row["time"]) for row in rows]}}
            found[key].update({{name: [row[name].item() for row in rows] for name in result.dtype.names
                               if name != "time"}})
        with open({str(out)!r}, "w") as file:
            json.dump(found, file)
    """, timeout_s=600, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


def description_of(fmu: Path) -> ElementTree.Element:
    with zipfile.ZipFile(fmu) as archive:
        return ElementTree.fromstring(archive.read("modelDescription.xml"))


RADIATION_ALONE = """
[simulation]
name = "radiation-alone"
epoch = "2010-08-01T21:18:00Z"
stop = 864000.0
step = 21600.0

[fmus.radiation]
fmu = "radiation"
[fmus.radiation.parameters]
solar_distance_au = 0.8           # the unconnected input's start value: the container input's
spe_onset_day = 2.0
"""


def test_an_unconnected_input_becomes_a_container_input_and_booleans_pass_in_an_fmi3_container(tmp_path):
    """``run`` accepts a scenario whose input no connection feeds; ``export-fmu`` exposes that input (its unit,
    the scenario's start value), and the FMI 3.0 container of FMI 3.0 builds runs, Booleans included, exactly as
    ``spacecosim run`` (one FMU: Jacobi and Gauss–Seidel are the same)."""
    from fmpy.validation import validate_fmu

    scenario = tmp_path / "radiation.toml"
    scenario.write_text(RADIATION_ALONE)
    fmu, notes = export(tmp_path, scenario, "--fmi", "3")
    assert validate_fmu(str(fmu)) == []
    root = description_of(fmu)
    assert root.get("fmiVersion") == "3.0"
    (solar,) = [v for v in root.iterfind("ModelVariables/*") if v.get("causality") == "input"]
    assert (solar.tag, solar.get("name"), solar.get("unit"), float(solar.get("start"))) == \
        ("Float64", "radiation.solar_distance_au", "AU", 0.8)
    flags = [v.get("name") for v in root.iterfind("ModelVariables/Boolean") if v.get("causality") == "output"]
    assert "radiation.mission_limit_exceeded" in flags
    theirs = fmpy_outputs(tmp_path, {"radiation": (fmu, 864_000.0, 21_600.0)})["radiation"]
    signals = [s for s in theirs if s != "time_s"]
    assert len(theirs["time_s"]) == 40 and set(flags) <= set(signals)
    ours = spacecosim_jacobi(tmp_path, scenario, signals)
    assert {s: theirs[s] for s in signals} == {s: ours[s] for s in signals}
    assert theirs["radiation.spe_dose_rem"][-1] > 0.0  # the SPE of day 2, seen at 0.8 AU


def test_an_fmi3_container_exposes_boolean_integer_and_string_outputs_with_base_units_and_requirements(tmp_path):
    """eve2010 with the FMI 3.0 builds (it failed: "type 'boolean1' is not compatible with FMI-2.0")."""
    from fmpy.validation import validate_fmu

    fmu, _ = export(tmp_path, REPO_ROOT / "scenarios" / "eve2010.toml", "--fmi", "3")
    assert validate_fmu(str(fmu)) == []
    root = description_of(fmu)
    kinds = {v.get("name"): v.tag for v in root.iterfind("ModelVariables/*") if v.get("causality") == "output"}
    assert kinds["radiation.career_limit_exceeded"] == "Boolean" and kinds["trajectory.phase"] == "Int32"
    assert kinds["trajectory.phase_name"] == "String" and kinds["trajectory.solar_distance_au"] == "Float64"
    units = root.findall("UnitDefinitions/Unit")
    assert units and all(u.find("BaseUnit") is not None for u in units)  # every unit, with its SI definition
    au = next(u for u in units if u.get("name") == "AU").find("BaseUnit")
    assert (au.get("m"), float(au.get("factor"))) == ("1", 149_597_870_700.0)  # IAU 2012 Resolution B2
    with zipfile.ZipFile(fmu) as archive:
        lines = archive.read("resources/requirements.txt").decode().splitlines()
        embedded = {n: archive.read(n).decode().splitlines() for n in archive.namelist()
                    if n.endswith("/resources/requirements.txt")}
    wanted = sorted({line for text in embedded.values() for line in text if line and not line.startswith("#")},
                    key=str.lower)  # helio's and radiation's own files, each requirement once
    assert len(embedded) == 2 and [line for line in lines if not line.startswith("#")] == wanted
    # pip's format: a requirement, then an inline comment (`pythonfmu deploy` runs pip install -r on it: the slow
    # test below does so)
    assert {Requirement(line.split(" #")[0]).name for line in wanted} == {"lamberthub", "numpy", "pyerfa", "scipy"}


# Every shipped scenario, shortened: (--set overrides, the FMUs whose outputs are compared). A container steps
# every FMU at the base step, so an FMU with a step multiple (radiation in rlv_release_entry) is left out of the
# comparison; the adaptive scenario runs in the container at its fixed step 2 s, which its base scenario with
# radiation at every step (its own step_multiple = 1) is.
SHIPPED = {
    "eve2010": (("simulation.stop=432000.0",), ("trajectory", "radiation")),
    "eme2006": (("simulation.stop=432000.0",), ("trajectory", "radiation")),
    "rlv_release_entry": (("simulation.stop=120.0",), ("tether", "tps")),
    "rlv_release_entry_adaptive": (("simulation.stop=120.0",), ("tether", "tps", "radiation")),
    "table1_case": (("simulation.stop=600.0",), ("tether",)),
}


@pytest.mark.slow
def test_every_shipped_scenario_exports_with_the_fmi3_builds_and_runs_as_spacecosim_jacobi(tmp_path):
    """The 5 shipped scenarios' FMI 3.0 containers (``--fmi 3``; the FMI 2.0 ones: above and
    test_container_validates_and_exposes_the_recorded_outputs), each validated by fmpy and simulated by it (all in
    one process), each output (Real, Integer, Boolean) equal at every step to ``spacecosim run --set
    simulation.algorithm=jacobi`` of the same scenario with the FMI 2.0 builds (the FMI 3.0 builds compute the
    same numbers: tests/fmus/test_fmi3_builds.py); and ``pythonfmu deploy`` of one container. 20-40 s."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    containers = {}
    for name, (sets, _) in SHIPPED.items():
        (tmp_path / name).mkdir()
        fmu, _ = export(tmp_path / name, REPO_ROOT / "scenarios" / f"{name}.toml", *sets, "--fmi", "3")
        assert validate_fmu(str(fmu)) == [], name
        experiment = read_model_description(str(fmu)).defaultExperiment
        containers[name] = (fmu, float(experiment.stopTime), float(experiment.stepSize))
    theirs = fmpy_outputs(tmp_path, containers)
    for name, (sets, compared) in SHIPPED.items():
        scenario = REPO_ROOT / "scenarios" / f"{name}.toml"
        if name == "rlv_release_entry_adaptive":
            scenario = tmp_path / "rlv_every_step.toml"
            scenario.write_text(f'base = "{RLV}"\n\n[fmus.radiation]\nstep_multiple = 1\n')
        found = theirs[name]
        signals = [s for s in found if s.split(".", 1)[0] in compared]
        assert any(isinstance(found[s][0], bool) for s in signals) or name == "table1_case", name
        ours = spacecosim_jacobi(tmp_path / name, scenario, signals, *sets)
        assert found["time_s"] == pytest.approx(ours["time_s"], rel=1e-12), name
        differ = [s for s in signals if found[s] != ours[s]]
        assert not differ, f"{name}: {differ}"
    fmu = containers["eve2010"][0]
    done = subprocess.run([sys.executable, "-m", "pythonfmu", "deploy", "-f", str(fmu)], capture_output=True,
                          text=True, timeout=300)  # pip install -r: everything is installed here already
    assert done.returncode == 0 and "Requirement already satisfied: pyerfa" in done.stdout, done.stderr[-2000:]
