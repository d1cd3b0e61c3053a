"""A run never writes over a file it did not create (unless ``--overwrite``), never over the log it resumes from,
never into a log another run is writing; output paths that cannot be written are problems found before anything
runs (issue 21, rows 1, 6 and 7).

The runs are of the coupled oscillator of two linear test FMUs (tests/conftest.py), in this process through
``orchestrator.cli.main`` where a subprocess adds nothing; the second writer is another process (the lock is
the kernel's, per open file).
"""

from __future__ import annotations

import json
import os

import pytest
from helpers import read_log_messages

from orchestrator.checkpoint import last_checkpoint
from orchestrator.cli import main
from orchestrator.errors import CheckpointError, RecordingError
from orchestrator.execution import run_scenario
from orchestrator.recorder import McapRecorder
from orchestrator.scenario import load_scenario

INLINE = ["--set", 'simulation.isolation="none"', "-q"]  # the FMUs in this process: no worker to start


def test_resume_with_the_same_log_is_refused_and_the_log_is_left_as_it_is(oscillator, tmp_path, capsys):
    """Row 1: ``run S --resume L --log L`` used to exit 0 having written the resumed run over L."""
    path, log = oscillator(stop=1.0, step=0.05), tmp_path / "run.mcap"
    assert main(["run", str(path), "--log", str(log), "--checkpoint-every", "0.5", *INLINE]) == 0
    before = log.read_bytes()
    capsys.readouterr()
    for extra in ([], ["--overwrite"]):  # --overwrite does not make it the log to resume into either
        assert main(["run", str(path), "--resume", str(log), "--log", str(log), *INLINE, *extra]) == 1
        err = capsys.readouterr().err
        assert "--log: " in err and "is the log being resumed from" in err and "Traceback" not in err
    assert log.read_bytes() == before
    assert last_checkpoint(log).t_ns == 1_000_000_000  # still the first run's log, checkpoints and all


def test_an_existing_log_is_replaced_only_with_overwrite(oscillator, tmp_path, capsys):
    path, log = oscillator(stop=0.5, step=0.05), tmp_path / "kept.mcap"
    log.write_bytes(b"not a log of this run")
    assert main(["run", str(path), "--log", str(log), *INLINE]) == 1
    err = capsys.readouterr().err
    assert "exists: a run writes over an existing file only with --overwrite" in err and "Traceback" not in err
    assert log.read_bytes() == b"not a log of this run"
    assert main(["run", str(path), "--log", str(log), "--overwrite", *INLINE]) == 0
    assert any(topic == "/a" for topic, _, _ in read_log_messages(log))


def test_the_api_refuses_an_existing_log_and_the_resumed_log_itself(oscillator, tmp_path):
    scenario = load_scenario(oscillator(stop=0.5, step=0.05), {"simulation.isolation": "none"})
    log = tmp_path / "api.mcap"
    run_scenario(scenario, log_path=log, checkpoint_every_ns=200_000_000)
    with pytest.raises(RecordingError, match="the file exists"):
        run_scenario(scenario, log_path=log)
    with pytest.raises(CheckpointError, match="is the log the run resumes from"):
        run_scenario(scenario, log_path=log, resume=last_checkpoint(log), overwrite=True)
    assert last_checkpoint(log).t_ns == 400_000_000  # untouched


def test_a_log_being_written_is_locked_and_a_second_writer_is_refused_naming_the_first(oscillator, tmp_path,
                                                                                          run_cli):
    """Row 7: two runs given the same --log at once both reported success and only one log survived. The
    first writer here is this process (its recorder holds the lock while it writes); the second a `spacecosim
    run` of its own."""
    path, log = oscillator(stop=0.5, step=0.05), tmp_path / "shared.mcap"
    scenario = load_scenario(path)
    with McapRecorder(log, scenario.simulation.epoch_ns) as first:
        first.log(0, "the first run writes this log")
        for extra in ([], ["--overwrite"]):
            second = run_cli("run", path, "--log", log, "-q", *extra)
            assert second.returncode == 1, second.stderr
            assert f"being written by another run (pid {os.getpid()}" in second.stderr
            assert "Traceback" not in second.stderr
        with pytest.raises(RecordingError, match=f"another run is writing it \\(pid {os.getpid()}"):
            McapRecorder(log, scenario.simulation.epoch_ns, overwrite=True)  # the check when the file is opened
    events = [values["message"] for topic, _, values in read_log_messages(log) if topic == "/events"]
    assert events == ["the first run writes this log"]  # finished, and only the first writer's


def test_unwritable_output_paths_are_problems_of_validate_and_run_before_anything_runs(oscillator, tmp_path, capsys):
    """Row 6: a log, -o folder or --summary-json path that cannot be written gave a traceback."""
    path = oscillator(stop=0.5, step=0.05)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    a_folder = tmp_path / "a_folder"
    a_folder.mkdir()
    cases = {
        ("--log", str(a_file / "run.mcap")): f"{a_file} is a file, not a folder",
        ("--log", str(a_folder)): f"{a_folder} is a folder",
        ("-o", str(a_file)): f"{a_file} is a file, not a folder",
        ("--summary-json", str(a_file / "deep" / "s.json")): f"{a_file} is a file: no folder can be made under it",
        ("--summary-json", str(path)): "is a file of the scenario",
    }
    for (option, value), expected in cases.items():
        for command in ("validate", "run"):
            code = main([command, str(path), option, value, *INLINE[:2]])
            err = capsys.readouterr().err
            assert code == 1 and expected in err and "Traceback" not in err, (command, option, err)
    # every problem in one message, with the scenario's own
    code = main(["run", str(path), "--log", str(a_file / "x.mcap"), "--summary-json", str(a_folder),
                 "--set", "a.nope=1"])
    err = capsys.readouterr().err
    assert code == 1 and "3 problems in the scenario and its outputs" in err
    assert not list(tmp_path.glob("**/*.mcap"))  # nothing ran


def test_read_only_file_systems_are_problems_of_validate(oscillator, tmpfs, capsys):
    path, read_only = oscillator(stop=0.5, step=0.05), tmpfs(64 * 1024, read_only=True)
    for option, value in (("--log", read_only / "run.mcap"), ("-o", read_only / "logs"),
                          ("--summary-json", read_only / "s.json")):
        assert main(["validate", str(path), option, str(value)]) == 1
        err = capsys.readouterr().err
        assert f"{read_only} is on a read-only file system" in err and "Traceback" not in err


def test_the_summary_replaces_an_earlier_summary_but_not_another_file(oscillator, tmp_path, capsys):
    path, summary = oscillator(stop=0.5, step=0.05), tmp_path / "s.json"
    for _ in range(2):  # a script that runs again with the same --summary-json
        assert main(["run", str(path), "--no-record", "--summary-json", str(summary), *INLINE]) == 0
    assert json.loads(summary.read_text())["status"] == "completed"
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": true}')
    assert main(["run", str(path), "--no-record", "--summary-json", str(notes), *INLINE]) == 1
    assert "exists and is not a run summary" in capsys.readouterr().err
    assert notes.read_text() == '{"mine": true}'


def test_links_that_lead_nowhere_nul_names_fifos_and_devices_are_problems(oscillator, tmp_path, capsys):
    """Found by the fuzzing (tests/fuzz/edges.py): each passed the output check and then failed to open, or
    (a FIFO) would have waited for a reader for ever; /dev/null as --summary-json would have been replaced by a
    file (the summary is written whole through a temporary file renamed over it)."""
    path = oscillator(stop=0.5, step=0.05)
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    os.mkfifo(tmp_path / "fifo")
    cases = {str(tmp_path / "loop" / "x.mcap"): "is a symbolic link that leads nowhere (broken, or a loop)",
             str(tmp_path / "bad\0name.mcap"): "cannot be used as a file name (it holds a NUL character)",
             str(tmp_path / "fifo"): "is not a regular file (a device, a FIFO, …)",
             "/dev/null": "is not a regular file"}
    for log, expected in cases.items():
        for extra in ([], ["--overwrite"]):
            assert main(["validate", str(path), "--log", log, *extra]) == 1
            err = capsys.readouterr().err
            assert expected in err and "Traceback" not in err, (log, err)
        with pytest.raises(RecordingError):
            McapRecorder(log, 0, overwrite=True).close()  # the check when the file is opened
    assert main(["run", str(path), "--no-record", "--summary-json", "/dev/null", *INLINE]) == 0
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")  # still the device


@pytest.mark.parametrize("argv", [["table1", "--csv", "{folder}"], ["table1", "--csv", "{file}/x.csv"],
                                  ["radiation-study", "--plot", "{folder}"], ["radiation-study", "--csv", "{file}/x"],
                                  ["sensitivity", "{scenario}", "-n", "2", "--json", "{file}/x.json"]])
def test_a_study_refuses_an_unwritable_result_file_before_any_case_runs(tmp_path, oscillator, capsys, argv):
    """The studies write their tables and plots at the end: ``table1 --csv FOLDER`` ran the whole table, then
    ended in a traceback (IsADirectoryError). Each such file is now checked first (outputs.check_outputs), and
    the command's output folder stays empty."""
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("")
    args = [a.format(folder=tmp_path / "folder", file=tmp_path / "file", scenario=oscillator) for a in argv]
    code = main([*args, "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and f"- (command line): {args[-2]}: " in err, err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_the_demo_refuses_an_output_folder_that_is_a_file_before_it_runs(tmp_path, capsys):
    """``spacecosim demo -o FILE`` ran nothing and ended in a traceback (FileExistsError from mkdir)."""
    (tmp_path / "file").write_text("")
    code = main(["demo", "-o", str(tmp_path / "file")])
    err = capsys.readouterr().err
    assert code == 2 and f"--output-dir: {tmp_path / 'file'} is a file, not a folder" in err, err
