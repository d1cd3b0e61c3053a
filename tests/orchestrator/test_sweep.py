"""``spacecosim sweep`` end to end, with real case processes and a real Dask cluster, on the linear test FMU.

Each sweep runs as a ``spacecosim`` subprocess (``run_cli``) or through the engine; the pytest process itself
never loads an FMU (only model descriptions are read, for validation).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_cli

from orchestrator.build import FmuSource, build_fmu
from orchestrator.errors import SweepError
from orchestrator.sweep.cases import Case, combine, convert
from orchestrator.sweep.plan import make_plan

pytestmark = pytest.mark.slow  # real sweeps: case processes, fork servers, a Dask cluster (1-15 s each)

SCENARIO = """\
[simulation]
name = "lin"
stop = {stop}
step = 0.01

[fmus.lin]
fmu = "{fmu}"
parameters = {{ a_per_s = -1.0, x0 = 1.0 }}

[record]
every = {every}

[sweep]
name = "{name}"
outputs = ["lin.y", "lin.steps"]

[sweep.random]
"lin.a_per_s" = {{ min = -2.0, max = 0.0 }}
"lin.x0" = {{ choices = [1.0, 2.0, 3.0] }}
"""

# A test FMU whose process dies (os._exit) in its first step: once per marker file, or always.
CRASH_FMU = '''\
import os

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class ScTestCrash(Fmi2Slave):
    description = "Dies in do_step (spacecosim sweep test fixture)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.marker = ""
        self.always = 0.0
        self.y = 1.0
        self.register_variable(String("marker", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed, description="die unless this file exists"))
        self.register_variable(Real("always", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed, description="die every time if 1 [1]"))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    description="one [1]"))

    def do_step(self, current_time, step_size):
        if self.always == 1.0:
            os._exit(3)
        if self.marker and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(3)
        return True
'''


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, linear_fmu) -> dict[str, Path]:
    """The linear test FMU (tests/orchestrator/conftest.py) and the crashing one, built once."""
    folder = tmp_path_factory.mktemp("crash")
    script = folder / "sc_test_crash.py"
    script.write_text(CRASH_FMU)
    crash = build_fmu(FmuSource("sc_test_crash", script, ()), target=folder / "crash.fmu")
    return {"lin": linear_fmu, "crash": crash.path}


def scenario(folder: Path, fmus: dict[str, Path], name: str = "lin", stop: float = 1.0, every: int = 1) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(SCENARIO.format(stop=stop, fmu=fmus["lin"], name=name, every=every))
    return path


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def stable(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """A results table without the columns that differ from run to run."""
    return [{k: v for k, v in row.items() if k not in ("wall_time_s", "log")} for row in rows]


def test_grid_sweep_runs_every_point_reusing_case_processes_only_where_no_fmu_stays_in_them(tmp_path, fmus):
    """The linear FMU is given by path: under ``"auto"`` it runs in a worker of its own, which leaves nothing in
    the case process, so the two slots' processes run every case; hosted in the case process itself
    (``isolation = "none"``), a foreign FMU gets a fresh process per case (orchestrator/sweep/child.py)."""
    path = scenario(tmp_path, fmus)
    done = run_cli("sweep", str(path), "--grid", "lin.a_per_s=-1,-2,0", "--grid", "lin.x0=1,2", "--workers", "2",
                   "-o", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "6 case(s): 6 ok, 0 failed, 0 already done, 6 run" in done.stdout
    rows = read_table(tmp_path / "out" / "results.csv")
    assert [r["case"] for r in rows] == [f"grid-{i:04d}" for i in range(1, 7)]
    assert list(rows[0]) == ["case", "lin.a_per_s", "lin.x0", "lin.y", "lin.steps", "status", "error",
                             "wall_time_s", "attempts", "log", "hash"]
    for row in rows:
        a, x0 = float(row["lin.a_per_s"]), float(row["lin.x0"])
        assert row["status"] == "completed"
        assert float(row["lin.y"]) == pytest.approx(x0 * math.exp(a), rel=1e-9)
        assert Path(row["log"]).stat().st_size > 0 and Path(row["log"]).parent == tmp_path / "out"
    assert len({r["hash"] for r in rows}) == 6
    pids = {json.loads((tmp_path / "out" / f"{r['case']}.json").read_text())["pid"] for r in rows}
    assert len(pids) <= 2  # one process per worker slot, reused
    inline = tmp_path / "inline.toml"
    inline.write_text(path.read_text().replace('step = 0.01\n', 'step = 0.01\nisolation = "none"\n', 1))
    done = run_cli("sweep", str(inline), "--grid", "lin.a_per_s=-1,-2,0", "--grid", "lin.x0=1,2", "--workers", "2",
                   "-o", str(tmp_path / "inline"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    again = read_table(tmp_path / "inline" / "results.csv")
    assert [r["lin.y"] for r in again] == [r["lin.y"] for r in rows]
    pids = {json.loads((tmp_path / "inline" / f"{r['case']}.json").read_text())["pid"] for r in again}
    assert len(pids) == 6  # one fresh process per case


def test_csv_sweep_local_and_on_dask_give_the_same_table(tmp_path, fmus, dask_cluster):
    path = scenario(tmp_path, fmus)
    cases = tmp_path / "cases.csv"
    cases.write_text("case,lin.a_per_s,lin.x0,lin.b_per_s\nslow,-0.5,1,\nfast,-3,2,1.0\nflat,0,4,\nup,0.5,1,\n")
    local = run_cli("sweep", str(path), "--cases", str(cases), "--workers", "2", "-o", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    dask = run_cli("sweep", str(path), "--cases", str(cases), "--scheduler", dask_cluster, "-o", str(tmp_path / "dask"))
    assert dask.returncode == 0, dask.stderr
    assert "Dask at tcp://" in dask.stdout
    local_rows, dask_rows = read_table(tmp_path / "local/results.csv"), read_table(tmp_path / "dask/results.csv")
    assert [r["case"] for r in local_rows] == ["slow", "fast", "flat", "up"]
    assert local_rows[2]["lin.b_per_s"] == ""  # an empty cell keeps the scenario's value
    assert stable(local_rows) == stable(dask_rows)
    assert all(Path(r["log"]).parent == tmp_path / "dask" for r in dask_rows)
    # on Dask too a case process runs the next case (its FMU in a worker leaves nothing in it): at most one per
    # worker thread of the cluster (2 × 1), 4 cases
    pids = {json.loads((tmp_path / "dask" / f"{r['case']}.json").read_text())["pid"] for r in dask_rows}
    assert len(pids) <= 2


def test_failing_case_is_recorded_and_the_sweep_goes_on(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    done = run_cli("sweep", str(path), "--grid", "lin.fail_raise_at_s=-1,0.5,-1.0", "--grid", "lin.x0=1,2",
                   "-o", str(tmp_path / "out"))
    assert done.returncode == 1  # the sweep ran; some of its cases failed
    rows = read_table(tmp_path / "out" / "results.csv")
    statuses = [(r["lin.fail_raise_at_s"], r["status"]) for r in rows]
    assert statuses == [("-1.0", "completed")] * 2 + [("0.5", "failed")] * 2 + [("-1.0", "completed")] * 2
    failed = rows[2]
    assert "failed in fmi2DoStep" in failed["error"] and "deliberate failure" in failed["error"]
    assert failed["lin.y"] == "" and Path(failed["log"]).exists()
    assert "2 failed" in done.stdout and "failed grid-0003" in done.stdout


def test_rerun_skips_done_cases_and_force_reruns(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    args = ("sweep", str(path), "--grid", "lin.a_per_s=-1,-2", "-o", str(tmp_path / "out"))
    first = run_cli(*args)
    assert first.returncode == 0 and "0 already done, 2 run" in first.stdout
    record = tmp_path / "out" / "grid-0001.json"
    stamp, table = record.stat().st_mtime_ns, read_table(tmp_path / "out/results.csv")
    again = run_cli(*args)
    assert again.returncode == 0 and "2 already done, 0 run" in again.stdout
    assert record.stat().st_mtime_ns == stamp and read_table(tmp_path / "out/results.csv") == table
    # x0 = 1 is the scenario's own value: those 2 of the 4 cases are the ones done above
    more = run_cli(*args[:-2], "--grid", "lin.x0=1,5", "-o", str(tmp_path / "out"))
    assert "4 case(s): 4 ok, 0 failed, 2 already done, 2 run" in more.stdout, more.stdout
    changed = run_cli(*args, "--set", "lin.b_per_s=2.0")  # a changed scenario is a different case
    assert "0 already done, 2 run" in changed.stdout
    forced = run_cli(*args, "--force")
    assert forced.returncode == 0 and "0 already done, 2 run" in forced.stdout
    assert record.stat().st_mtime_ns != stamp


def test_a_dying_worker_is_reported_and_its_case_retried_once(tmp_path, fmus):
    path = tmp_path / "crash.toml"
    path.write_text(f'[simulation]\nname = "crash"\nstop = 0.1\nstep = 0.01\nisolation = "none"\n'  # the case dies
                    f'[fmus.c]\nfmu = "{fmus["crash"]}"\n')
    cases = tmp_path / "cases.csv"
    cases.write_text(f"case,c.marker,c.always\nonce,{tmp_path / 'marker'},0\nalways,,1\nfine,,0\n")
    done = run_cli("sweep", str(path), "--cases", str(cases), "-o", str(tmp_path / "out"))
    assert done.returncode == 1, done.stderr
    rows = {r["case"]: r for r in read_table(tmp_path / "out/results.csv")}
    assert (rows["once"]["status"], rows["once"]["attempts"]) == ("completed", "2")
    assert (rows["always"]["status"], rows["always"]["attempts"]) == ("died", "2")
    assert "exit code 3" in rows["always"]["error"] and "2 attempt" in rows["always"]["error"]
    assert (rows["fine"]["status"], rows["fine"]["attempts"]) == ("completed", "1")
    assert "case once: the case's worker process died (exit code 3); retrying it once" in done.stderr
    assert "once: the case's worker process died (exit code 3); retried once" in done.stdout
    record = json.loads((tmp_path / "out/always.json").read_text())
    assert record["exit_codes"] == [3, 3]


@pytest.mark.slow
def test_ctrl_c_keeps_what_is_done_and_resume_finishes(tmp_path, fmus):
    from mcap.reader import make_reader

    path = scenario(tmp_path, fmus, name="slow", stop=300.0, every=100)  # 30k steps: about 0.5 s a case, isolated
    args = [sys.executable, "-m", "orchestrator", "sweep", str(path), "--grid", "lin.x0=1,2,3,4,5,6", "--workers", "2",
            "-o", str(tmp_path / "out")]
    sweep = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((tmp_path / "out").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.02)  # until the first case is done
    sweep.send_signal(signal.SIGINT)  # to the sweep process only, as a `kill -INT` would
    out, err = sweep.communicate(timeout=60)
    assert sweep.returncode == 130, err
    assert "interrupted:" in err and "resume with: spacecosim sweep" in err
    rows = read_table(tmp_path / "out" / "results.csv")
    statuses = [r["status"] for r in rows]
    assert len(rows) == 6 and "completed" in statuses
    assert set(statuses) <= {"completed", "interrupted", "pending"} and set(statuses) != {"completed"}
    for row in rows:
        if row["status"] in ("completed", "interrupted"):
            with open(row["log"], "rb") as handle:
                reader = make_reader(handle)
                assert reader.get_summary() is not None  # a finished MCAP file
                assert sum(1 for _ in reader.iter_messages()) > 0
    done_before = statuses.count("completed")
    resumed = run_cli(*args[3:], cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"6 ok, 0 failed, {done_before} already done, {6 - done_before} run" in resumed.stdout
    assert [r["status"] for r in read_table(tmp_path / "out/results.csv")] == ["completed"] * 6


def test_every_bad_case_and_column_is_listed_before_anything_runs(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    cases = tmp_path / "cases.csv"
    cases.write_text("case,lin.a_per_s,lin.nope,other.x,lin.y\nok,1,,,\nbad-value,abc,,,\nbad-name,1,2,,\n"
                     "bad-fmu,1,,3,\nbad-causality,1,,,4\n")
    done = run_cli("sweep", str(path), "--cases", str(cases), "-o", str(tmp_path / "out"))
    assert done.returncode == 1
    message = done.stderr
    assert f"{cases}: row 2 (case bad-value): lin.a_per_s: expected a number, got 'abc'" in message
    assert f"{cases}: row 3 (case bad-name): lin.nope:" in message and "has no variable 'nope'" in message
    assert f"{cases}: row 4 (case bad-fmu): other.x: no FMU named 'other'" in message
    assert f"{cases}: row 5 (case bad-causality): lin.y:" in message and "only parameters and inputs" in message
    assert not (tmp_path / "out").exists()
    grid = run_cli("sweep", str(path), "--grid", "lin.a_per_s", "--grid", "lin.x0=1,x", "--random", "0")
    assert grid.returncode == 1
    assert "(command line): --grid lin.a_per_s: expected <fmu>.<parameter>=v1,v2,..." in grid.stderr
    assert "(command line): --grid lin.x0:" in grid.stderr
    assert "(command line): --random: must be a positive" in grid.stderr


def test_random_cases_are_reproducible_and_in_range(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    first = make_plan(path, random_count=20, seed=7, output_dir=tmp_path / "out")
    second = make_plan(path, random_count=20, seed=7, output_dir=tmp_path / "out")
    other = make_plan(path, random_count=20, seed=8, output_dir=tmp_path / "out")
    values = [v.case.overrides for v in first.cases]
    assert values == [v.case.overrides for v in second.cases] != [v.case.overrides for v in other.cases]
    assert all(-2.0 <= v["lin.a_per_s"] <= 0.0 and v["lin.x0"] in (1.0, 2.0, 3.0) for v in values)
    assert first.output_dir == (tmp_path / "out").resolve() and first.results_path.name == "results.csv"


def test_sweep_table_problems_name_their_keys(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    text = path.read_text().replace('outputs = ["lin.y", "lin.steps"]', 'outputs = ["lin.u", "lin.z"]\nextra = 1')
    text = text.replace("{ min = -2.0, max = 0.0 }", "{ min = 2.0, max = 0.0 }")
    path.write_text(text + '\n[sweep.grid]\n"lin.x0" = []\n')
    with pytest.raises(SweepError) as caught:
        make_plan(path, random_count=2)
    keys = {p.key for p in caught.value.problems}
    assert {"sweep.extra", "sweep.outputs[0]", "sweep.outputs[1]", "sweep.random.lin.a_per_s",
            "sweep.grid.lin.x0"} <= keys
    assert all(p.file == str(path.resolve()) for p in caught.value.problems)


def test_values_convert_to_the_variable_type_and_sources_combine():
    assert convert("1000", "Real") == 1000.0 and isinstance(convert(1000, "Real"), float)
    assert convert("4", "Integer") == 4 and convert("yes", "Boolean") is True and convert(" EA", "String") == " EA"
    assert convert("EA", None) == "EA" and convert("2.5", None) == 2.5
    for bad, kind in (("x", "Real"), ("1.5", "Integer"), ("maybe", "Boolean"), ("nan", "Real")):
        with pytest.raises(ValueError):
            convert(bad, kind)
    rows = [Case("r1", {"a.x": 1.0}), Case("r2", {"a.x": 2.0})]
    grid = [Case("g1", {"a.y": "EA"}), Case("g2", {"a.y": "EAED"})]
    combined = combine(rows, [], grid)
    assert [c.id for c in combined] == ["r1_g1", "r1_g2", "r2_g1", "r2_g2"]
    assert combined[1].overrides == {"a.x": 1.0, "a.y": "EAED"}
    assert combine(rows) == rows and combine([], []) == []


def test_forkserver_children_do_not_reimport_the_parents_main(tmp_path, fmus):
    """A case process starts in milliseconds even from a script that is slow to import (as pytest is)."""
    script = tmp_path / "main.py"
    script.write_text(textwrap.dedent(f"""
        import time
        time.sleep(1.0)  # a slow __main__: a child that re-imported it would take 1 s more
        from orchestrator.scenario import load_scenario
        from orchestrator.sweep.child import CaseTask, run_in_child
        if __name__ == "__main__":
            scenario = load_scenario({str(scenario(tmp_path, fmus))!r})
            run_in_child(CaseTask("warm", scenario, None))
            walls = [run_in_child(CaseTask(str(i), scenario, None)).wall_time_s for i in range(3)]
            print(min(walls))
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=REPO_ROOT,
                          env={**os.environ}, timeout=60)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) < 0.5


REQUIRED = {"sweep": ["s.toml"], "table1": [], "radiation-study": [], "sensitivity": ["s.toml"],
            "target": ["s.toml", "--vary", "a.b=0:1", "--achieve", "a.c=1"]}  # each command's own arguments


@pytest.mark.parametrize("command", sorted(REQUIRED))
def test_any_workers_and_case_timeout_text_parses_to_a_positive_value_or_a_usage_error(command, capsys):
    """The engine's options of every sweep-based command (``add_engine_arguments``): a text that is not a
    positive whole number of processes (``--workers``) or a positive finite number of seconds
    (``--case-timeout``) is argparse's usage error (exit 2, the option named), never another exception and
    never a sweep run with it. Fixed seed, no example database (as tests/fuzz)."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from orchestrator.cli import make_parser

    parser = make_parser(command)
    texts = st.one_of(st.integers(-5, 5).map(str), st.floats(allow_nan=True).map(repr), st.text(max_size=12))

    @settings(max_examples=150, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(workers=texts, timeout=texts)
    def check(workers, timeout):
        argv = [command, *REQUIRED[command], f"--workers={workers}", f"--case-timeout={timeout}"]
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:
            assert exc.code == 2
            err = capsys.readouterr().err
            assert "argument --workers: must be a positive whole number of processes" in err or (
                "argument --case-timeout: " in err), err
            return
        assert isinstance(args.workers, int) and args.workers >= 1
        assert 0 < args.case_timeout < math.inf

    check()


@pytest.mark.parametrize("address", ["notaurl", "127.0.0.1", "tcp://[::1", "", "  ", "foo://h:1", "tcp://h:0",
                                     "tcp://:8786", "tcp://h:x", "tcp://h:65536"])
def test_a_malformed_scheduler_address_is_one_clear_error_before_anything_connects(tmp_path, fmus, address, capsys):
    """distributed takes a bare host as an address and failed deep in its event loop: a traceback, then 20 s
    closing the half-made client; an empty --scheduler ran the sweep locally. Now each is one error naming
    --scheduler, from the command and from the Python API, checked by distributed's own address parser."""
    from orchestrator.api import sweep
    from orchestrator.cli import main
    from orchestrator.errors import SpacecosimError

    path = scenario(tmp_path, fmus)
    started = time.monotonic()
    code = main(["sweep", str(path), "--grid", "lin.x0=1", "-o", str(tmp_path / "out"), "-q", "--scheduler", address])
    err = capsys.readouterr().err
    assert code != 0 and err.startswith("spacecosim sweep: error: --scheduler: ") and "Traceback" not in err, err
    assert not list((tmp_path / "out").glob("*.json"))  # no case ran
    with pytest.raises(SpacecosimError, match="scheduler"):
        sweep(path, grid={"lin.x0": [1.0]}, output_dir=tmp_path / "api", scheduler=address, progress=False)
    assert time.monotonic() - started < 10


def test_an_output_folder_whose_name_is_not_utf8_is_written_and_printed(tmp_path, fmus):
    """A folder named by bytes that are not UTF-8 (Python holds them as lone surrogates): the results table
    ended the sweep in UnicodeEncodeError, and so would printing its path on a strict UTF-8 output. The table
    is written with the name's own bytes, and the path is printed with backslash escapes."""
    path = scenario(tmp_path, fmus)
    folder = os.fsencode(tmp_path) + b"/out-\xff"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(path), "--grid", "lin.x0=1,2", "-o",
                           folder, "-q"], capture_output=True, cwd=REPO_ROOT, timeout=120,
                          env={**os.environ, "PYTHONIOENCODING": "utf-8:strict"})
    assert done.returncode == 0 and b"Traceback" not in done.stderr, done.stderr.decode(errors="replace")
    assert b"results: " + os.fsencode(tmp_path) + b"/out-\\udcff/results.csv" in done.stdout, done.stdout
    with open(folder + b"/results.csv", "rb") as handle:
        table = handle.read()
    assert folder + b"/grid-0001.mcap" in table  # the log's path, byte for byte
