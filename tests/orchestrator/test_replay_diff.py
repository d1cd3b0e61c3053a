"""``spacecosim replay diff`` on the logs of real runs: the linear test FMU (two coupled instances, run in this
process through ``orchestrator.cli.main``, ``isolation = "none"``) and mock slaves written by the real recorder;
damaged, cut-short and foreign files; hostile input (hypothesis).

Every expected number is computed independently of the code under test: the Gauss–Seidel recurrence of the
coupled oscillator (x1 += h·b1·x2, then x2 += h·b2·x1, which is what the FMU computes with a = 0), the exact
doubling of a linear system's response when its initial state is doubled (multiplication by 2 is exact in
IEEE arithmetic), and the values of the logs read back with the ``mcap`` library alone.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import pytest
from helpers import read_log_messages, run_cli, run_python
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import Writer
from mock_systems import run_mocks

from orchestrator.cli import main
from orchestrator.replay.reader import open_log
from orchestrator.slaves import MockSlave

SCENARIO = """
[simulation]
name = "diff-osc"
epoch = "2010-03-01T00:00:00Z"
stop = {stop}
step = {step}
algorithm = "gauss-seidel"
isolation = "none"

[fmus.a]
fmu = "{fmu}"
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

[record]
every = {every}
signals = {signals}
chunk_size_bytes = 2048
"""
H = 0.01  # s, the step of the reference run
STOP = 2.0  # s


def _cli(*args) -> tuple[int, str, str]:
    """``spacecosim ARGS`` in this process: (exit code, stdout, stderr); a traceback fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as stop:  # argparse's usage errors
            code = stop.code
    return code, out.getvalue(), err.getvalue()


def _diff(a: Path, b: Path, *options) -> tuple[int, dict]:
    code, out, err = _cli("replay", "diff", a, b, "--json", *options)
    assert "Traceback" not in err
    return code, json.loads(out)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, linear_fmu):
    """``run(name, *set_options, step=, stop=, every=, signals=)``: a log of the coupled oscillator, made once."""
    folder = tmp_path_factory.mktemp("diff")
    made: dict[str, Path] = {}

    def run(name: str, *overrides: str, step: float = H, stop: float = STOP, every: int = 1,
            signals: str = '["*"]') -> Path:
        if name not in made:
            scenario = folder / f"{name}.toml"
            scenario.write_text(SCENARIO.format(stop=stop, step=step, every=every, signals=signals, fmu=linear_fmu))
            log = folder / f"{name}.mcap"
            sets = [arg for text in overrides for arg in ("--set", text)]
            code, _, err = _cli("run", scenario, "--log", log, "-q", *sets)
            assert code == 0, err
            made[name] = log
        return made[name]

    return run


def _seidel(steps: int, h: float, b1: float = 1.0, x1: float = 1.0) -> list[tuple[float, float]]:
    """(x1, x2) after 0..steps Gauss–Seidel steps of the coupled FMUs (x2(0) = 0, b2 = −1)."""
    x2, out = 0.0, [(x1, 0.0)]
    for _ in range(steps):
        x1 = x1 + h * b1 * x2
        x2 = x2 + h * -1.0 * x1
        out.append((x1, x2))
    return out


# ----------------------------------------------------------------------------------------------- equal, different


def test_the_same_scenario_twice_is_equal(runs):
    code, result = _diff(runs("ref"), runs("again"))
    assert code == 0 and result["equal"]
    assert result["common_times"] == result["a"]["times"] == result["b"]["times"] == round(STOP / H) + 1
    assert {s["signal"] for s in result["signals"]} == {f"{f}.{v}" for f in "ab" for v in ("u", "y", "steps",
                                                                                          "t_end_s")}
    assert all(s["beyond"] == 0 and s["max_abs"] == 0 and s["compared"] == 201 for s in result["signals"])
    assert [d["what"] for d in result["settings"]] == ["scenario file"]  # ref.toml and again.toml: reported only
    code, out, _ = _cli("replay", "diff", runs("ref"), runs("again"))
    assert code == 0 and "EQUAL: 8 signal(s) identical at 201 common time(s)" in out


def test_a_changed_parameter_differs_from_the_time_the_recurrence_says(runs):
    """--set a.b_per_s=1.01: the first step leaves x1 alone (x2(0) = 0), so the first difference is at the step
    where the recurrences of the two gains first part, computed here."""
    reference, changed = _seidel(round(STOP / H), H), _seidel(round(STOP / H), H, b1=1.01)
    first_k = next(k for k, (r, c) in enumerate(zip(reference, changed, strict=True)) if r != c)
    code, result = _diff(runs("ref"), runs("gain", "a.b_per_s=1.01"))
    assert code == 1 and not result["equal"]
    assert result["first_difference"] == {"signal": "a.y", "t_s": first_k * round(H * 1e9) / 1e9}
    y = next(s for s in result["signals"] if s["signal"] == "a.y")
    assert y["a_there"] == reference[first_k][0] and y["b_there"] == changed[first_k][0]
    assert y["first_beyond_s"] == first_k * round(H * 1e9) / 1e9
    steps = next(s for s in result["signals"] if s["signal"] == "a.steps")
    assert steps["ok"] and steps["max_abs"] == 0  # the step counter does not depend on the gain
    assert {"what": "a.b_per_s (start value)", "a": 1.0, "b": 1.01} in result["settings"]
    code, out, _ = _cli("replay", "diff", runs("ref"), runs("gain", "a.b_per_s=1.01"))
    assert code == 1 and f"first a.y at t = {first_k * H:g} s" in out and "a.b_per_s (start value)" in out


def test_tolerances_on_a_known_difference(runs):
    """x0 = 2 instead of 1 doubles every state and input exactly (a linear system; ×2 is exact in floating
    point): Δ = |a| and max(|a|, |b|) = 2|a| for y and u, so the relative Δ is exactly 0.5; steps and t_end_s
    are equal. m = max |a| over the log (read with the mcap library) is the largest Δ."""
    a_log, b_log = runs("ref"), runs("double", "a.x0=2.0")
    a_values = [m for topic, _, m in read_log_messages(a_log) if topic in ("/a", "/b")]
    b_values = [m for topic, _, m in read_log_messages(b_log) if topic in ("/a", "/b")]
    assert all(vb["y"] == 2 * va["y"] and vb["u"] == 2 * va["u"] for va, vb in zip(a_values, b_values,
                                                                                   strict=True))
    m = max(abs(v[name]) for v in a_values for name in ("u", "y"))
    code, result = _diff(a_log, b_log)
    assert code == 1 and result["first_difference"]["t_s"] == 0.0  # a.y = x0 at t0
    moved = {s["signal"]: s for s in result["signals"] if s["signal"].endswith((".y", ".u"))}
    assert max(s["max_abs"] for s in moved.values()) == m
    assert all(s["max_rel"] == 0.5 for s in moved.values())
    assert _diff(a_log, b_log, "--rtol", "0.5")[0] == 0  # |a| ≤ 0.5·2|a|: on the bound, which passes
    assert _diff(a_log, b_log, "--rtol", "0.4999")[0] == 1
    assert _diff(a_log, b_log, "--atol", repr(m))[0] == 0
    assert _diff(a_log, b_log, "--atol", repr(m * 0.999))[0] == 1
    # atol + rtol·max(|a|, |b|), summed: m/2 + 0.25·2|a| ≥ |a| wherever |a| ≤ m (max(m/2, 0.25·2|a|) would not be)
    assert _diff(a_log, b_log, "--atol", repr(m / 2), "--rtol", "0.25")[0] == 0
    assert _diff(a_log, b_log, "--atol", repr(m / 2 * 0.999), "--rtol", "0.25")[0] == 1
    assert _diff(b_log, a_log, "--rtol", "0.5")[0] == 0  # symmetric


def test_different_step_grids_are_compared_on_their_common_times(runs):
    """Steps of 0.01 s and 0.02 s share every other time; the first common time after t0 where the
    recurrences of the two steps part is the first difference."""
    fine, coarse = _seidel(200, 0.01), _seidel(100, 0.02)
    first_k = next(k for k in range(101) if fine[2 * k] != coarse[k])
    code, result = _diff(runs("ref"), runs("coarse", step=0.02))
    assert code == 1
    assert (result["a"]["times"], result["b"]["times"], result["common_times"]) == (201, 101, 101)
    assert result["same_span"] and result["first_difference"]["t_s"] == first_k * 0.02
    assert {"what": "step [s]", "a": 0.01, "b": 0.02} in result["settings"]
    assert all(s["compared"] == 101 for s in result["signals"])


def test_a_log_recorded_less_often_equals_on_its_times(runs):
    code, result = _diff(runs("ref"), runs("every2", every=2))
    assert code == 0 and result["common_times"] == 101 and result["b"]["times"] == 101
    assert {"what": "record every", "a": 1, "b": 2} in result["settings"]  # reported, not a difference


def test_a_shorter_run_is_not_equal_even_where_it_agrees(runs):
    code, result = _diff(runs("ref"), runs("short", stop=1.0))
    assert code == 1 and not result["same_span"] and result["first_difference"] is None
    assert result["common_times"] == 101 and all(s["ok"] for s in result["signals"])
    code, out, _ = _cli("replay", "diff", runs("ref"), runs("short", stop=1.0))
    assert "DIFFERENT: A spans t = 0 s → 2 s, B t = 0 s → 1 s" in out


def test_a_signal_in_one_log_only(runs):
    code, result = _diff(runs("ref"), runs("fewer", signals='["a.*", "b.y", "b.u"]'))
    assert code == 1 and result["only_in_a"] == ["b.steps", "b.t_end_s"] and result["only_in_b"] == []
    assert all(s["ok"] for s in result["signals"])
    code, out, _ = _cli("replay", "diff", runs("ref"), runs("fewer", signals='["a.*", "b.y", "b.u"]'))
    assert "only in A  2 signal(s): b.steps, b.t_end_s" in out and "2 signal(s) in one log only" in out


# ----------------------------------------------------------------------------------------------- value kinds


def _kinds(tmp: Path, name: str, *, flag_from: int, label_from: int, count_offset: int, nan_from: int) -> Path:
    """A log of one mock slave with a Boolean, a String, an Integer and a Real output (the real recorder)."""

    def step(t_s, h_s, v):
        v["k"] += 1

    slave = MockSlave("m", state={"k": 0}, on_step=step,
                      outputs={"flag": lambda t, v: v["k"] >= flag_from,
                               "label": lambda t, v: "late" if v["k"] >= label_from else "early",
                               "count": lambda t, v: v["k"] + (count_offset if v["k"] >= 10 else 0),
                               "x": lambda t, v: math.nan if v["k"] >= nan_from else 1.0},
                      output_types={"flag": "Boolean", "label": "String", "count": "Integer"})
    folder = tmp / name
    folder.mkdir()
    run_mocks({"m": slave}, folder, connections=(), step_s=0.25, stop_s=5.0)
    return folder / "mock.mcap"


def test_booleans_strings_integers_and_nan(tmp_path):
    """Step 0.25 s: a change from step k on is first seen at t = 0.25·k."""
    a = _kinds(tmp_path, "a", flag_from=4, label_from=6, count_offset=0, nan_from=8)
    same = _kinds(tmp_path, "same", flag_from=4, label_from=6, count_offset=0, nan_from=8)
    code, result = _diff(a, same)
    assert code == 0, result  # NaN = NaN from step 8 on
    b = _kinds(tmp_path, "b", flag_from=5, label_from=7, count_offset=3, nan_from=12)
    code, result = _diff(a, b)
    by = {s["signal"]: s for s in result["signals"]}
    assert code == 1
    assert (by["m.flag"]["first_beyond_s"], by["m.flag"]["beyond"], by["m.flag"]["max_abs"]) == (1.0, 1, None)
    assert (by["m.flag"]["a_there"], by["m.flag"]["b_there"]) == (True, False)
    label, count = by["m.label"], by["m.count"]
    assert (label["first_beyond_s"], label["a_there"], label["b_there"]) == (1.5, "late", "early")
    assert (count["type"], count["max_abs"], count["first_beyond_s"], count["a_there"]) == ("integer", 3, 2.5, 10)
    assert by["m.x"]["first_beyond_s"] == 2.0 and by["m.x"]["max_abs"] == "inf"  # NaN against 1.0: beyond any
    within = {s["signal"]: s["ok"] for s in _diff(a, b, "--atol", "3")[1]["signals"]}
    assert within == {"m.count": True, "m.flag": False, "m.label": False, "m.x": False}  # the Integer within 3
    assert not _diff(a, b, "--atol", "1e300")[1]["equal"]  # Booleans, Strings and NaN take no tolerance
    assert result["first_difference"] == {"signal": "m.flag", "t_s": 1.0}


# ----------------------------------------------------------------------------------------------- provenance


def test_provenance_differences_are_informational(runs, tmp_path):
    """The same run with another OpenBLAS kernel and one BLAS thread (a subprocess: both are chosen when the
    library loads): equal, and the log's provenance says which kernel and how many threads."""
    import platform

    if platform.machine() != "x86_64":
        pytest.skip("OPENBLAS_CORETYPE=Nehalem names an x86-64 kernel")
    scenario = runs("ref").with_suffix(".toml")
    log = tmp_path / "nehalem.mcap"
    # another kernel and thread count than the reference run's (the suite may itself run under OPENBLAS_CORETYPE,
    # and a test before may have set OPENBLAS_NUM_THREADS in this process: Dask's nanny does)
    with open_log(runs("ref")) as reference:
        here = {e["filepath"]: e["num_threads"] for e in reference.provenance.threadpools}
        environment = reference.provenance.environment
    kernel = "Sandybridge" if environment.get("OPENBLAS_CORETYPE", "").lower() == "nehalem" else "Nehalem"
    threads = "2" if environment.get("OPENBLAS_NUM_THREADS") == "1" else "1"
    other = {"OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": threads}
    done = run_cli("run", scenario, "--log", log, "-q", env=other)
    assert done.returncode == 0, done.stderr
    code, result = _diff(runs("ref"), log)
    assert code == 0 and result["equal"]
    # what the FMUs' processes load, seen independently: numpy and scipy.linalg imported, same environment
    seen = run_python("import json, numpy, scipy.linalg, threadpoolctl; print(json.dumps(threadpoolctl."
                      "threadpool_info()))", env=other)
    with open_log(log) as recorded:
        assert sorted(recorded.provenance.threadpools, key=lambda e: e["filepath"]) == sorted(
            json.loads(seen.stdout), key=lambda e: e["filepath"])
    provenance = {d["what"]: d["b"] for d in result["provenance"]}
    assert provenance["$OPENBLAS_CORETYPE"] == kernel and provenance["$OPENBLAS_NUM_THREADS"] == threads
    assert provenance["blas in numpy.libs kernel"].lower() == kernel.lower()
    # OpenBLAS takes at most as many threads as the process may use CPUs (CI may give it one): the thread count
    # is a difference where the two runs' libraries really ran with different counts, as seen independently
    there = {e["filepath"]: e["num_threads"] for e in json.loads(seen.stdout)}
    numpy_blas = next(path for path in there if Path(path).parent.name == "numpy.libs")
    if there[numpy_blas] != here[numpy_blas]:
        assert provenance["blas in numpy.libs threads"] == there[numpy_blas]
    else:
        assert "blas in numpy.libs threads" not in provenance
    code, out, _ = _cli("replay", "info", log)
    plural = "thread" if there[numpy_blas] == 1 else "threads"
    assert code == 0 and f"kernel {kernel}, {there[numpy_blas]} {plural} (pthreads)" in out
    assert f"OPENBLAS_CORETYPE={kernel}" in out
    code, out, _ = _cli("replay", "info", log, "--json")
    assert json.loads(out)["provenance"]["environment"] == other
    code, out, _ = _cli("replay", "diff", runs("ref"), log)
    assert "provenance that differs (informational)" in out and "EQUAL" in out


def test_a_log_without_provenance_says_so(runs, tmp_path):
    """An older log (no ``provenance`` record): ``info`` says so; ``diff`` reports it, informational."""
    from mcap.reader import make_reader

    old = tmp_path / "old.mcap"
    with open(runs("ref"), "rb") as stream, open(old, "wb") as out:
        reader = make_reader(stream)
        writer = Writer(out)
        writer.start(profile="", library="spacecosim")
        summary = reader.get_summary()
        schemas = {i: writer.register_schema(s.name, s.encoding, s.data) for i, s in summary.schemas.items()}
        channels = {i: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], c.metadata)
                    for i, c in summary.channels.items()}
        for _, channel, message in reader.iter_messages():
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        for record in reader.iter_metadata():
            if record.name != "provenance":
                writer.add_metadata(record.name, record.metadata)
        writer.finish()
    code, out, _ = _cli("replay", "info", old)
    assert code == 0 and "numerics     not recorded (a log written before spacecosim recorded" in out
    code, result = _diff(runs("ref"), old)
    assert code == 0 and {"what": "provenance record", "a": "recorded",
                          "b": "not recorded (an older log)"} in result["provenance"]


# ----------------------------------------------------------------------------------------------- errors


def _one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spacecosim replay diff: error: "), err
    assert all(n in lines[0] for n in needles), err


def test_files_that_cannot_be_compared_are_one_line_errors(runs, tmp_path):
    good = runs("ref")
    (tmp_path / "text.mcap").write_text("hello, world\n")
    (tmp_path / "empty.mcap").write_bytes(b"")
    damaged = bytearray(good.read_bytes())
    damaged[len(damaged) // 3] ^= 0x10
    (tmp_path / "damaged.mcap").write_bytes(bytes(damaged))
    foreign = tmp_path / "robot.mcap"
    with open(foreign, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros1", library="my-robot 2.0")
        writer.finish()
    for name, needles in (("text.mcap", ("not an MCAP file",)), ("empty.mcap", ("is empty",)),
                          ("damaged.mcap", ("is damaged", "compares intact logs only")),
                          ("robot.mcap", ("not a spacecosim log",)), ("missing.mcap", ("no such file",))):
        _one_line_error(*_cli("replay", "diff", good, tmp_path / name)[::2], *needles)
        _one_line_error(*_cli("replay", "diff", tmp_path / name, good)[::2], *needles)
    _one_line_error(*_cli("replay", "diff", good, tmp_path)[::2], "is a folder")
    _one_line_error(*_cli("replay", "diff", good, good, "--rtol", "-1")[::2], "--rtol must be a finite number")
    _one_line_error(*_cli("replay", "diff", good, good, "--atol", "nan")[::2], "--atol must be a finite number")


def test_a_log_cut_short_is_compared_up_to_where_it_ends(runs, tmp_path):
    good = runs("ref")
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    code, out, err = _cli("replay", "diff", good, cut, "--json")
    result = json.loads(out)
    assert code == 1 and result["b"]["status"] == "cut short" and not result["same_span"]
    assert 0 < result["common_times"] < 201 and all(s["ok"] for s in result["signals"])
    assert "was cut short" in err


def test_the_command_line_exit_codes(runs, tmp_path):
    """One subprocess: what a script sees (0 equal, 1 different, 2 unreadable)."""
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    done = run_cli("replay", "diff", runs("ref"), tmp_path / "junk.mcap")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


# ----------------------------------------------------------------------------------------------- hostile input

OPTIONS = ["--rtol", "--atol", "--json", "--all", "--bogus", "-x", "--rtol=1e-3", "--", "-1", "1e999", "nan",
           "inf", "0", "1e-300", "abc", "", "\x00", "é", "5"]


@settings(max_examples=80, derandomize=True, database=None, deadline=None,
          suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_hostile_input_never_ends_in_a_traceback(data, tmp_path_factory, linear_fmu):
    """Random bytes (with or without the MCAP magic), truncated logs and random options: an exit code of 0, 1
    or 2, never a traceback; a file that cannot be read is exit 2 with one line."""
    folder = tmp_path_factory.getbasetemp() / "diff-hostile"
    good = folder / "good.mcap"
    if not good.exists():
        folder.mkdir(exist_ok=True)
        scenario = folder / "osc.toml"
        scenario.write_text(SCENARIO.format(stop=0.5, step=0.01, every=1, signals='["*"]', fmu=linear_fmu))
        assert _cli("run", scenario, "--log", good, "-q")[0] == 0
    written = good.read_bytes()
    kind = data.draw(st.sampled_from(["bytes", "magic+bytes", "truncated", "options"]), label="kind")
    other = folder / "other.mcap"
    if kind == "bytes":
        other.write_bytes(data.draw(st.binary(max_size=300)))
    elif kind == "magic+bytes":
        other.write_bytes(b"\x89MCAP0\r\n" + data.draw(st.binary(max_size=300)))
    elif kind == "truncated":
        other.write_bytes(written[:data.draw(st.integers(0, len(written) - 1), label="cut at")])
    else:
        other.write_bytes(written)
    options = data.draw(st.lists(st.sampled_from(OPTIONS), max_size=5), label="options") if kind == "options" else []
    first = data.draw(st.booleans(), label="other first")
    pair = (other, good) if first else (good, other)
    try:
        code, out, err = _cli("replay", "diff", *pair, *options)
    except Exception as exc:  # noqa: BLE001 - exactly what this test looks for
        pytest.fail(f"{kind} {options}: {type(exc).__name__}: {exc}")
    assert code in (0, 1, 2) and "Traceback" not in err, (kind, options, err)
    if kind in ("bytes", "magic+bytes"):
        _one_line_error(code, err)
    elif kind == "truncated":
        if code == 2:
            _one_line_error(code, err)
        else:
            assert "was cut short" in err  # compared up to where it ends
    elif code == 2:  # an option: a usage error (argparse: usage and one error line) or a tolerance refused
        assert "error:" in err.strip().splitlines()[-1]
    else:
        assert code == 0 and ("EQUAL" in out or json.loads(out)["equal"])  # the same log twice
