"""``spacecosim target`` (issue 20): bracketing, the corrector, least squares, the cache, Dask, bad input.

Every run is a real case process of the sweep engine (the pytest process loads no FMU). The expectations come
from closed forms of the linear test FMU's co-simulation (x' = a·x + b·u, exact over a step with u held:
tests/fixtures/fmus/sc_test_linear.py) and, for Table 1, from the paper's printed eccentricities with a
tolerance derived from the documented Table 1 offsets (docs/tether.md).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO_ROOT, read_log_messages
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cli import main
from orchestrator.errors import UsageError
from orchestrator.resolver import BuildingResolver
from orchestrator.scenario import load_scenario
from orchestrator.targeting import TargetOptions, TargetStatus, make_problem, target, target_many
from orchestrator.targeting.evaluate import RunService

T_END_S, STEP_S = 1.0, 0.1  # 10 Jacobi steps

OSCILLATOR = """\
[simulation]
name = "osc"
stop = {stop}
step = {step}
algorithm = "jacobi"
isolation = "none"

[fmus.a]
fmu = "{fmu}"
parameters = {{ b_per_s = 1.0, x0 = 1.0 }}

[fmus.b]
fmu = "{fmu}"
parameters = {{ b_per_s = -1.0, x0 = 0.0 }}

[[connections]]
from = "b.y"
to = "a.u"

[[connections]]
from = "a.y"
to = "b.u"
"""

DECAY = """\
[simulation]
name = "decay"
stop = 1.0
step = 0.1
isolation = "none"

[fmus.lin]
fmu = "{fmu}"
parameters = {{ a_per_s = -1.0, x0 = 1.0 }}
"""


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory, linear_fmu) -> Path:
    """x1' = b1·x2, x2' = −x1 over two linear FMUs, Jacobi, 10 steps of 0.1 s."""
    path = tmp_path_factory.mktemp("target") / "osc.toml"
    path.write_text(OSCILLATOR.format(fmu=linear_fmu, stop=T_END_S, step=STEP_S))
    return path


@pytest.fixture(scope="module")
def decay(tmp_path_factory, linear_fmu) -> Path:
    """x' = −x from x0: y(1 s) = x0·e^{−1} exactly (the FMU's step is exact with u = 0)."""
    path = tmp_path_factory.mktemp("target") / "decay.toml"
    path.write_text(DECAY.format(fmu=linear_fmu))
    return path


def jacobi_map(b1: float, steps: int = round(T_END_S / STEP_S), h: float = STEP_S) -> np.ndarray:
    """The closed form of the oscillator's co-simulation: with a = 0 each FMU's step adds h·b·u, u held from the
    step's start (Jacobi), so x_{k+1} = S x_k with S = [[1, h·b1], [−h, 1]] and x(T) = S^N x(0)."""
    return np.linalg.matrix_power(np.array([[1.0, h * b1], [-h, 1.0]]), steps)


# ----------------------------------------------------------------------------------------------- one variable


def test_one_variable_brackets_the_closed_form_root_and_records_the_solution(tmp_path, decay):
    result = target(decay, ["lin.x0=0:3"], ["lin.y=0.5:1e-9"], output_dir=tmp_path, workers=2)
    assert result.status == TargetStatus.CONVERGED and result.converged
    assert result.values["lin.x0"] == pytest.approx(0.5 * math.e, abs=1e-8)  # y(1) = x0·e^{-1}: closed form
    assert abs(result.achieved["lin.y"] - 0.5) <= 1e-9
    assert [e.phase for e in result.evaluations[:9]] == ["scan"] * 9 and len(result.roots) == 1
    # the table has every evaluation, floats as repr; the solution's log is a real, finished MCAP log
    with open(result.evaluations_csv, newline="") as table:
        rows = list(csv.DictReader(table))
    assert len(rows) == result.runs and float(rows[-1]["lin.x0"]) == result.values["lin.x0"]
    messages = read_log_messages(Path(result.solution.log))
    last = [values for topic, _, values in messages if topic == "/lin"][-1]
    assert last["y"] == result.achieved["lin.y"]


def test_several_sign_changes_give_several_roots_and_the_one_nearest_the_start(tmp_path, oscillator):
    # a.y(T) as a function of a.b_per_s: [S(b1)^N (1, 0)]_0, whose roots the closed form gives (numpy)
    from scipy.optimize import brentq

    def closed(b1: float) -> float:
        return float((jacobi_map(b1) @ [1.0, 0.0])[0])

    grid = np.linspace(0.5, 30.0, 300)
    expected = [brentq(closed, lo, hi, xtol=1e-13) for lo, hi in zip(grid[:-1], grid[1:], strict=True)
                if closed(lo) * closed(hi) < 0]
    assert len(expected) == 2
    result = target(oscillator, ["a.b_per_s=0.5:30:25"], ["a.y=0:1e-9"], output_dir=tmp_path, workers=2)
    assert result.converged
    assert [r.status for r in result.roots] == ["converged", "converged"]
    assert [r.value for r in result.roots] == pytest.approx(expected, abs=1e-7)
    assert result.values["a.b_per_s"] == pytest.approx(expected[1], abs=1e-7)  # nearer the start, 25
    assert {e.bracket for e in result.evaluations if e.phase == "bracket"} == {1, 2}


def test_a_goal_out_of_reach_is_not_reachable_with_the_closest_point(tmp_path, decay):
    result = target(decay, {"lin.x0": (0.0, 1.0)}, {"lin.y": 0.5}, output_dir=tmp_path, workers=2, record=False)
    assert result.status == TargetStatus.UNREACHABLE and not result.converged and not result.status.success
    assert "not reachable within the bounds" in result.message
    assert result.values == {"lin.x0": 1.0} and result.on_bound() == {"lin.x0": "upper"}
    assert result.achieved["lin.y"] == pytest.approx(math.exp(-1.0), rel=1e-12)


# ----------------------------------------------------------------------------------------------- n variables


def test_two_variables_reach_the_state_the_closed_form_gives(tmp_path, oscillator):
    goal = np.array([0.3, -0.8])
    expected = np.linalg.solve(jacobi_map(1.0), goal)  # the initial state that reaches the goal at T
    result = target(oscillator, ["a.x0=-2:2", "b.x0=-2:2"], {"a.y": (0.3, 1e-9), "b.y": (-0.8, 1e-9)},
                    output_dir=tmp_path, workers=2, record=False)
    assert result.status == TargetStatus.CONVERGED, result.message
    assert [result.values["a.x0"], result.values["b.x0"]] == pytest.approx(expected, abs=1e-8)
    assert all(abs(result.achieved[k] - g) <= 1e-9 for k, g in zip(("a.y", "b.y"), goal, strict=True))
    phases = [e.phase for e in result.evaluations]
    assert phases[:3] == ["start", "jacobian", "jacobian"] and "dogbox" in result.method
    assert result.iterations[0].phase == "start" and all(e.phase != "jacobian" for e in result.iterations)


def test_more_goals_than_variables_is_a_least_squares_fit(tmp_path, oscillator):
    # one variable (a.x0, b.x0 = 0.5 fixed) for two goals: the least-squares closed form of the linear map
    matrix, goal, fixed = jacobi_map(1.0), np.array([0.3, -0.8]), 0.5
    column = matrix[:, 0]
    expected = column @ (goal - matrix[:, 1] * fixed) / (column @ column)
    result = target(oscillator, ["a.x0=-2:2"], ["a.y=0.3:1e-6", "b.y=-0.8:1e-6"], overrides={"b.x0": fixed},
                    output_dir=tmp_path, workers=2, record=False)
    assert result.status == TargetStatus.LEAST_SQUARES and result.status.success and not result.converged
    assert result.message.startswith("least squares")
    assert result.values["a.x0"] == pytest.approx(expected, abs=1e-7)


def test_the_corrector_stops_on_a_bound_when_the_goal_is_out_of_reach(tmp_path, oscillator):
    # the state (3, 3) needs |x(0)| = |S^-N (3, 3)| > 4, beyond the bounds ±2 (closed form)
    assert np.abs(np.linalg.solve(jacobi_map(1.0), [3.0, 3.0])).max() > 2.0
    result = target(oscillator, ["a.x0=-2:2", "b.x0=-2:2"], ["a.y=3:1e-6", "b.y=3:1e-6"], output_dir=tmp_path,
                    workers=2, record=False)
    assert result.status == TargetStatus.UNREACHABLE, result.message
    assert "not reachable within the bounds" in result.message and result.on_bound() == {"b.x0": "upper"}
    # the closest point: b.x0 on its bound, a.x0 the least-squares solution of the linear map with b.x0 = 2
    matrix = jacobi_map(1.0)
    column, rest = matrix[:, 0], np.array([3.0, 3.0]) - 2.0 * matrix[:, 1]
    assert result.values["a.x0"] == pytest.approx(column @ rest / (column @ column), abs=1e-6)


# ----------------------------------------------------------------------------------------------- cache, Dask


def test_a_rerun_resumes_from_the_cache(tmp_path, decay, monkeypatch):
    options = dict(vary=["lin.x0=0:3"], achieve=["lin.y=0.5:1e-9"], scan_points=5, workers=2, record=False)
    full = target(decay, output_dir=tmp_path / "a", **options)
    assert full.converged and full.runs_run == full.runs and full.runs_cached == 0
    again = target(decay, output_dir=tmp_path / "a", **options)
    assert (again.runs_run, again.runs_cached) == (0, full.runs) and again.values == full.values
    # the solution's run is always recorded: with logs asked for, the one run without a log runs again
    recorded = target(decay, output_dir=tmp_path / "a", **{**options, "record": True})
    assert (recorded.runs_run, recorded.runs_cached) == (1, full.runs) and recorded.values == full.values
    assert Path(recorded.solution.log).is_file() and not list((tmp_path / "a" / "runs").glob("*.mcap"))[1:]

    # Ctrl-C after the first batch (the scan): what ran is kept, the rerun runs only the rest
    real_run, calls = RunService.run, []

    def interrupted_at_second_batch(self, items):
        calls.append(len(items))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_run(self, items)

    monkeypatch.setattr(RunService, "run", interrupted_at_second_batch)
    cut = target(decay, output_dir=tmp_path / "b", **options)
    monkeypatch.setattr(RunService, "run", real_run)
    assert cut.status == TargetStatus.INTERRUPTED and not cut.converged and cut.runs_run == 5
    resumed = target(decay, output_dir=tmp_path / "b", **options)
    assert resumed.converged and resumed.values == full.values
    assert (resumed.runs_cached, resumed.runs_run) == (5, full.runs - 5)


@pytest.mark.slow  # a Dask LocalCluster started and stopped: 2–4 s
def test_on_a_dask_local_cluster_it_reaches_the_closed_form(tmp_path, oscillator, dask_cluster):
    expected = np.linalg.solve(jacobi_map(1.0), [0.3, -0.8])
    result = target(oscillator, ["a.x0=-2:2", "b.x0=-2:2"], ["a.y=0.3:1e-9", "b.y=-0.8:1e-9"], record=False,
                    output_dir=tmp_path, scheduler=dask_cluster)
    assert result.runner.startswith("Dask") and result.runs_run == result.runs
    assert result.status == TargetStatus.CONVERGED
    assert [result.values["a.x0"], result.values["b.x0"]] == pytest.approx(expected, abs=1e-8)


# ----------------------------------------------------------------------------------------------- Table 1


TABLE1 = REPO_ROOT / "scenarios" / "table1.csv"
TABLE1_CASE = REPO_ROOT / "scenarios" / "table1_case.toml"
PAYLOAD_OFFSET_KM = 4.0  # docs/tether.md, "The tolerances the tests hold": EA payload release altitude within 4 km
PRINT_HALF_UNIT = 0.00005  # the eccentricities are printed to 4 decimals: ±half a unit of the last
# The altitude the targeter must hit, within: an eighth of the 4 km the model is held to (dh/de about 13 km per
# 0.001, so 0.5 km is 0.00004 in e, against the test's allowance of about 0.00035). The scan is the bracket's two
# ends, so that every root comes from Brent's method with its secant slope. The bracket, ±5 % of the printed
# eccentricity (±0.0005 at the smallest, 0.0101), holds every eccentricity the test accepts (its allowance is at
# most 0.00038), so it never shuts out a root that would pass: 30 runs, against 36 with ±20 % and 40 at 0.01 km
# with a scan of 3
ALTITUDE_TOLERANCE_KM = 0.5
BRACKET_FRACTION = 0.05


@pytest.mark.slow  # 9 rows × 3–4 tether runs (30 runs of 0.3–1.6 s on 2 cores; more on a loaded machine)
def test_table1_ea_rows_recover_the_printed_eccentricity(tmp_path):
    """Given the row's tether length and reel-out true anomaly, the eccentricity that releases the payload at
    the row's altitude. The model reproduces the printed altitudes within 4 km at the printed eccentricities
    (docs/tether.md), so the eccentricity that hits the altitude exactly lies within 4 km / |dh/de| of the
    printed one, plus the print's rounding and the targeter's own tolerance on the altitude; dh/de is the secant
    across the root's bracket (about 13 km per 0.001)."""
    rows = [r for r in csv.DictReader(TABLE1.open()) if r["scheme"] == "EA"]
    resolver = BuildingResolver()
    problems = []
    for row in rows:
        e = float(row["start_eccentricity"])
        overrides = {"tether.payload_mass_kg": float(row["payload_mass_kg"]), "tether.scheme": "EA",
                     "tether.tether_length_km": float(row["tether_length_km"]),
                     "tether.predeployment_true_anomaly_deg": float(row["predeployment_true_anomaly_deg"]),
                     "tether.release_orbits": float(row["release_orbits"]),
                     # the same Table 1 outputs to the last digit for steps of 1–60 s (scenarios/table1_case.toml),
                     # and the FMU in the case's own process (reused from run to run): cheaper runs, the same numbers
                     "simulation.step": 60.0, "simulation.isolation": "none"}
        bracket = ((1 - BRACKET_FRACTION) * e, (1 + BRACKET_FRACTION) * e)
        problems.append(make_problem(TABLE1_CASE, {"tether.start_eccentricity": bracket},
                                     {"tether.payload_release_altitude_km": (float(row["payload_altitude_km"]),
                                                                              ALTITUDE_TOLERANCE_KM)},
                                     overrides=overrides, options=TargetOptions(scan_points=2), name=f"row{row['row']}",
                                     resolve=resolver))
    results = target_many(problems, output_dir=tmp_path, workers=2, record=False)
    for row, result in zip(rows, results, strict=True):
        assert result.status == TargetStatus.CONVERGED, f"row {row['row']}: {result.message}"
        (root,) = result.roots
        tolerance = (PAYLOAD_OFFSET_KM + ALTITUDE_TOLERANCE_KM) / abs(root.slope) + PRINT_HALF_UNIT
        found = result.values["tether.start_eccentricity"]
        assert abs(found - float(row["start_eccentricity"])) <= tolerance, (row["row"], found, tolerance)


# ----------------------------------------------------------------------------------------------- the CLI, bad input


def test_the_command_prints_the_solution_and_writes_the_summary(tmp_path, decay, capsys):
    summary = tmp_path / "summary.json"
    code = main(["target", str(decay), "--vary", "lin.x0=0:3", "--achieve", "lin.y=0.5:1e-9", "-o", str(tmp_path),
                 "--summary-json", str(summary), "--scan", "3", "--workers", "2", "-q"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("decay: converged")
    data = json.loads(summary.read_text())
    assert data["status"] == "converged" and data["converged"] is True
    assert data["solution"]["lin.x0"] == pytest.approx(0.5 * math.e, abs=1e-8)
    assert data["goals"][0]["met"] and data["runs"] == len(data["iterations"]) == data["runs_run"]
    assert data["iterations"][0]["phase"] == "scan" and "lin.y" in data["iterations"][0]["residuals"]
    assert Path(data["solution_log"]).is_file() and Path(data["evaluations_csv"]).is_file()
    code = main(["target", str(decay), "--vary", "lin.x0=0:0.5", "--achieve", "lin.y=0.5", "-o", str(tmp_path),
                 "--scan", "2", "--no-record", "-q"])
    assert code == 1 and "unreachable — not reachable within the bounds" in capsys.readouterr().out
    code = main(["target", str(decay), "--vary", "lin.x0=0:3", "--achieve", "lin.y=0.5", "-o", str(tmp_path / "o"),
                 "--summary-json", str(tmp_path), "--evaluations", str(tmp_path)])  # folders, not files
    err = capsys.readouterr().err
    assert code == 2 and "2 problems in the output options" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").rglob("*.json"))


BAD = [
    (["--vary", "lin.x0"], "expected NAME=LOW:HIGH"),
    (["--vary", "lin.x0=1:0"], "LOW (1) must be below HIGH (0)"),
    (["--vary", "lin.x0=0:1:2"], "START (2) must be within the bounds"),
    (["--vary", "lin.x0=a:b"], "must be finite numbers"),
    (["--vary", "lin.x0=0:inf"], "must be finite numbers"),
    (["--vary", "lin.nope=0:1"], "has no variable 'nope'"),
    (["--vary", "zz.x0=0:1"], "no FMU named 'zz'"),
    (["--vary", "lin.y=0:1"], "only parameters can be varied"),
    (["--achieve", "lin.y=1:0"], "TOL must be positive"),
    (["--achieve", "lin.y"], "expected OUTPUT=VALUE"),
    (["--achieve", "lin.x0=1"], "not an output"),
    (["--achieve", "lin.y=1", "--achieve", "lin.steps=3", "--vary", "lin.a_per_s=-2:0", "--method", "bracket"],
     "bracket needs one variable and one goal"),
    (["--vary", "lin.x0=0:1", "--achieve", "lin.y=1", "--set", "lin.x0=2"], "vary it or set it"),
    (["--scan", "1"], "at least 2"),
]


@pytest.mark.parametrize(("extra", "expected"), BAD, ids=[b[1][:30] for b in BAD])
def test_bad_options_give_one_error_and_exit_2(tmp_path, decay, capsys, extra, expected):
    defaults = {"--vary": ["--vary", "lin.x0=0:1"], "--achieve": ["--achieve", "lin.y=0.2"]}
    args = [*extra, *(arg for option, value in defaults.items() if option not in extra for arg in value)]
    code = main(["target", str(decay), *args, "-o", str(tmp_path), "-q"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("spacecosim target: error:") and expected in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()  # nothing ran


def test_a_non_numeric_output_or_parameter_of_the_tether_is_refused(tmp_path, capsys, built_fmu):
    built_fmu("tether")
    code = main(["target", str(TABLE1_CASE), "--vary", "tether.scheme=0:1", "--achieve", "tether.released=1",
                 "--achieve", "tether.max_tension_N=1", "-o", str(tmp_path), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "'tether.scheme' is String: only Real parameters" in err
    assert "'tether.released' is a Boolean output: a goal needs a number" in err and "Traceback" not in err


NAMES = st.sampled_from(["lin.x0", "lin.a_per_s", "lin.y", "lin.steps", "lin.u", "lin", "x0", ".x0", "lin.",
                         "zz.y", "lin.nope", ""])
NUMBERS = st.one_of(st.sampled_from(["0", "1", "-1", "1e-3", "inf", "nan", "-0", "1e400", "", " ", "x", "1:2"]),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr))
OPTION = st.tuples(NAMES, st.sampled_from(["=", "", "==", " = "]), st.lists(NUMBERS, max_size=4),
                   st.sampled_from([":", "::", ";"])).map(lambda t: f"{t[0]}{t[1]}{t[3].join(t[2])}")
VALID_VARY = st.sampled_from(["lin.x0=0:1", "lin.a_per_s=-2:0:-1", "lin.b_per_s=-1e300:1e300"])
VALID_GOAL = st.sampled_from(["lin.y=0.5", "lin.steps=10:0.5", "lin.t_end_s=1:1e-9"])
VARIES = st.one_of(VALID_VARY, VALID_VARY, VALID_VARY, OPTION, st.text(max_size=20))  # a valid one half the time
GOALS = st.one_of(VALID_GOAL, VALID_GOAL, VALID_GOAL, OPTION, st.text(max_size=20))


def test_any_option_strings_give_a_problem_or_usage_errors(decay):
    """Hostile --vary/--achieve texts and options: either a valid problem or one UsageError listing its problems
    (exit code 2); never another exception. Fixed seed, no example database (as tests/fuzz)."""
    base = load_scenario(decay)
    outcomes = {"valid": 0, "problems": 0}

    @settings(max_examples=300, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(vary=st.lists(VARIES, max_size=3), achieve=st.lists(GOALS, min_size=1, max_size=3),
           method=st.sampled_from(["auto", "bracket", "dogbox", "trf", "newton"]),
           scan=st.integers(-2, 12), iterations=st.integers(-1, 60))
    def check(vary, achieve, method, scan, iterations):
        try:
            problem = make_problem(decay, vary, achieve, base=base, options=TargetOptions(method, scan, iterations))
        except UsageError as exc:
            assert exc.exit_code == 2 and exc.problems and str(exc).count("\n  - ") == len(exc.problems)
            outcomes["problems"] += 1
            return
        assert problem.vary and len(problem.achieve) >= len(problem.vary)
        assert all(v.low < v.high for v in problem.vary)
        outcomes["valid"] += 1

    check()
    assert outcomes["valid"] > 0 and outcomes["problems"] > 0, outcomes


@pytest.mark.parametrize("given", [{"lin.x0": (1.0,)}, {"lin.x0": None}, {"lin.x0": (True, 2)}, 42,
                                   {"lin.x0": {"low": 0}}, [None]])
def test_the_python_api_refuses_malformed_entries_with_usage_errors(decay, given):
    with pytest.raises(UsageError):
        target(decay, given, {"lin.y": 0.5})
