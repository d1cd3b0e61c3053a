"""``spacecosim sensitivity``: an ensemble with perturbed Real parameters, through the sweep engine.

The system is the purpose-built linear test FMU (tests/conftest.py ``linear_fmu``) with no input: x' = a·x, so
y(T) = x0·e^{aT} in closed form, and under the relative perturbations a(1 + ε·u_a), x0(1 + ε·u_x) (|u| ≤ 1)
|Δy| ≤ |y|·((1 + ε)·e^{ε|a|T} − 1) = |y|·ε·(1 + |a|·T) + O(ε²): the derivative bound the spreads are held to.
The FMU is exact over a step (x ← e^{ah}·x), so each member's y differs from the closed form only by the
rounding of its 20 steps. Real case processes (forked by the sweep engine), a real Dask ``LocalCluster``; the
pytest process loads the linear FMU only for the plain run that member 0 is compared with (tests/conftest.py).
"""

from __future__ import annotations

import contextlib
import fnmatch
import io
import json
import math
import signal
from pathlib import Path

import pytest
from helpers import REPO_ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cli import main, make_parser
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.studies import sensitivity as study
from orchestrator.sweep.engine import DaskRunner, LocalRunner

A_PER_S, X0, T_S, STEP_S = -0.8, 1.5, 2.0, 0.1
EPSILON = 1e-6  # large enough that the rounding of 20 steps (~1e-15 relative) is far below the spread
VARIED = ("lin.a_per_s", "lin.x0")
MEMBERS = 6

SCENARIO = f"""\
[simulation]
name = "lin-sensitivity"
stop = {T_S}
step = {STEP_S}
isolation = "none"

[fmus.lin]
fmu = "{{fmu}}"
parameters = {{{{ a_per_s = {A_PER_S}, x0 = {X0} }}}}
"""


@pytest.fixture(scope="module")
def scenario_path(tmp_path_factory, linear_fmu) -> Path:
    path = tmp_path_factory.mktemp("sensitivity") / "lin.toml"
    path.write_text(SCENARIO.format(fmu=linear_fmu))
    return path


def plan(path: Path, folder: Path, **options) -> study.SensitivityPlan:
    options = {"members": MEMBERS, "relative": EPSILON, "vary": VARIED, **options}
    return study.plan_sensitivity(path, output_dir=folder, **options)


@pytest.fixture(scope="module")
def ensemble(scenario_path, tmp_path_factory) -> study.SensitivityResult:
    """The ensemble, run once on 2 local workers."""
    folder = tmp_path_factory.mktemp("local")
    return study.run_sensitivity(plan(scenario_path, folder), LocalRunner(2), progress=False)


def closed_form(a_per_s: float, x0: float) -> float:
    return x0 * math.exp(a_per_s * T_S)


def test_the_spread_of_x_T_is_bounded_by_its_closed_form_derivative(ensemble):
    assert ensemble.ok == MEMBERS and not ensemble.failures
    y0 = closed_form(A_PER_S, X0)
    rounding = 1e-13 * abs(y0)  # 20 steps of about one rounding each, twice (member and nominal), with room
    spread = ensemble.spread("lin.y")
    assert spread.nominal == pytest.approx(y0, rel=1e-13)
    # every member's Δ is the closed form's Δ at its own a and x0 (second order included)
    for member, result in zip(ensemble.members[1:], ensemble.results[1:], strict=True):
        expected = closed_form(member.overrides["lin.a_per_s"], member.overrides["lin.x0"]) - y0
        assert abs((result.outputs["lin.y"] - spread.nominal) - expected) <= rounding
        assert set(member.overrides) == set(VARIED)
    bound = abs(y0) * ((1 + EPSILON) * math.exp(EPSILON * abs(A_PER_S) * T_S) - 1)  # |u| ≤ 1
    first_order = abs(y0) * EPSILON * (1 + abs(A_PER_S) * T_S)
    assert bound == pytest.approx(first_order, rel=1e-5)
    assert 0 < spread.max_abs_delta <= bound + rounding
    assert 0 < spread.std <= spread.max_abs_delta
    assert spread.min <= spread.nominal <= spread.max
    assert spread.relative_spread == pytest.approx(spread.max_abs_delta / abs(y0), rel=1e-12)
    assert spread.amplification <= 1 + abs(A_PER_S) * T_S + 1e-6
    # the step count, the end time and the status do not depend on a and x0
    for key in ("lin.steps", "lin.t_end_s", study.RUN_END, study.RUN_STEPS, study.RUN_STATUS):
        assert ensemble.spread(key).identical, key
    assert ensemble.spread(study.RUN_STATUS).kind == "value"


def test_member_0_equals_a_plain_run_bit_for_bit(ensemble, scenario_path):
    plain = run_scenario(load_scenario(scenario_path), record=False, progress=False)
    member0 = ensemble.results[0]
    assert ensemble.members[0].overrides == {}
    assert member0.outputs == plain.outputs  # == on floats: the same bits (no NaN here)
    assert (member0.sim_end_s, member0.steps) == (plain.sim_end_s, plain.steps)
    assert {s.key: s.nominal for s in ensemble.spreads if s.key in plain.outputs} == plain.outputs


def test_the_seed_makes_the_draws_reproducible_and_member_k_independent_of_n():
    parameters = [study.Parameter("f.a", 2.0), study.Parameter("f.b", -3.0)]
    first = study.draw_members(parameters, 5, 1e-12, seed=7)
    assert first == study.draw_members(parameters, 5, 1e-12, seed=7)
    assert first != study.draw_members(parameters, 5, 1e-12, seed=8)
    assert study.draw_members(parameters, 9, 1e-12, seed=7)[:5] == first  # a larger N keeps the first members
    for member in first[1:]:
        for p in parameters:
            u = member.u[p.key]
            assert -1 <= u <= 1 and member.overrides[p.key] == p.nominal + p.nominal * (1e-12 * u)


@pytest.mark.slow  # a Dask LocalCluster started and stopped: 3–5 s
def test_the_ensemble_on_a_dask_cluster_gives_the_local_results(ensemble, scenario_path, tmp_path, dask_cluster):
    on_dask = study.run_sensitivity(plan(scenario_path, tmp_path / "dask"), DaskRunner(dask_cluster), progress=False)
    assert on_dask.report.runner.startswith("Dask at tcp://") and on_dask.report.ran == MEMBERS
    assert [r.outputs for r in on_dask.results] == [r.outputs for r in ensemble.results]  # same seed, same bits
    assert on_dask.spreads == ensemble.spreads


def test_a_rerun_takes_the_members_from_the_case_cache(ensemble, scenario_path):
    folder = ensemble.report.results_path.parent
    again = study.run_sensitivity(plan(scenario_path, folder, members=MEMBERS + 1), LocalRunner(2), progress=False)
    assert (again.report.skipped, again.report.ran) == (MEMBERS, 1)  # only the new member ran
    assert [r.outputs for r in again.results[:MEMBERS]] == [r.outputs for r in ensemble.results]


def test_members_that_fail_are_reported_and_left_out_of_the_spreads(scenario_path, tmp_path):
    # The FMU raises in the step that ends at or after fail_raise_at_s: set to the stop time, member 0 fails in
    # its last step, a member whose u moves it later completes and one whose u moves it earlier fails too.
    terminate = signal.getsignal(signal.SIGTERM)
    try:
        code, stdout, stderr = run_main(["sensitivity", str(scenario_path), "-n", "5", "--relative", "1e-6",
                                         "--vary", "lin.x0", "--vary", "lin.fail_raise_at_s",
                                         "--set", f"lin.fail_raise_at_s={T_S}", "-o", str(tmp_path / "out"),
                                         "--json", str(tmp_path / "s.json"), "--workers", "2", "-q"])
    finally:
        signal.signal(signal.SIGTERM, terminate)
    result = json.loads((tmp_path / "s.json").read_text())
    runs = result["member_runs"]  # member 0 draws no u
    failed = [run["status"] == "failed" for run in runs]
    assert failed == [True] + [run["u"]["lin.fail_raise_at_s"] < 0 for run in runs[1:]], runs
    assert 1 < sum(failed) < 5
    assert code == 1 and "failed member-0000: " in stdout and "Traceback" not in stderr
    spread = result["spreads"]["lin.y"]
    assert spread["members"] == 5 - sum(failed) and spread["nominal"] is None and spread["max_abs_delta"] is None
    assert spread["min"] <= spread["max"]  # over the members that completed


def test_which_parameters_are_perturbed_in_the_demo():
    chosen = {p.key for p in study.perturbable(load_scenario(REPO_ROOT / "scenarios" / "rlv_release_entry.toml"))}
    # Real parameters with non-zero values, given in the scenario or the model's defaults
    assert {"tether.payload_mass_kg", "tether.rlv_mass_kg", "tps.emissivity", "radiation.spe_onset_day"} <= chosen
    never = {"tether.scheme", "tether.epoch_utc",  # String
             "tether.rlv_atmospheric_entry",  # Boolean
             "tps.flights",  # Integer
             "tether.damping_ratio", "tether.deployment_rate_per_s",  # Real, but 0
             "tps.altitude_km", "tps.speed_m_per_s"}  # inputs
    assert not never & chosen


def test_spreads_of_values_that_are_not_numbers_say_whether_they_stay_the_same():
    same = study.spread_of("f.s", "", ["EA", "EA", "EA"], "EA", 1e-12)
    assert same.kind == "value" and same.identical and same.values == [("EA", 3)]
    differs = study.spread_of("f.b", "", [True, True, False], True, 1e-12)
    assert not differs.identical and differs.values == [(True, 2), (False, 1)]
    nonfinite = study.spread_of("f.x", "", [1.0, math.inf], 1.0, 1e-12)
    assert nonfinite.nonfinite == 1 and nonfinite.std is None and not nonfinite.identical
    zero = study.spread_of("f.z", "", [0.0, 1e-20, -1e-20], 0.0, 1e-12)
    assert zero.max_abs_delta == 1e-20 and zero.relative_spread is None  # no relative spread about 0
    assert not study.spread_of("f.z", "", [0.0, -0.0], 0.0, 1e-12).identical  # bit for bit: −0.0 is not 0.0


def test_the_command_writes_the_table_and_both_jsons(scenario_path, tmp_path):
    terminate = signal.getsignal(signal.SIGTERM)  # the command handles SIGTERM as Ctrl-C: put ours back after
    try:
        code, stdout, stderr = run_main(["sensitivity", str(scenario_path), "-n", "3", "--relative", "1e-9",
                                         "--vary", "lin.*", "-o", str(tmp_path / "out"), "--json",
                                         str(tmp_path / "s.json"), "--summary-json", str(tmp_path / "m.json"),
                                         "--workers", "2", "-q"])
    finally:
        signal.signal(signal.SIGTERM, terminate)
    assert code == 0, stderr
    assert "3 member(s): 3 ok, 0 failed" in stdout and "\nlin.y " in stdout
    spreads = json.loads((tmp_path / "s.json").read_text())
    members = json.loads((tmp_path / "m.json").read_text())["members"]
    assert spreads["members"] == 3 and spreads["relative"] == 1e-9
    assert spreads["spreads"]["lin.y"]["nominal"] == members[0]["outputs"]["lin.y"]
    assert spreads["spreads"]["lin.y"]["max"] == max(m["outputs"]["lin.y"] for m in members)
    varied = {p["key"] for p in spreads["parameters"]}
    assert "lin.a_per_s" in varied and "lin.burn_cpu_s" not in varied  # 0 by default: never perturbed


# ----------------------------------------------------------------------------------------------- bad input

PERTURBABLE = ("lin.a_per_s", "lin.b_per_s", "lin.x0", "lin.fail_raise_at_s", "lin.fail_discard_at_s",
               "lin.fail_segfault_at_s", "lin.fail_exit_at_s", "lin.fail_hang_at_s")  # Real, non-zero
NO_DIGITS = st.text(st.characters(blacklist_categories=("Nd", "No", "Nl", "Cs")), max_size=12)
OPTION_TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"), max_size=12)
BAD = {
    "-n": st.one_of(st.integers(max_value=1).map(str), st.integers(min_value=10_001).map(str), NO_DIGITS,
                    st.floats(allow_nan=False).map(repr)),
    "--relative": st.one_of(st.floats(max_value=2.0**-53).map(repr), st.floats(min_value=1.0).map(repr), NO_DIGITS,
                            st.sampled_from(["nan", "inf", "-inf", "0", "1"])),
    "--seed": st.one_of(st.integers(max_value=-1).map(str), NO_DIGITS),
    "--vary": st.one_of(st.sampled_from(["lin.burn_cpu_s", "lin.y", "lin.u", "lin.nope", "lin", "other.x0", "x*"]),
                        OPTION_TEXT.filter(lambda t: not any(fnmatch.fnmatchcase(k, t.strip()) for k in PERTURBABLE))),
    "--set": st.sampled_from(["lin.a_per_s=abc", "lin.nope=1", "nofmu.x=1", "novalue", "simulation.step=-1"]),
    "scenario": st.sampled_from(["missing", "broken"]),
}
GOOD = {
    "-n": st.integers(2, 50).map(str),
    "--relative": st.floats(2.0**-52, 0.5).map(repr),
    "--seed": st.integers(0, 2**70).map(str),
    "--vary": st.sampled_from(PERTURBABLE + ("lin.*", "lin.fail_*")),
}


def run_main(argv: list[str], parser=None) -> tuple[int, str, str]:
    """``spacecosim ARGV`` in this process (``cli.main``; with ``parser``, its handler on the arguments that
    parser parsed, the same minus building the parser, 50 ms a call): its exit code, stdout and stderr."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        try:
            if parser is None:
                code = main(argv)
            else:
                args = parser.parse_args(argv)
                code = args.handler(args)
        except SystemExit as stop:
            code = stop.code
    return code, stdout.getvalue(), stderr.getvalue()


def test_the_command_reports_bad_options_together(scenario_path, tmp_path):
    code, _, stderr = run_main(["sensitivity", str(scenario_path), "-n", "0", "--relative", "big", "--seed", "x",
                             "--vary", "lin.burn_cpu_s", "-o", str(tmp_path / "never")])
    assert code == 2 and "Traceback" not in stderr
    assert stderr.startswith("spacecosim sensitivity: error: 4 problems in the sensitivity analysis:")
    for text in ("-n: expected a whole number", "--relative: expected a number, got 'big'",
                 "--seed: expected a whole number", "--vary lin.burn_cpu_s: lin.burn_cpu_s cannot be perturbed: "
                 "its value is 0"):
        assert text in stderr


def test_bad_input_is_one_clear_error_with_exit_code_2(scenario_path, tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text(scenario_path.read_text().replace("x0 = 1.5", 'x0 = "one"') + "\n[simulation.nope]\n")
    files = {"missing": tmp_path / "missing.toml", "broken": broken}
    output = tmp_path / "never"
    parser = make_parser("sensitivity")

    @settings(max_examples=150, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def check(data):
        bad = data.draw(st.lists(st.sampled_from(sorted(BAD)), min_size=1, max_size=3, unique=True), label="bad")
        values = {option: data.draw(BAD[option] if option in bad else GOOD.get(option, st.none()), label=option)
                  for option in ("-n", "--relative", "--seed", "--vary", "--set", "scenario")}
        path = files[values["scenario"]] if values["scenario"] else scenario_path
        argv = ["sensitivity", str(path), "-o", str(output), "-q", f"--members={values['-n']}",
                f"--relative={values['--relative']}", f"--seed={values['--seed']}", f"--vary={values['--vary']}"]
        if values["--set"]:
            argv.append(f"--set={values['--set']}")
        code, _, stderr = run_main(argv, parser)
        assert code == 2, (argv, stderr)
        assert "Traceback" not in stderr and stderr.startswith("spacecosim sensitivity: error: "), stderr
        assert stderr.count("spacecosim sensitivity: error:") == 1
        loaded = "scenario" not in bad and "--set" not in bad  # a scenario that loaded: --vary was checked too
        named = {"-n": "(command line): -n:", "--relative": "(command line): --relative:",
                 "--seed": "(command line): --seed:", "--vary": "(command line): --vary ",
                 "--set": "(command line): --set ", "scenario": str(path)}
        for option in bad:
            checked = {"--vary": loaded, "--set": "scenario" not in bad or values["--set"] == "novalue"}
            if checked.get(option, True):  # names and values are checked against a scenario that loads
                assert named[option] in stderr, (option, argv, stderr)
        assert not output.exists()  # nothing ran, nothing was written

    check()
