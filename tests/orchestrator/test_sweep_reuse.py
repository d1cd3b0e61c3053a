"""Case processes reused from case to case (orchestrator/sweep/child.py): a process that ran a case of the
built-in FMUs well runs the next case of the same FMU files, with the numbers of a fresh process; any other
case, a changed FMU file, or a case that did not end well gets a fresh process.

The numbers compared are the pins of tests/fixtures/pinned/summaries.json (``spacecosim run`` of the shipped
scenarios in a process of their own, by the code of commit 011e908): each pinned case runs here second, in the
process that ran another case before it. The pytest process only hands cases to case processes (it never loads
an FMU itself).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest
from helpers import REPO_ROOT

from orchestrator.outcome import Status
from orchestrator.scenario import load_scenario
from orchestrator.sweep.cases import Case
from orchestrator.sweep.child import CaseTask, end_idle_case_processes, run_in_child
from orchestrator.sweep.engine import LocalRunner, run_sweep
from orchestrator.sweep.plan import make_plan

PINNED = json.loads((REPO_ROOT / "tests" / "fixtures" / "pinned" / "summaries.json").read_text())

pytestmark = pytest.mark.slow  # real sweeps: a fork server and its case processes (2–6 s each)


def _same(recorded, now) -> bool:
    if isinstance(recorded, float) and isinstance(now, float) and math.isnan(recorded):
        return math.isnan(now)
    return type(recorded) is type(now) and recorded == now


def assert_pinned_outputs(pinned: dict, outputs: dict) -> None:
    changed = {k: (v, outputs.get(k)) for k, v in pinned["outputs"].items() if not _same(v, outputs.get(k))}
    assert not changed, f"outputs changed in a reused process (pinned, now): {changed}"


def _case(pin: str, case_id: str) -> Case:
    """The pinned case's ``--set`` items as a case (each a number where it reads as one: the pins set Reals and
    the tether's scheme)."""
    def value(text: str) -> float | str:
        try:
            return float(text)
        except ValueError:
            return text

    return Case(case_id, {key: value(text) for key, text in (item.split("=", 1) for item in PINNED[pin]["set"])})


@pytest.mark.parametrize(("first", "second"), [("table1_row1_eaed", "table1_case"),
                                               ("table1_case", "table1_row1_eaed")])
def test_a_reused_process_gives_the_pinned_numbers_of_a_fresh_one(tmp_path, built_fmu, first, second):
    built_fmu("tether")
    plan = make_plan(REPO_ROOT / PINNED[second]["scenario"], cases=[_case(first, "first"), _case(second, "second")],
                     output_dir=tmp_path, record=False)
    report = run_sweep(plan, LocalRunner(1), progress=False)
    earlier, result = report.results
    assert earlier.ok and result.ok, (earlier.error, result.error)
    assert earlier.pid == result.pid  # the second case ran in the first one's process
    pinned = PINNED[second]
    assert (str(result.status), result.steps, result.sim_end_s) == (pinned["status"], pinned["steps"],
                                                                    pinned["sim_end_s"])
    assert_pinned_outputs(pinned, result.outputs)


def test_the_helio_and_radiation_fmus_in_a_reused_process_give_the_pinned_numbers(tmp_path, built_fmu):
    for name in ("helio", "radiation"):
        built_fmu(name)
    plan = make_plan(REPO_ROOT / "scenarios" / "eve2010.toml", cases=[Case("early", {"radiation.spe_onset_day": 60.0}),
                                                                      Case("pinned", {})],
                     output_dir=tmp_path, record=True)  # with logs: the extracted FMUs kept, the logs apart
    report = run_sweep(plan, LocalRunner(1), progress=False)
    early, result = report.results
    assert early.ok and result.ok and early.pid == result.pid
    assert early.log_path != result.log_path and all(Path(r.log_path).stat().st_size > 0 for r in report.results)
    pinned = PINNED["eve2010"]
    assert (result.steps, result.sim_end_s) == (pinned["steps"], pinned["sim_end_s"])
    assert_pinned_outputs(pinned, result.outputs)
    assert early.outputs != result.outputs  # the overrides reached the second case: another SPE, another dose


def test_a_changed_fmu_file_a_failed_case_and_the_runners_end_each_end_the_process(tmp_path, linear_fmu):
    fmu = tmp_path / "lin.fmu"
    shutil.copy(linear_fmu, fmu)
    path = tmp_path / "lin.toml"
    path.write_text(f'[simulation]\nname = "lin"\nstop = 0.05\nstep = 0.01\n[fmus.lin]\nfmu = "{fmu}"\n'
                    'parameters = { a_per_s = -1.0, x0 = 1.0 }\n')
    scenario = load_scenario(path)
    try:
        first = run_in_child(CaseTask("1", scenario, None))
        second = run_in_child(CaseTask("2", scenario, None))
        assert first.status == second.status == Status.COMPLETED and first.pid == second.pid
        os.utime(fmu, ns=(os.stat(fmu).st_atime_ns, os.stat(fmu).st_mtime_ns + 1_000_000_000))  # "rebuilt"
        rebuilt = run_in_child(CaseTask("3", load_scenario(path), None))
        assert rebuilt.status == Status.COMPLETED and rebuilt.pid != second.pid
        # a case that fails (its FMU raises in a step) leaves its process, which ends
        bad = run_in_child(CaseTask("4", load_scenario(path, {"lin.fail_raise_at_s": 0.02}), None))
        assert bad.status == Status.FAILED and bad.pid == rebuilt.pid
        after = run_in_child(CaseTask("5", load_scenario(path), None))
        assert after.status == Status.COMPLETED and after.pid != bad.pid
        assert _gone(bad.pid)
    finally:
        end_idle_case_processes()
    assert _gone(after.pid)  # the idle process ended with the runner's end


def _gone(pid: int) -> bool:
    """The process has ended (a zombie not yet reaped by its parent, the fork server, counts as ended)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True


def test_which_case_processes_are_watched_and_reused_follows_the_hosting_plan(built_fmu, linear_fmu, tmp_path):
    """One hosting plan (orchestrator/hosting.py) decides both: the built-in FMUs under the default "auto" run
    in the case's own process, so it is watched (killed after the sweep ends: a hang there never sees SIGTERM)
    and reused; a path-given FMU runs in a worker (neither), and in the process (``isolation = "none"``) it is
    watched and not reused. (The watch once asked for ``isolation = "none"`` literally and missed "auto".)"""
    from orchestrator.sweep.child import _hosts_fmus, hosting_of, reusable

    for name in ("helio", "radiation"):
        built_fmu(name)
    builtin = hosting_of(load_scenario(REPO_ROOT / "scenarios" / "eve2010.toml"))
    assert (_hosts_fmus(builtin), reusable(builtin)) == (True, True)
    path = tmp_path / "lin.toml"
    path.write_text(f'[simulation]\nname = "lin"\nstop = 0.05\nstep = 0.01\n[fmus.lin]\nfmu = "{linear_fmu}"\n')
    in_worker = hosting_of(load_scenario(path))
    assert (_hosts_fmus(in_worker), reusable(in_worker)) == (False, True)
    inline = hosting_of(load_scenario(path, {"simulation.isolation": "none"}))
    assert (_hosts_fmus(inline), reusable(inline)) == (True, False)
    assert (_hosts_fmus(None), reusable(None)) == (True, False)  # not known: watched, not reused
