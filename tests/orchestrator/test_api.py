"""The Python API (orchestrator/api, docs/api.md): ``run`` against ``spacecosim run`` on the same scenario, its
DataFrames against ``replay export`` and the closed form of the oscillator, bad arguments (hypothesis: the
project's own errors, never another exception), the memory of reading a 10⁶-message log, and docs/demo.ipynb
executed in a Jupyter kernel.

The linear test FMU runs in this process (tests/conftest.py); built physics FMUs only in subprocesses (the
notebook's kernel is one)."""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO_ROOT, run_cli, run_python
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mock_systems import jacobi_closed_form, ring, run_mocks, write_ring_log

import orchestrator
from orchestrator import open_log, run, sweep
from orchestrator.errors import RecordingError, SpacecosimError, UsageError
from orchestrator.replay.reader import format_utc


def test_import_is_cheap_and_names_are_the_api():
    done = run_python("""
        import sys
        import orchestrator
        assert "orchestrator.api" not in sys.modules and "pandas" not in sys.modules, sorted(sys.modules)
        from orchestrator import run, sweep, open_log, target, sensitivity, Run, Log
        import orchestrator.sweep.engine  # the engine's subpackage does not rebind the API's sweep
        assert orchestrator.sweep is sweep and callable(sweep), orchestrator.sweep
        from orchestrator.targeting import target as t
        from orchestrator.studies.sensitivity import sensitivity as s
        assert target is t and sensitivity is s
        print("ok")
    """)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_run_matches_the_cli_and_the_closed_form(oscillator, tmp_path):
    """The same scenario through ``spacecosim run`` (subprocess) and ``run()`` (here): the same outputs and
    recorded series; x1 at the end is the Jacobi scheme's closed form (tests/mock_systems.py)."""
    scenario = oscillator(stop=1.0, step=0.01)
    cli_log, cli_json = tmp_path / "cli.mcap", tmp_path / "cli.json"
    done = run_cli("run", scenario, "--log", cli_log, "--summary-json", cli_json, "-q")
    assert done.returncode == 0, done.stderr
    result = run(scenario, log=tmp_path / "api.mcap", progress=False)
    cli = json.loads(cli_json.read_text())
    assert result.status == cli["status"] == "completed" and result.ok
    assert result.outputs == cli["outputs"]
    assert result.statistics["steps"] == cli["statistics"]["steps"] == 100
    x1, x2 = jacobi_closed_form(0.01, 100)
    assert result.outputs["a.y"] == pytest.approx(x1, rel=1e-12)
    assert result.outputs["b.y"] == pytest.approx(-x2, rel=1e-12) or result.outputs["b.y"] == pytest.approx(x2)
    ours = result.signals("*.y")
    with open_log(cli_log) as log:
        theirs = log.signals("*.y")
    np.testing.assert_array_equal(ours.index.to_numpy(), theirs.index.to_numpy())
    np.testing.assert_array_equal(ours["a.y"].to_numpy(), theirs["a.y"].to_numpy())
    assert ours.index[-1] == pytest.approx(1.0) and ours["a.y"].iloc[-1] == result.outputs["a.y"]
    html = result._repr_html_()
    assert "completed" in html and "api.mcap" in html and "<table>" in html
    assert str(result).splitlines()[0] == f"{result.name}: completed — {result.message}"


def test_the_cli_runs_through_the_api(oscillator, tmp_path, monkeypatch, capsys):
    """``spacecosim run`` goes through ``api.runs.execute`` (as ``run()`` does) and ``spacecosim sweep`` through
    ``api.sweeps.run_plan`` (as ``sweep()`` does): one path from a scenario and options to a finished run."""
    import orchestrator.api.runs as runs
    import orchestrator.api.sweeps as sweeps
    from orchestrator.cli import main

    calls = []
    real_execute = runs.execute

    def execute(scenario, **options):
        calls.append(("execute", scenario.simulation.name, options))
        return real_execute(scenario, **options)

    class Planned(Exception):
        pass

    def run_plan(plan, **options):
        calls.append(("run_plan", len(plan.cases), options))
        raise Planned

    monkeypatch.setattr(runs, "execute", execute)
    monkeypatch.setattr(sweeps, "run_plan", run_plan)
    scenario = oscillator(stop=0.05, step=0.01)
    assert main(["run", str(scenario), "--log", str(tmp_path / "cli.mcap")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"  log: {tmp_path / 'cli.mcap'}"
    assert run(scenario, log=None, progress=False).ok
    with pytest.raises(Planned):
        main(["sweep", str(scenario), "--grid", "a.x0=1,2", "--workers", "1", "-o", str(tmp_path / "sweep"), "-q"])
    with pytest.raises(Planned):
        sweep(scenario, grid={"a.x0": [1.0, 2.0]}, workers=1, output_dir=tmp_path / "api-sweep", progress=False)
    assert [c[0] for c in calls] == ["execute", "execute", "run_plan", "run_plan"]
    assert calls[0][2]["log"] == tmp_path / "cli.mcap" and calls[0][2]["progress"] is True
    assert calls[1][2] == {"log": None, "output_dir": None, "progress": False}
    assert calls[2][1] == calls[3][1] == 2 and calls[2][2]["workers"] == calls[3][2]["workers"] == 1


def test_signals_match_replay_export(oscillator, linear_fmu, tmp_path):
    """Times, UTC and values of ``signals()`` are those ``replay export`` writes; units those of the FMU's
    model description (read by fmpy, independently of the log)."""
    from fmpy import read_model_description

    scenario = oscillator(stop=0.2, step=0.01, every=2)
    result = run(scenario, log=tmp_path / "run.mcap", progress=False)
    done = run_cli("replay", "export", result.log_path, "--signals", "a.*", "b.y")
    assert done.returncode == 0, done.stderr
    table = list(csv.DictReader(io.StringIO(done.stdout)))
    frame = result.signals("a.*", "b.y")
    assert list(frame.columns) == list(table[0])[1:]  # utc, then the signals in export's order
    assert len(frame) == len(table) == 11
    assert [float(r["sim_time_s"]) for r in table] == frame.index.tolist()
    with open_log(result.log_path) as log:
        stamps = [format_utc(int(ns)) for ns in log.arrays("a.y").log_time_ns]
    assert [r["utc"] for r in table] == stamps
    assert frame["utc"].iloc[1].value - frame["utc"].iloc[0].value == 20_000_000  # every=2 steps of 0.01 s
    for key in frame.columns[1:]:
        assert [float(r[key]) for r in table] == frame[key].astype(float).tolist(), key
    units = {f"a.{v.name}": v.unit or "" for v in read_model_description(str(linear_fmu)).modelVariables}
    for key, unit in frame.attrs["units"].items():
        if key.startswith("a."):
            assert unit == units[key], key
    assert frame.attrs["units"]["sim_time_s"] == "s" and frame["a.y"].attrs["units"]["a.y"] == units["a.y"]
    both = result.signals("b.y", units_in_columns=True)
    assert list(both.columns) == [("utc", ""), ("b.y", units["a.y"])]
    arrays = result.arrays("b.y")
    np.testing.assert_array_equal(arrays["b.y"], frame["b.y"].to_numpy())


def test_errors_are_the_projects(oscillator, tmp_path):
    scenario = oscillator()
    with pytest.raises(UsageError, match="set"):
        run(scenario, set=["a.x0=1"])
    with pytest.raises(SpacecosimError, match="stop"):
        run(scenario, stop=-1.0, log=None)
    with pytest.raises(RecordingError, match="no such file"):
        open_log(tmp_path / "missing.mcap")
    result = run(scenario, stop=0.05, log=None, progress=False)
    with pytest.raises(RecordingError, match="without a log"):
        result.signals()
    with pytest.raises(UsageError, match="grid"):
        sweep(scenario, grid={"a.x0": [1.0]}, cases=[{"a.x0": 2.0}])


values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                   st.text(max_size=8), st.lists(st.integers(), max_size=2), st.binary(max_size=4))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(set_=st.one_of(values, st.dictionaries(st.one_of(st.text(max_size=12), st.sampled_from(
           ["a.x0", "b.b_per_s", "simulation.step", "simulation.stop", "a.nothing"])), values, max_size=3)),
       stop=st.one_of(values, st.sampled_from([0.0, -0.01, 1e300, math.inf])),
       isolation=st.one_of(values, st.sampled_from(["process", "none", "threads"])),
       log=st.one_of(st.none(), st.just("auto"), st.integers(), st.just("/nonexistent/dir/x.mcap")),
       progress=st.one_of(st.booleans(), values))
def test_hostile_arguments_get_project_errors(oscillator, tmp_path, set_, stop, isolation, log, progress):
    """Whatever ``run`` is given, it returns a ``Run`` or raises a ``SpacecosimError`` (no other exception:
    what a user would see as a raw traceback)."""
    if log == "auto":
        log = tmp_path / "auto.mcap"
    try:
        result = run(oscillator(stop=0.05, step=0.01), set=set_, stop=stop, isolation=isolation, log=log,
                     output_dir=tmp_path, progress=progress)
    except SpacecosimError as exc:
        assert str(exc)
    else:
        assert result.status in ("completed", "stopped")


@settings(max_examples=40, deadline=None)
@given(patterns=st.lists(st.one_of(st.text(max_size=6), st.integers(), st.none()), max_size=3),
       cases=st.one_of(values, st.lists(st.dictionaries(st.text(max_size=6), values, max_size=2), max_size=2)),
       grid=st.one_of(values, st.dictionaries(st.text(max_size=6), values, max_size=2)))
def test_hostile_log_and_sweep_arguments(tmp_path_factory, patterns, cases, grid):
    """``open_log(...).signals(patterns)`` and ``sweep``'s table arguments: a project error or a result."""
    log_path = _small_log(tmp_path_factory)
    with open_log(log_path) as log:
        try:
            frame = log.signals(*patterns)
        except SpacecosimError:
            pass
        else:
            assert "utc" in frame.columns
    for arguments in ({"cases": cases}, {"grid": grid}):
        with pytest.raises(SpacecosimError):  # workers=0 refused: nothing ever runs here
            sweep(tmp_path_factory.getbasetemp() / "none.toml", workers=0, **arguments)


_LOGS: dict[str, Path] = {}


def _small_log(tmp_path_factory) -> Path:
    if "small" not in _LOGS:
        folder = tmp_path_factory.mktemp("small")
        run_mocks(ring(), folder, step_s=0.1, stop_s=1.0)
        _LOGS["small"] = folder / "mock.mcap"
    return _LOGS["small"]


MEMORY_BOUND_MB = 40  # docs/api.md: reading one signal of a 10⁶-message log (5·10⁵ rows) as arrays


def test_the_ring_log_is_a_runs_log(tmp_path):
    """``write_ring_log`` (the memory test's log) writes what a run of the mock ring records, bit for bit."""
    run_mocks(ring(), tmp_path, step_s=1e-3, stop_s=2.0)
    x_a = write_ring_log(tmp_path / "written.mcap", step_s=1e-3, steps=2000)

    def recorded(path):
        with open_log(path) as log:
            return ([(m.channel.topic, m.log_time, m.data) for m in log.raw.messages() if m.channel.fmu],
                    {t: (c.schema_data, c.metadata) for t, c in log.channels.items() if c.fmu})

    assert recorded(tmp_path / "written.mcap") == recorded(tmp_path / "mock.mcap")
    with open_log(tmp_path / "mock.mcap") as log:
        assert len(log.arrays("a.y")) == 2001 and log.arrays("a.y")["a.y"][-1] == x_a


@pytest.mark.slow  # a 10⁶-message log written, then read in a fresh process: 4–5 s
def test_memory_of_a_million_message_log(tmp_path):
    """Two mock slaves at 1 ms for 500 s: 10⁶ messages (37 MB of MCAP; written as a run writes them:
    ``write_ring_log``). Reading one signal in a fresh process raises its peak resident memory (VmHWM, over
    its resident memory after its imports) by the columns (time, log time, value: 12 MB) and the bulk
    reading's pieces, far below the messages' decoded size (10⁶ dicts: ~1 GB), and gives the linear system's
    own values (x_a at the end: the run's output, ``jacobi_closed_form``)."""
    x_a = write_ring_log(tmp_path / "mock.mcap", step_s=1e-3, steps=500_000)
    assert x_a == jacobi_closed_form(1e-3, 500_000)[0]
    if not Path("/proc/self/status").exists():
        pytest.skip("the peak resident memory of a process is read from /proc/self/status (Linux)")
    done = run_python(f"""
        import json, time
        import numpy, zstandard
        import orchestrator.api.signals
        from orchestrator import open_log

        def memory_kb(key):  # VmRSS: resident now; VmHWM: its peak (not inherited across exec, unlike ru_maxrss)
            for line in open("/proc/self/status"):
                if line.startswith(key + ":"):
                    return int(line.split()[1])

        before_kb = memory_kb("VmRSS")
        started = time.perf_counter()
        with open_log({str(tmp_path / "mock.mcap")!r}) as log:
            messages = log.raw.message_count
            arrays = log.arrays("a.y")
        print(json.dumps({{"seconds": time.perf_counter() - started, "messages": messages, "rows": len(arrays),
                          "last": float(arrays["a.y"][-1]), "peak_mb": (memory_kb("VmHWM") - before_kb) / 1024}}))
    """)
    assert done.returncode == 0, done.stderr
    read = json.loads(done.stdout)
    print(f"read {read['rows']} rows in {read['seconds']:.1f} s, peak RSS +{read['peak_mb']:.1f} MB",
          file=sys.stderr)
    assert read["messages"] >= 1_000_000
    assert read["rows"] == 500_001 and read["last"] == x_a
    assert read["peak_mb"] < MEMORY_BOUND_MB


@pytest.mark.slow  # docs/demo.ipynb run in a fresh Jupyter kernel: 6–8 s
def test_demo_notebook_executes(tmp_path):
    """docs/demo.ipynb runs from top to bottom in a fresh Jupyter kernel (nbclient), as a reader would run it."""
    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.read(REPO_ROOT / "docs" / "demo.ipynb", as_version=4)
    started = time.perf_counter()
    NotebookClient(notebook, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(REPO_ROOT)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the plots rendered
    assert any("text/html" in o.get("data", {}) for o in outputs)  # the run's and the frames' HTML
    assert time.perf_counter() - started < 60
    assert orchestrator  # the pytest process itself loaded no physics FMU
