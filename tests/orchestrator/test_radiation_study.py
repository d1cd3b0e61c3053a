"""spacecosim radiation-study on a coarse onset grid: the note's qualitative result, consistent figures, outputs,
resume, and the calibrated set's EVE figure (and that the shipped include is the generator's output for the
co-simulated trajectory)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest
from helpers import REPO_ROOT, run_cli

pytestmark = pytest.mark.slow  # the study's 35 runs (every 30 days, both missions): 50 s of CPU

INCLUDE = REPO_ROOT / "scenarios" / "include" / "radiation_note_calibrated.toml"
LIMITS = ("mission", "bfo_30day", "bfo_annual", "career")


@pytest.fixture(scope="module")
def public(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    done = run_cli("radiation-study", "--every-days", "30", "-o", folder / "logs", "--plot", folder / "study.png",
                   "--csv", folder / "onsets.csv", "--json", "--workers", "2")
    assert done.returncode == 0, done.stderr
    return folder, json.loads(done.stdout), done.stderr


def test_reproduces_the_notes_qualitative_result(public):
    _, result, _ = public
    eve, eme = result["missions"]["eve2010"], result["missions"]["eme2006"]
    assert eme["worst"]["spe_rem"] > eve["worst"]["spe_rem"]  # EME worse for an SPE
    assert eve["worst"]["total_rem"] < eme["worst"]["total_rem"]  # EVE better overall
    assert result["comparison"] == {**result["comparison"], "eme_worse_for_an_spe": True, "eve_better_overall": True}
    assert 100 <= eve["worst"]["onset_day"] <= 140  # near the Venus flyby, day 122.8
    assert eve["scale_factor_r_min"] == pytest.approx(1.9, abs=0.1)
    assert eme["scale_factor_r_min"] == pytest.approx(2.6, abs=0.15)
    assert eve["r_min_day"] == pytest.approx(122.8, abs=0.5)


def test_figures_are_consistent(public):
    _, result, _ = public
    for mission in result["missions"].values():
        assert mission["onsets_failed"] == []
        gcr, worst = mission["gcr_only"], mission["worst"]
        assert gcr["spe_rem"] == 0.0 and gcr["total_rem"] == gcr["gcr_rem"]
        assert worst["total_rem"] == pytest.approx(gcr["total_rem"] + worst["spe_rem"], rel=1e-6)
        assert worst["gcr_rem"] == pytest.approx(gcr["total_rem"], rel=1e-12)  # GCR does not depend on the SPE
        assert mission["limits_rem"] == pytest.approx({"mission": 50, "bfo_30day": 25, "bfo_annual": 50,
                                                       "career": 100})
        for case in (gcr, worst):
            assert set(case["limits"]) == set(LIMITS)
            for entry in case["limits"].values():
                assert entry["margin_rem"] == pytest.approx(entry["limit_rem"] - entry["dose_rem"], abs=1e-9)
                assert entry["exceeded"] == (entry["margin_rem"] < 0)
                assert entry["excess_rem"] == pytest.approx(max(0.0, -entry["margin_rem"]))
        assert worst["limits"]["mission"]["dose_rem"] == worst["total_rem"]
        assert 1.0 <= worst["scale_factor_at_onset"] <= mission["scale_factor_r_min"] + 1e-9
        assert 0.0 <= worst["activity_index_at_onset"] <= 1.0


def test_outputs_and_json_keys(public):
    folder, result, _ = public
    assert set(result) >= {"parameter_set", "every_days", "missions", "comparison", "wall_time_s", "plot", "csv"}
    assert set(result["missions"]["eve2010"]) >= {"label", "scenario", "onsets_run", "onsets_failed", "limits_rem",
                                                  "r_min_au", "r_min_day", "scale_factor_r_min", "gcr_only", "worst"}
    assert set(result["missions"]["eve2010"]["worst"]) == {"onset_day", "total_rem", "gcr_rem", "spe_rem",
                                                           "scale_factor_at_onset", "activity_index_at_onset",
                                                           "limits"}
    png = (folder / "study.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 20_000
    with open(folder / "onsets.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["onset_day"] for r in rows if r["mission"] == "eve2010"] == [str(d) for d in range(0, 383, 30)]
    assert len([r for r in rows if r["mission"] == "eme2006"]) == len(range(0, 580, 30))
    assert {r["status"] for r in rows} == {"completed"}
    assert not list((folder / "logs" / "public" / "eve2010" / "onsets").glob("*.mcap"))  # --record not given
    assert (folder / "logs" / "public" / "eve2010" / "gcr-only" / "gcr-only.mcap").is_file()


def test_second_call_resumes_and_prints_the_table(public):
    folder, result, _ = public
    done = run_cli("radiation-study", "--every-days", "30", "-o", folder / "logs", "-q")
    assert done.returncode == 0, done.stderr
    assert done.stdout.count(" 0 run in ") == 4, done.stdout  # two sweeps per mission, nothing run again
    for text in ("EVE 2010", "EME 2006", "worst onset, mission day", "GCR-only mission dose, rem",
                 "SPE scale factor (1/r_min)^2", "30-day BFO (25 rem)", "EME worse for an SPE"):
        assert text in done.stdout
    assert f"{result['missions']['eme2006']['worst']['total_rem']:.2f}" in done.stdout


def test_bad_options_are_clean_errors(tmp_path):
    done = run_cli("radiation-study", "--missions", "eve2010,jupiter", "-o", tmp_path)
    assert done.returncode == 1 and "unknown mission(s) jupiter" in done.stderr
    done = run_cli("radiation-study", "--every-days", "0", "-o", tmp_path)
    assert done.returncode == 1 and "--every-days" in done.stderr


def test_calibrated_set_gives_the_notes_eve_figure_and_the_shipped_include(tmp_path):
    done = run_cli("radiation-study", "--missions", "eve2010", "--every-days", "61", "--parameter-set",
                   "note-calibrated", "-o", tmp_path / "logs", "--json")  # onsets 0, 61, 122 (the worst), ...
    assert done.returncode == 0, done.stderr
    eve = json.loads(done.stdout)["missions"]["eve2010"]
    assert eve["worst"]["onset_day"] == 122
    assert eve["worst"]["limits"]["mission"]["excess_rem"] == pytest.approx(7.0, abs=1e-5)

    log = tmp_path / "logs" / "note-calibrated" / "eve2010" / "gcr-only" / "gcr-only.mcap"
    trajectory = tmp_path / "r.csv"
    assert run_cli("replay", "export", log, "--signals", "radiation.solar_distance_au", "-o",
                   trajectory).returncode == 0
    generated = subprocess.run(
        [sys.executable, "-m", "spacecosim_radiation", "--trajectory-csv", str(trajectory), "--epoch",
         "2010-08-01T21:18:00Z", "--onset-day", "worst"], capture_output=True, text=True, cwd=REPO_ROOT, timeout=120)
    assert generated.returncode == 0, generated.stderr
    shipped = INCLUDE.read_text().splitlines()
    ours = generated.stdout.splitlines()
    assert ours[:3] == shipped[:3]  # the onset chosen: day 122, the worst
    derivation = ours.index("# Derivation: D_ref = (mission_limit + excess - D_GCR) / u, u = shield transmission "
                            "x effective factor")
    assert ours[derivation:] == shipped[shipped.index(ours[derivation]):]
