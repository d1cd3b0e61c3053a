"""A log that cannot be written any more ends the run at once, as failed, with one message and exit code 74; what
can be closed is closed and the summary is written, to stderr when its own path fails (issue 21, row 5: the
disk filled, the run went on to its end printing 25 082 "error logging message" lines, then a traceback).

A full disk is a real one: a tmpfs of 192 KiB (skipped where this machine cannot mount one), and, where no
mount is possible, a file size limit (``RLIMIT_FSIZE``: writes past it fail with EFBIG) in a subprocess.
"""

from __future__ import annotations

import json

import pytest

from orchestrator.cli import main
from orchestrator.replay.reader import open_log

STEPS = 20_000  # the log of the whole run would take some 3 MB: far more than the file system holds


def long_run(oscillator) -> str:
    path = oscillator(stop=STEPS * 0.01, step=0.01)
    path.write_text(path.read_text() + 'compression = "none"\nchunk_size_bytes = 4096\n')  # into [record]
    return str(path)


def test_a_full_disk_stops_the_run_at_once_with_one_message(oscillator, tmpfs, tmp_path, capsys):
    full = tmpfs(192 * 1024)
    log, summary = full / "run.mcap", tmp_path / "summary.json"
    code = main(["run", long_run(oscillator), "--log", str(log), "--summary-json", str(summary), "-q",
                 "--set", 'simulation.isolation="none"'])
    err = capsys.readouterr().err
    assert code == 74, err
    assert "No space left on device (ENOSPC)" in err and f"cannot write the log {log}" in err
    assert "error logging message" not in err and "Traceback" not in err and len(err.splitlines()) == 1
    written = json.loads(summary.read_text())
    assert written["status"] == "failed" and "ENOSPC" in written["message"]
    assert written["statistics"]["steps"] < STEPS // 4  # stopped when the disk filled, not at the end
    with open_log(log) as opened:  # every complete chunk before the failure reads
        assert opened.status == "cut short"
        assert sum(1 for m in opened.messages() if m.channel.topic == "/a") > 100


def test_a_summary_that_cannot_be_written_goes_to_stderr(oscillator, tmpfs, capsys):
    full = tmpfs(192 * 1024)
    code = main(["run", long_run(oscillator), "--log", str(full / "run.mcap"), "--summary-json",
                 str(full / "summary.json"), "-q", "--set", 'simulation.isolation="none"'])
    err = capsys.readouterr().err
    assert code == 74 and "Traceback" not in err
    assert f"cannot write the summary to {full / 'summary.json'}: No space left on device (ENOSPC); here it is:" in err
    shown, _ = json.JSONDecoder().raw_decode(err[err.index("here it is:\n") + len("here it is:\n"):])
    assert shown["status"] == "failed" and not (full / "summary.json").exists()
    assert not list(full.glob(".*.tmp"))  # the partial summary was removed


def test_a_write_error_without_a_small_file_system_file_size_limit(oscillator, tmp_path, run_python):
    """The same on any machine: writes past RLIMIT_FSIZE fail with EFBIG (SIGXFSZ ignored), in a process of
    its own. The CLI's exit code and output are those of a full disk."""
    log = tmp_path / "limited.mcap"
    done = run_python(f"""
        import resource, signal, sys
        from orchestrator.cli import main
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, resource.RLIM_INFINITY))
        sys.exit(main(["run", {long_run(oscillator)!r}, "--log", {str(log)!r}, "-q",
                       "--set", 'simulation.isolation="none"']))  # (the limit is on shared memory too)
    """)
    assert done.returncode == 74, done.stderr
    assert "File too large (EFBIG)" in done.stderr and "at simulated time t = " in done.stderr
    assert "error logging message" not in done.stderr and "Traceback" not in done.stderr
    with open_log(log) as opened:
        assert opened.status == "cut short"


@pytest.mark.parametrize("when", ["before the run", "during set-up"])
def test_a_log_that_fails_at_its_first_write_is_a_clear_error(oscillator, tmpfs, capsys, when):
    """A file system too small for even the log's header and metadata: the run never starts stepping."""
    full = tmpfs(8192)
    (full / "filler").write_bytes(b"\0" * (8192 if when == "before the run" else 4096))
    code = main(["run", long_run(oscillator), "--log", str(full / "run.mcap"), "-q", "--set",
                 'simulation.isolation="none"'])
    err = capsys.readouterr().err
    assert code in (1, 74) and "No space left on device" in err and "Traceback" not in err
