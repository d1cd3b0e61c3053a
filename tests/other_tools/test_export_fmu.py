"""``spacecosim export-fmu``: a scenario as one container FMU that passes ``fmpy validate`` and runs in fmpy and in
libcosim exactly as ``spacecosim run --set simulation.algorithm=jacobi`` runs the scenario.

The container (FMU Manipulation Toolbox) steps every embedded FMU from t_k with the inputs of t_k and then
transfers the outputs, which is spacecosim's Jacobi: same FMUs, same step, same order of floating-point
operations, so the comparison is exact (==), not to a tolerance. Each run is in its own process.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from compare import read_log
from helpers import REPO_ROOT, run_cli, run_python
from test_libcosim import libcosim

pytest.importorskip("fmu_manipulation_toolbox", reason="fmu-manipulation-toolbox (the container extra) is missing")

RLV = REPO_ROOT / "scenarios" / "rlv_release_entry.toml"
RLV_SIGNALS = ["tether.R_m", "tether.theta_rad", "tether.tension_N", "tether.rlv_altitude_km",
               "tps.heat_flux_W_per_m2", "tps.heat_load_J_per_m2", "tps.peak_wall_temperature_K",
               "radiation.cumulative_dose_rem"]


def export(tmp_path: Path, scenario: Path, *overrides: str) -> tuple[Path, str]:
    fmu = tmp_path / "system.fmu"
    done = run_cli("export-fmu", scenario, *(x for o in overrides for x in ("--set", o)), "-o", fmu)
    assert done.returncode == 0, done.stderr
    return fmu, done.stderr


def fmpy_run(tmp_path: Path, fmu: Path, stop_s: float, step_s: float, signals: list[str]) -> dict:
    """fmpy's ``simulate_fmu`` of the container, in a fresh process: ``{"time_s": [...], signal: [...]}`` after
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
    """, timeout_s=300)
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
