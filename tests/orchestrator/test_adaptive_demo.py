"""The demo with step control (scenarios/rlv_release_entry_adaptive.toml) against a fixed 0.5 s reference.

The reference figures are those of ``spacecosim run scenarios/rlv_release_entry.toml --set simulation.step=0.5``
(fixed steps of 0.5 s, 203 460 steps, computed once with the code of this commit and written below; the fixed
2 s demo's own results are pinned bit for bit in test_pinned_results.py, so a change of the physics shows
there). Issue 14's bounds: peak stagnation heat flux within 0.1 %, heat load within 0.5 %, end of entry within
1 s (the reference stops at the end of the 0.5 s step in which the flag rose: its end is known to 0.5 s), RLV
perigee within 0.01 km, and at most a fifth of the fixed 2 s demo's 50 865 macro steps. The adaptive run's
own results are pinned too (tests/fixtures/pinned/adaptive.json, exact): step control changes no number
between refactors either.

One subprocess run (built physics FMUs never load in the pytest process, tests/helpers.py).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_cli

REFERENCE_0_5_S = {"tps.peak_heat_flux_W_per_m2": 719432.8302556342, "tps.heat_load_J_per_m2": 1108457380.5025344,
                   "tether.rlv_perigee_altitude_km": 105.91987883287669, "sim_end_s": 101730.0}
FIXED_2_S_STEPS = 50865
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


def test_the_adaptive_demo_meets_the_figures_of_the_fixed_half_second_run(adaptive):
    outputs, statistics = adaptive["outputs"], adaptive["statistics"]
    peak, load = (outputs[key] / REFERENCE_0_5_S[key] - 1
                  for key in ("tps.peak_heat_flux_W_per_m2", "tps.heat_load_J_per_m2"))
    assert abs(peak) <= 1e-3 and abs(load) <= 5e-3, (peak, load)
    assert abs(statistics["sim_end_s"] - REFERENCE_0_5_S["sim_end_s"]) <= 1.0
    assert abs(outputs["tether.rlv_perigee_altitude_km"] - REFERENCE_0_5_S["tether.rlv_perigee_altitude_km"]) <= 0.01
    assert statistics["steps"] <= FIXED_2_S_STEPS / 5 and statistics["steps_rejected"] > 0
    assert adaptive["status"] == "stopped" and adaptive["message"].startswith("tether.entry_complete became true")


def test_the_adaptive_demo_results_are_unchanged(adaptive):
    statistics = adaptive["statistics"]
    assert (adaptive["status"], adaptive["message"]) == (PINNED["status"], PINNED["message"])
    assert (statistics["steps"], statistics["steps_rejected"], statistics["sim_end_s"]) == (
        PINNED["steps"], PINNED["steps_rejected"], PINNED["sim_end_s"])
    changed = {key: (value, adaptive["outputs"].get(key)) for key, value in PINNED["outputs"].items()
               if not same(value, adaptive["outputs"].get(key))}
    assert not changed, f"outputs changed (pinned, now): {changed}"


def test_the_adaptive_demo_gives_the_same_numbers_with_its_fmus_in_the_master(tmp_path, built_fmu):
    """With rollback the isolated workers save on the step's write and the states stay in the workers; in the
    master's process (isolation = "none") the same accepted steps, rejections and values, to the bit."""
    for name in ("tether", "tps", "radiation"):
        built_fmu(name)
    summary_file = tmp_path / "summary.json"
    done = run_cli("run", REPO_ROOT / PINNED["scenario"], "--no-record", "-q", "--summary-json", summary_file,
                   "--set", "simulation.isolation=none")
    assert done.returncode == 0, done.stderr
    inline = json.loads(summary_file.read_text())
    test_the_adaptive_demo_results_are_unchanged(inline)
