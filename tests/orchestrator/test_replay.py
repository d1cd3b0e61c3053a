"""``spacecosim replay info|export|plot|drive`` on the logs of real runs of the linear test FMU: finished, cut
short (truncated copy, SIGKILLed run) and files that are not spacecosim logs.

Commands that load an FMU (``run``, ``drive``) run as subprocesses (``run_cli``); the reader-only commands
are also called in-process through ``orchestrator.cli.main`` where that is faster.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO_ROOT, read_log_messages, run_cli
from mcap.reader import make_reader

from orchestrator.cli import main
from orchestrator.replay.reader import open_log

SCENARIO = """
[simulation]
name = "replay-osc"
epoch = "2010-03-01T00:00:00Z"
stop = {stop}
step = 0.01
algorithm = "{algorithm}"

[fmus.a]
fmu = "{fmu}"
step_multiple = {multiple_a}
[fmus.a.parameters]
b_per_s = 1.0
x0 = 1.0

[fmus.b]
fmu = "{fmu}"
[fmus.b.parameters]
b_per_s = -1.0

[[connections]]
from = "b.y"
to = "a.u"

[[connections]]
from = "a.y"
to = "b.u"

[[events]]
at = 1.0
set = {{ "a.b_per_s" = 2.0 }}

[record]
every = {every}
chunk_size_bytes = 4096
"""


def _run(tmp: Path, fmu: Path, name: str, *, stop: float = 2.0, every: int = 1, multiple_a: int = 1,
         algorithm: str = "gauss-seidel") -> Path:
    scenario = tmp / f"{name}.toml"
    scenario.write_text(SCENARIO.format(stop=stop, fmu=fmu, every=every, multiple_a=multiple_a,
                                        algorithm=algorithm))
    log = tmp / f"{name}.mcap"
    done = run_cli("run", str(scenario), "--log", str(log), "-q", timeout_s=120)
    assert done.returncode == 0, done.stderr
    return log


@pytest.fixture(scope="module")
def logs(tmp_path_factory, linear_fmu):
    """Logs of one short run (2 s, 200 steps, an event at 1 s) and of variants, made once for the module."""
    tmp = tmp_path_factory.mktemp("replay")
    return {"osc": _run(tmp, linear_fmu, "osc"), "tmp": tmp, "fmu": linear_fmu}


def _recorded(log: Path) -> list[tuple[str, int, dict]]:
    """Every message of a finished log, read with the mcap library alone (the reference)."""
    return read_log_messages(log)


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


# ----------------------------------------------------------------------------------------------- info
def test_info_reports_the_run_its_signals_and_that_it_is_finished(logs):
    done = run_cli("replay", "info", str(logs["osc"]))
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "finished (summary and footer present)" in out
    assert "replay-osc" in out and "2010-03-01T00:00:00Z" in out and "gauss-seidel" in out
    assert "step 0.01 s" in out and "stop 2 s" in out
    assert "2010-03-01T00:00:00.000000000Z → 2010-03-01T00:00:02.000000000Z" in out
    assert "simulated 0 s → 2 s" in out
    assert "a.t_end_s  s " in out and "input" in out and "output" in out
    assert "b_per_s = 1.0, x0 = 1.0" in out and "t = 1 s: a.b_per_s = 2.0" in out
    assert "b.y → a.u" in out and "fmpy" in out and "git" in out


def test_info_json_matches_what_the_mcap_library_reads(logs, capsys):
    code, out, _ = _cli(capsys, "replay", "info", str(logs["osc"]), "--json")
    assert code == 0
    info = json.loads(out)
    messages = _recorded(logs["osc"])
    assert info["finished"] and info["cut_short"] is None
    assert info["message_count"] == len(messages)
    counts = {c["topic"]: c["messages"] for c in info["channels"]}
    assert counts == {t: sum(1 for m in messages if m[0] == t) for t in ("/events", "/a", "/b")}
    assert counts["/a"] == counts["/b"] == 201
    assert info["time_range"]["start_sim_s"] == 0.0 and info["time_range"]["end_sim_s"] == 2.0
    units = {s["signal"]: (s["unit"], s["causality"]) for s in info["signals"]}
    assert units["a.u"] == ("1", "input") and units["b.t_end_s"] == ("s", "output")
    with open(logs["osc"], "rb") as stream:
        guid = make_reader(stream).get_summary().channels[2].metadata["guid"]
    assert {f["guid"] for f in info["fmus"]} == {guid}
    assert info["fmus"][0]["parameters"] == {"b_per_s": 1.0, "x0": 1.0}
    assert info["scenario"]["name"] == "replay-osc" and info["scenario"]["record_every"] == 1
    assert info["attachments"][0]["name"] == "osc.toml"


# ----------------------------------------------------------------------------------------------- export
def _read_csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_export_writes_every_recorded_value_exactly(logs, tmp_path):
    output = tmp_path / "all.csv"
    done = run_cli("replay", "export", str(logs["osc"]), "-o", str(output))
    assert done.returncode == 0, done.stderr
    rows = _read_csv(output.read_text())
    messages = [m for m in _recorded(logs["osc"]) if m[0] != "/events"]
    assert list(rows[0]) == ["sim_time_s", "utc", "a.u", "a.y", "a.steps", "a.t_end_s",
                             "b.u", "b.y", "b.steps", "b.t_end_s"]
    assert len(rows) == 201  # a and b recorded at the same times share rows
    by_time: dict[int, dict[str, float]] = {}
    for topic, log_time, data in messages:
        by_time.setdefault(log_time, {}).update({f"{topic[1:]}.{k}": v for k, v in data.items()
                                                 if k != "sim_time_s"})
    for row, (log_time, values) in zip(rows, sorted(by_time.items()), strict=True):
        assert {k: float(row[k]) for k in values} == values  # exact: shortest round-trip decimals
        assert float(row["sim_time_s"]) == (log_time - 1267401600 * 10**9) / 1e9
    assert rows[100]["utc"] == "2010-03-01T00:00:01.000000000Z"


def test_export_selects_signals_by_glob_to_stdout(logs, capsys):
    code, out, _ = _cli(capsys, "replay", "export", str(logs["osc"]), "--signals", "b.*", "a.y")
    assert code == 0
    rows = _read_csv(out)
    assert list(rows[0]) == ["sim_time_s", "utc", "b.u", "b.y", "b.steps", "b.t_end_s", "a.y"]
    assert rows[0]["a.y"] == "1.0" and rows[1]["b.y"] == "-0.01"
    code, _, err = _cli(capsys, "replay", "export", str(logs["osc"]), "--signals", "c.*")
    assert code == 1 and "no signal of osc.mcap matches 'c.*'" in err and "a.u, a.y" in err


# ----------------------------------------------------------------------------------------------- plot
def test_plot_writes_a_multi_panel_png(logs, tmp_path, capsys):
    output = tmp_path / "plot.png"
    code, out, _ = _cli(capsys, "replay", "plot", str(logs["osc"]), "a.y", "b.y", "a.t_end_s", "-o", str(output))
    assert code == 0 and "3 signal(s)" in out
    import matplotlib.image

    image = matplotlib.image.imread(output)
    assert output.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert image.shape[0] > image.shape[1] * 0.6  # three stacked panels
    code, _, _ = _cli(capsys, "replay", "plot", str(logs["osc"]), "*.y", "--by-unit", "-o", str(tmp_path / "u.png"))
    assert code == 0 and (tmp_path / "u.png").stat().st_size > 10_000


@pytest.mark.parametrize("command", ["export", "plot"])
@pytest.mark.parametrize("where", ["/", "folder", "file/out"])
def test_an_output_that_is_a_folder_or_lies_under_a_file_is_one_error_and_nothing_is_written(logs, tmp_path, capsys,
                                                                                              command, where):
    """``replay export -o FOLDER`` was a traceback (IsADirectoryError), ``replay plot -o /`` wrote ``/.png`` and
    said it wrote ``/``: now each is the option's problem, exit 2 (outputs.check_outputs)."""
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("")
    target = where if where == "/" else str(tmp_path / where)
    code, _, err = _cli(capsys, "replay", command, str(logs["osc"]), *(["a.y"] if command == "plot" else []),
                          "-o", target)
    assert code == 2 and "1 problem in the output options:" in err and "-o: " in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder"] and not Path("/.png").exists()


def test_time_axis_scales_with_the_span():
    from orchestrator.replay.plot import time_scale

    assert time_scale(2.0) == (1.0, "s")
    assert time_scale(86_400.0) == (3600.0, "h")
    assert time_scale(30 * 86_400.0) == (86_400.0, "days")


# ----------------------------------------------------------------------------------------------- cut short
def test_a_log_truncated_in_its_data_is_read_up_to_its_last_complete_chunk(logs, tmp_path, capsys):
    data = logs["osc"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    code, out, err = _cli(capsys, "replay", "info", str(cut))
    assert code == 0
    assert "CUT SHORT: the file ends inside a Chunk record" in out and "was cut short" in err
    with open_log(cut) as log:
        assert not log.finished and 0 < log.channels["/a"].message_count < 201
        kept = log.channels["/a"].message_count
    code, out, _ = _cli(capsys, "replay", "export", str(cut), "--signals", "a.*")
    full = _read_csv(run_cli("replay", "export", str(logs["osc"]), "--signals", "a.*").stdout)
    rows = _read_csv(out)
    assert code == 0 and len(rows) == kept and rows == full[:kept]


def test_a_sigkilled_run_leaves_a_log_that_replays(logs, tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text(SCENARIO.format(stop=1e5, fmu=logs["fmu"], every=1, multiple_a=1, algorithm="jacobi"))
    log = tmp_path / "killed.mcap"
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(scenario), "--log", str(log),
                                "-q"], cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not (log.exists() and log.stat().st_size > 40_000):
            assert time.monotonic() < deadline and process.poll() is None, "the run did not write its log"
            time.sleep(0.05)
    finally:
        process.kill()
        process.wait(timeout=30)
    done = run_cli("replay", "info", str(log), "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert not info["finished"]
    assert "without the summary and footer" in info["cut_short"] or "ends inside" in info["cut_short"]
    assert info["message_count"] > 300
    drove = run_cli("replay", "drive", str(log), "--fmu", "b", "--json")
    assert drove.returncode == 0, drove.stdout + drove.stderr
    result = json.loads(drove.stdout)
    assert result["records"] > 150 and all(d["max_abs"] == 0.0 for d in result["deviations"])
    assert any("cut short" in note for note in result["notes"])


# ----------------------------------------------------------------------------------------------- not a log
def _foreign_mcap(path: Path) -> None:
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros1", library="some-robot-logger 2.1")
        schema = writer.register_schema("geometry_msgs/Pose", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/pose", "json", schema)
        writer.add_message(channel, log_time=1, data=b'{"x": 1}', publish_time=1)
        writer.finish()


BAD_FILES = {
    "empty": (lambda p: p.write_bytes(b""), "is empty (0 bytes): not an MCAP log"),
    "text": (lambda p: p.write_text("sim_time_s,a.y\n0,1\n"), "is not an MCAP file: it is a text file"),
    "foreign": (_foreign_mcap, "is an MCAP file but not a spacecosim log: it was written by "
                               "'some-robot-logger 2.1'"),
    "missing": (lambda p: None, "no such file"),
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_a_file_that_is_not_a_spacecosim_log_gets_a_clear_message(kind, tmp_path, capsys):
    path = tmp_path / f"{kind}.mcap"
    make, expected = BAD_FILES[kind]
    make(path)
    done = run_cli("replay", "info", str(path))
    assert done.returncode == 1 and expected in done.stderr and "Traceback" not in done.stderr
    assert done.stderr.startswith("spacecosim replay: error: ")
    for command in (["export"], ["plot", "a.y"], ["drive", "--fmu", "a"]):
        code, _, err = _cli(capsys, "replay", command[0], str(path), *command[1:])
        assert code == 1 and expected in err


# ----------------------------------------------------------------------------------------------- drive
def _drive(log: Path, *args: str) -> tuple[int, dict]:
    done = run_cli("replay", "drive", str(log), *args, "--json")
    assert done.returncode in (0, 3), done.stderr
    return done.returncode, json.loads(done.stdout)


def test_drive_reproduces_a_recorded_fmu_exactly(logs):
    for fmu in ("a", "b"):
        code, result = _drive(logs["osc"], "--fmu", fmu, "--tolerance", "0", "--rtol", "0")
        assert code == 0 and result["ok"] and result["exact"]
        assert result["steps"] == 200 and result["records"] == 201
        assert result["events_applied"] == (1 if fmu == "a" else 0)  # a.b_per_s = 2 at t = 1 s
        assert [d["max_abs"] for d in result["deviations"]] == [0.0, 0.0, 0.0]
        assert all(d["compared"] == 201 for d in result["deviations"])


def test_drive_detects_a_changed_parameter(logs):
    done = run_cli("replay", "drive", str(logs["osc"]), "--fmu", "a", "--set", "a.b_per_s=1.01")
    assert done.returncode == 3, done.stderr
    assert "DEVIATES: 1 of 3 output(s)" in done.stdout and "a.y" in done.stdout and "FAIL" in done.stdout
    code, result = _drive(logs["osc"], "--fmu", "a", "--set", "b_per_s=1.01")
    deviation = {d["signal"]: d for d in result["deviations"]}
    assert code == 3 and deviation["a.y"]["failures"] > 0 and deviation["a.steps"]["max_abs"] == 0.0
    assert 1e-4 < deviation["a.y"]["max_abs"] < 0.1
    code, result = _drive(logs["osc"], "--fmu", "a", "--set", "b_per_s=1.01", "--tolerance", "0.1")
    assert code == 0  # within a loose tolerance


def test_drive_is_exact_for_a_multi_rate_fmu_and_approximate_when_decimated(logs):
    multirate = _run(logs["tmp"], logs["fmu"], "multirate", multiple_a=2, algorithm="jacobi")
    code, result = _drive(multirate, "--fmu", "a", "--tolerance", "0", "--rtol", "0")
    assert code == 0 and result["steps"] == 100 and result["step_s"] == 0.02
    decimated = _run(logs["tmp"], logs["fmu"], "decimated", every=5)
    code, result = _drive(decimated, "--fmu", "a")
    deviation = {d["signal"]: d for d in result["deviations"]}
    assert code == 3 and not result["exact"] and any("decimated" in n or "every 5" in n for n in result["notes"])
    assert 0 < deviation["a.y"]["max_abs"] < 2e-3  # Real inputs interpolated between records
    code, _ = _drive(decimated, "--fmu", "a", "--tolerance", "2e-3")
    assert code == 0


def test_drive_with_another_fmu_file_and_bad_requests(logs, tmp_path):
    copy = tmp_path / "copy.fmu"
    shutil.copy(logs["fmu"], copy)
    code, result = _drive(logs["osc"], "--fmu", "b", "--fmu-path", str(copy))
    assert code == 0 and result["fmu_path"] == str(copy) and result["source"] == "given by --fmu-path"
    done = run_cli("replay", "drive", str(logs["osc"]), "--fmu", "c")
    assert done.returncode == 1 and "no FMU named 'c'; its FMUs are: a, b" in done.stderr
    done = run_cli("replay", "drive", str(logs["osc"]), "--fmu", "a", "--set", "nonsense=1")
    assert done.returncode == 1 and "has no variable 'nonsense'" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("tolerance", [["--rtol", "nan"], ["--tolerance", "nan"], ["--tolerance", "inf"],
                                       ["--rtol", "-1"]])
def test_drive_refuses_a_tolerance_that_is_not_a_finite_number_at_least_zero(logs, capsys, tolerance):
    """``--rtol nan`` was taken: every output then "deviated" (|Δ| ≤ nan is never true), exit 3."""
    code, _, err = _cli(capsys, "replay", "drive", str(logs["osc"]), "--fmu", "a", *tolerance)
    assert code == 1 and "--tolerance and --rtol must be finite numbers ≥ 0" in err, err
