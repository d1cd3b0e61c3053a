"""Property-based tests of bad input (issue 13): the scenario loader on mutated scenarios and the replay reader
on cut-short, bit-flipped and overwritten logs; and the edges of issue 21 (tests/fuzz/edges.py): FMUs and SSP
packages with bad members, damaged checkpoints, unwritable and colliding output paths, a tiny full file system
(a tmpfs, skipped where this machine cannot mount one). Any exception that is not the project's own error type
(``SpacecosimError``) fails, and so does a valid scenario that its run would fail on or a log read as intact
whose messages differ from those written (tests/fuzz/mutations.py).

Fixed seed (``derandomize``), no example database: the CI suite tries the same cases every time; the counts
come from ``SPACECOSIM_FUZZ_SCENARIOS``, ``SPACECOSIM_FUZZ_LOGS``, ``…_ARCHIVES``, ``…_CHECKPOINTS``,
``…_OUTPUTS`` and ``…_FULL_DISKS`` (``make fuzz`` runs many more with tests/fuzz/run_fuzz.py, which also
prints what it tried).
"""

from __future__ import annotations

import os

import pytest
from fuzz import edges
from fuzz.mutations import draw_damage, draw_scenario, load_outcome, make_logs, read_outcome
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.resolver import BuildingResolver

SCENARIOS = int(os.environ.get("SPACECOSIM_FUZZ_SCENARIOS", "2000"))
LOGS = int(os.environ.get("SPACECOSIM_FUZZ_LOGS", "400"))


def fuzz_settings(examples: int) -> settings:
    return settings(max_examples=examples, derandomize=True, database=None, deadline=None,
                    suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def resolver() -> BuildingResolver:
    return BuildingResolver()  # one for every case: the built-in FMUs a mutation names are checked once


def test_the_loader_answers_every_mutated_scenario_with_a_scenario_or_problems(linear_fmu, resolver):
    outcomes: dict[str, int] = {}

    @fuzz_settings(SCENARIOS)
    @given(st.data())
    def check(data):
        case = draw_scenario(data.draw, linear_fmu)
        outcome, detail = load_outcome(case, resolver)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        assert outcome != "crash", f"{case.kind}: {detail}\nfiles: {case.files}\noverrides: {case.overrides}"

    check()
    assert sum(outcomes.values()) >= SCENARIOS and outcomes.get("valid", 0) > 0 and outcomes.get("problems", 0) > 0


def test_the_reader_answers_every_damaged_log_without_a_traceback(tmp_path_factory, linear_fmu):
    logs = make_logs(tmp_path_factory.mktemp("fuzz-logs"), linear_fmu)
    outcomes: dict[str, int] = {}

    @fuzz_settings(LOGS)
    @given(st.data())
    def check(data):
        name, case = draw_damage(data.draw, logs)
        outcome, detail = read_outcome(case, logs[name][1])
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        assert outcome != "crash", f"{name} {case.kind}: {detail}"

    check()
    assert sum(outcomes.values()) >= LOGS and {"damaged", "cut short"} <= set(outcomes)


# ----------------------------------------------------------------------------------------------- issue 21's edges

ARCHIVES = int(os.environ.get("SPACECOSIM_FUZZ_ARCHIVES", "150"))
CHECKPOINTS = int(os.environ.get("SPACECOSIM_FUZZ_CHECKPOINTS", "300"))
OUTPUTS = int(os.environ.get("SPACECOSIM_FUZZ_OUTPUTS", "300"))
FULL_DISKS = int(os.environ.get("SPACECOSIM_FUZZ_FULL_DISKS", "40"))


def _run(examples: int, draw_case, outcome_of) -> dict[str, int]:
    outcomes: dict[str, int] = {}

    @fuzz_settings(examples)
    @given(st.data())
    def check(data):
        case = draw_case(data.draw)
        outcome, detail = outcome_of(case)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        assert outcome != "crash", f"{case!r:.300}: {detail}"

    check()
    return outcomes


def test_fmus_with_bad_members_are_refused_by_name_or_read_intact(linear_fmu, resolver):
    good = linear_fmu.read_bytes()
    outcomes = _run(ARCHIVES, lambda draw: edges.draw_archive(draw, good),
                    lambda case: edges.archive_outcome(case, resolver))
    assert {"refused", "intact"} <= set(outcomes)


def test_ssp_packages_with_bad_members_are_refused_by_name_leaving_nothing_behind(linear_fmu):
    good = edges.make_package(linear_fmu)
    outcomes = _run(ARCHIVES, lambda draw: edges.draw_archive(draw, good), edges.package_outcome)
    assert {"refused", "imported"} <= set(outcomes)


def test_a_damaged_checkpoint_is_never_used(tmp_path_factory):
    data, written = edges.make_checkpoint_log(tmp_path_factory.mktemp("fuzz-checkpoints"))
    outcomes = _run(CHECKPOINTS, lambda draw: edges.draw_checkpoint_damage(draw, data),
                    lambda case: edges.checkpoint_outcome(case[0], written))
    assert {"last", "earlier", "refused"} <= set(outcomes)


def test_output_paths_are_problems_or_writable(tmpfs):
    try:
        read_only = tmpfs(64 * 1024, read_only=True)
    except pytest.skip.Exception:
        read_only = None  # the read-only atom then names a missing folder
    outcomes = _run(OUTPUTS, edges.draw_outputs, lambda case: edges.output_outcome(case, read_only))
    assert {"problems", "writable"} <= set(outcomes)


def test_a_tiny_full_file_system_ends_runs_with_the_write_error_and_a_readable_log(tmpfs):
    size = 256 * 1024
    mount = tmpfs(size)
    outcomes = _run(FULL_DISKS, lambda draw: edges.draw_full_disk(draw, size),
                    lambda case: edges.full_disk_outcome(case, mount))
    assert {"completed", "disk full"} <= set(outcomes)
