"""The demo with step control (scenarios/rlv_release_entry_adaptive.toml) against a fixed 0.5 s reference.

The reference figures are those of ``spacecosim run scenarios/rlv_release_entry.toml --set simulation.step=0.5``
(fixed steps of 0.5 s, 203 513 steps, computed once with the code of this commit and written below: the numbers
are the same on every machine, tests/test_portable_numbers.py; the fixed 2 s demo's own results are pinned bit
for bit in test_pinned_results.py, so a change of the physics shows there). Issue 14's bounds: peak stagnation
heat flux within 0.1 %, heat load within 0.5 %, RLV perigee within 0.01 km, and at most a fifth of the fixed
2 s demo's macro steps; the end of entry within the demo's noise floor (docs/sensitivity.md: a relative
perturbation of 1e-12 moves it by up to END_OF_ENTRY_FLOOR_S). They must hold not only for the shipped
parameters but for every member of a perturbation ensemble, where the steps fall elsewhere against the heating
pulse: the peak by construction (``peak_tolerance``, the curvature bound of orchestrator/stepcontrol.py), the
others by their margins. The adaptive run's own results are pinned too (tests/fixtures/pinned/adaptive.json,
exact): step control changes no number between refactors either.

Subprocess runs (built physics FMUs never load in the pytest process, tests/helpers.py).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_cli

REFERENCE_0_5_S = {"tps.peak_heat_flux_W_per_m2": 719573.7742360688, "tps.heat_load_J_per_m2": 1108573683.4811823,
                   "tether.rlv_perigee_altitude_km": 105.92084537719191, "sim_end_s": 101756.5}
FIXED_2_S_STEPS = 50879
END_OF_ENTRY_FLOOR_S = 64.0
"""Twice the range of the demo's end of entry over 16 members perturbed by 1e-12 (32 s, docs/sensitivity.md): a
member of that ensemble may lie at either end of it, the reference at the other."""
ENSEMBLE = (("tether.start_eccentricity", 0.0356, 1e-12), ("tether.payload_mass_kg", 4000.0, -1e-12),
            ("tether.tether_length_km", 62.2, 1e-12))
"""Members: one parameter of the demo scaled by (1 + relative size) each."""
PINNED = json.loads((Path(__file__).resolve().parents[1] / "fixtures" / "pinned" / "adaptive.json").read_text())
pytestmark = pytest.mark.slow  # two runs of the demo with step control


def same(pinned, now) -> bool:
    """Equal to the bit (JSON keeps a float's shortest repr); NaN equals NaN."""
    if isinstance(pinned, float) and isinstance(now, float) and math.isnan(pinned):
        return math.isnan(now)
    return type(pinned) is type(now) and pinned == now


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory, built_fmu) -> dict:
    for name in ("tether", "tps", "radiation"):
        built_fmu(name)
    summary_file = tmp_path_factory.mktemp("adaptive") / "summary.json"
    done = run_cli("run", REPO_ROOT / PINNED["scenario"], "--no-record", "-q", "--summary-json", summary_file)
    assert done.returncode == 0, done.stderr
    return json.loads(summary_file.read_text())


def meets_the_figures(adaptive: dict) -> None:
    outputs, statistics = adaptive["outputs"], adaptive["statistics"]
    peak, load = (outputs[key] / REFERENCE_0_5_S[key] - 1
                  for key in ("tps.peak_heat_flux_W_per_m2", "tps.heat_load_J_per_m2"))
    assert abs(peak) <= 1e-3 and abs(load) <= 5e-3, (peak, load)
    assert abs(statistics["sim_end_s"] - REFERENCE_0_5_S["sim_end_s"]) <= END_OF_ENTRY_FLOOR_S
    assert abs(outputs["tether.rlv_perigee_altitude_km"] - REFERENCE_0_5_S["tether.rlv_perigee_altitude_km"]) <= 0.01
    assert statistics["steps"] <= FIXED_2_S_STEPS / 5 and statistics["steps_rejected"] > 0
    assert adaptive["status"] == "stopped" and adaptive["message"].startswith("tether.entry_complete became true")


def test_the_adaptive_demo_meets_the_figures_of_the_fixed_half_second_run(adaptive):
    meets_the_figures(adaptive)
    assert abs(adaptive["statistics"]["sim_end_s"] - REFERENCE_0_5_S["sim_end_s"]) <= 1.0  # the same parameters


def _member(parameter: str, value: float, relative: float, folder: Path) -> dict:
    summary_file = folder / f"{parameter}.json"
    done = run_cli("run", REPO_ROOT / PINNED["scenario"], "--no-record", "-q", "--summary-json", summary_file,
                   "--set", f"{parameter}={value * (1.0 + relative)!r}")
    assert done.returncode == 0, done.stderr
    return json.loads(summary_file.read_text())


@pytest.mark.slow
def test_the_figures_hold_over_a_perturbation_ensemble(tmp_path, built_fmu):
    """Perturbed by 1e-12 the demo's end of entry moves by tens of seconds (docs/sensitivity.md), so the steps
    fall elsewhere against every perigee pass: each member still meets every figure."""
    from concurrent.futures import ThreadPoolExecutor

    for name in ("tether", "tps", "radiation"):
        built_fmu(name)
    with ThreadPoolExecutor(max_workers=2) as pool:
        members = list(pool.map(lambda m: _member(*m, tmp_path), ENSEMBLE))
    ends = {m["statistics"]["sim_end_s"] for m in members}
    assert len(ends) == len(ENSEMBLE)  # the perturbations do move the run
    for member in members:
        meets_the_figures(member)


def test_the_adaptive_demo_results_are_unchanged(adaptive):
    statistics = adaptive["statistics"]
    assert (adaptive["status"], adaptive["message"]) == (PINNED["status"], PINNED["message"])
    assert (statistics["steps"], statistics["steps_rejected"], statistics["sim_end_s"]) == (
        PINNED["steps"], PINNED["steps_rejected"], PINNED["sim_end_s"])
    changed = {key: (value, adaptive["outputs"].get(key)) for key, value in PINNED["outputs"].items()
               if not same(value, adaptive["outputs"].get(key))}
    assert not changed, f"outputs changed (pinned, now): {changed}"


def test_the_adaptive_demo_gives_the_same_numbers_with_its_fmus_in_workers(tmp_path, built_fmu, adaptive):
    """The default hosting ("auto") runs these built-in FMUs in the master's process; in workers (isolation =
    "process": with rollback each worker saves on the step's write and the states stay in it) the same accepted
    steps, rejections and values, to the bit."""
    assert {fmu["hosting"] for fmu in adaptive["fmus"].values()} == {"none"}
    for name in ("tether", "tps", "radiation"):
        built_fmu(name)
    summary_file = tmp_path / "summary.json"
    done = run_cli("run", REPO_ROOT / PINNED["scenario"], "--no-record", "-q", "--summary-json", summary_file,
                   "--set", "simulation.isolation=process")
    assert done.returncode == 0, done.stderr
    isolated = json.loads(summary_file.read_text())
    assert {fmu["hosting"] for fmu in isolated["fmus"].values()} == {"process"}
    test_the_adaptive_demo_results_are_unchanged(isolated)
