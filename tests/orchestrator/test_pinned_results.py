"""The shipped scenarios' results, pinned: a refactor changes no number.

``tests/fixtures/pinned/summaries.json`` holds, per case, the status, stop message, step count, end time and the
last value of every output of ``spacecosim run SCENARIO --no-record --summary-json FILE [--set ...]`` as computed
by the code of commit 011e908 (before the issue-11 refactor). The comparison is exact (JSON keeps a float's
shortest repr, which round-trips bit for bit). The independent checks of these numbers against the notes are in
tests/physics (Table 1, the dose figures) and tests/orchestrator/test_table1.py; this test only guards stability.

Each case runs in its own subprocess: built physics FMUs never load in the pytest process (tests/helpers.py);
once for the whole test run (``run_summary``, tests/conftest.py: the SSP round trips read the same runs).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import REPO_ROOT

PINNED = json.loads((Path(__file__).resolve().parents[1] / "fixtures" / "pinned" / "summaries.json").read_text())
pytestmark = pytest.mark.slow  # each case runs a shipped scenario in full (the demo: 50 865 steps)


def _same(recorded, now) -> bool:
    if isinstance(recorded, float) and isinstance(now, float) and math.isnan(recorded):
        return math.isnan(now)
    return type(recorded) is type(now) and recorded == now


@pytest.mark.parametrize("case", sorted(PINNED))
def test_shipped_scenario_results_are_unchanged(case, run_summary, built_fmu):
    for name in ("tether", "tps", "radiation", "helio"):
        built_fmu(name)
    pinned = PINNED[case]
    done = run_summary(REPO_ROOT / pinned["scenario"], *pinned["set"])  # one run for every test that reads it
    assert done.returncode == 0, done.stderr
    summary = done.summary
    assert (summary["status"], summary["message"]) == (pinned["status"], pinned["message"])
    assert summary["statistics"]["steps"] == pinned["steps"]
    assert summary["statistics"]["sim_end_s"] == pinned["sim_end_s"]
    assert sorted(summary["outputs"]) == sorted(pinned["outputs"])
    changed = {key: (value, summary["outputs"][key]) for key, value in pinned["outputs"].items()
               if not _same(value, summary["outputs"][key])}
    assert not changed, f"outputs changed (pinned, now): {changed}"
