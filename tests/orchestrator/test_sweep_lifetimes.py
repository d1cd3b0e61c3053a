"""A sweep's processes end with it, however it ends (issue 21, rows 8 and 9).

Row 8: after SIGKILL of a sweep whose case hangs, the fork server, the case, its FMU's worker and the resource
tracker kept running (still alive after 30 s). Row 9: ``spacecosim sweep`` started as a background job of a
script ignored SIGINT. The sweeps are real ``spacecosim sweep`` processes on the linear test FMU, whose case
never returns from a step (``fail_hang_at_s``); every process they start inherits a marker in its environment,
which is how the test lists what remains (``/proc/<pid>/environ``), whatever their parent is by then.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from helpers import REPO_ROOT, read_log_messages

SCENARIO = """\
[simulation]
name = "hang"
stop = 10.0
step = 0.01
isolation = "{isolation}"

[fmus.lin]
fmu = "{fmu}"
parameters = {{ a_per_s = -1.0, x0 = 1.0, fail_hang_at_s = 0.05 }}

[sweep]
name = "hang"
outputs = ["lin.y"]
"""


def tagged(tag: str) -> list[tuple[int, str]]:
    """(pid, command line) of every process whose environment holds ``SPACECOSIM_TEST_TAG=tag``."""
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/environ", "rb") as environ:
                if f"SPACECOSIM_TEST_TAG={tag}".encode() not in environ.read().split(b"\0"):
                    continue
            with open(f"/proc/{name}/cmdline", "rb") as cmdline:
                found.append((int(name), cmdline.read().replace(b"\0", b" ").decode(errors="replace")[:120]))
        except OSError:  # ended meanwhile, or not ours to read
            continue
    return found


def wait_for(condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"not within {timeout_s} s: {what}")


def start_sweep(tmp_path: Path, fmu: Path, isolation: str, tag: str, shell: bool = False) -> subprocess.Popen:
    path = tmp_path / "hang.toml"
    path.write_text(SCENARIO.format(fmu=fmu, isolation=isolation))
    command = [sys.executable, "-m", "orchestrator", "sweep", str(path), "--grid", "lin.x0=1", "-o",
               str(tmp_path / "out"), "-q", "--workers", "1"]
    if shell:  # a background job of a script: the shell starts it with SIGINT ignored, and prints its pid
        command = ["sh", "-c", '"$@" & echo $!; wait $!', "sh", *command]
    output = subprocess.PIPE if shell else subprocess.DEVNULL  # (the children of a killed sweep hold its pipes)
    scratch = tmp_path / "tmp"  # the system's temporary folder of the sweep and all it starts
    scratch.mkdir(exist_ok=True)
    return subprocess.Popen(command, cwd=REPO_ROOT, stdout=output, stderr=output, text=True,
                            env={**os.environ, "SPACECOSIM_TEST_TAG": tag, "TMPDIR": str(scratch)})


def hanging(tag: str, isolation: str) -> bool:
    """The case runs its hanging step: sweep, resource tracker, fork server, case (and the FMU's worker)."""
    return len(tagged(tag)) >= (5 if isolation == "process" else 4)


@pytest.mark.slow  # a sweep process killed with its case hanging; "none" waits for the 10 s watchdog
@pytest.mark.parametrize("isolation", ["process", "none"])
def test_a_killed_sweep_leaves_no_process_behind(tmp_path, linear_fmu, isolation):
    """isolation "process": the case gets SIGTERM when the fork server ends, stops its run at once (the FMU's
    worker is killed) and finishes its log. "none": the hanging FMU holds the case's own thread, so a watchdog
    kills the case 10 s (TIMEOUT_GRACE_S) after the sweep ended (slow)."""
    tag = uuid.uuid4().hex
    sweep = start_sweep(tmp_path, linear_fmu, isolation, tag)
    try:
        wait_for(lambda: hanging(tag, isolation), 60, f"the case hangs ({tagged(tag)})")
        sweep.send_signal(signal.SIGKILL)
        sweep.wait(timeout=10)
        remaining = []

        def none_left() -> bool:
            remaining[:] = tagged(tag)
            return not remaining

        wait_for(none_left, 20 if isolation == "process" else 30, f"every process ended; left: {remaining}")
    finally:
        for pid, _ in tagged(tag):  # what a failing test leaves: only this test's own processes
            os.kill(pid, signal.SIGKILL)
    # nor the FMU's extracted files: removed by the case process as it ends (SIGTERM), or by its watchdog
    # before it kills the process (multiprocessing's own pymp-* folder of the killed sweep process stays)
    assert not [p.name for p in (tmp_path / "tmp").iterdir() if not p.name.startswith("pymp-")]
    if isolation == "process":
        events = [v["message"] for topic, _, v in read_log_messages(tmp_path / "out/grid-0001.mcap")
                  if topic == "/events"]
        assert events[-1].startswith("interrupted by the user at t = ")  # a finished log


@pytest.mark.slow  # a sweep started from a shell, its case hanging, then SIGINT: 2–3 s
def test_sigint_stops_a_sweep_started_as_a_background_job(tmp_path, linear_fmu):
    probe = subprocess.run(["sh", "-c", "grep SigIgn /proc/self/status & wait"], capture_output=True, text=True)
    assert int(probe.stdout.split()[1], 16) & (1 << (signal.SIGINT - 1))  # a background job starts so
    tag = uuid.uuid4().hex
    shell = start_sweep(tmp_path, linear_fmu, "process", tag, shell=True)
    try:
        pid = int(shell.stdout.readline())
        wait_for(lambda: hanging(tag, "process"), 60, "the case hangs")
        os.kill(pid, signal.SIGINT)
        out, err = shell.communicate(timeout=30)
    finally:
        for found, _ in tagged(tag):
            os.kill(found, signal.SIGKILL)
    assert shell.returncode == 130, err
    assert "interrupted:" in err and "resume with: spacecosim sweep" in err and "Traceback" not in err


def test_a_second_sweep_into_the_same_folder_is_refused_and_unwritable_folders_are_problems(tmp_path, linear_fmu):
    """Two sweeps writing one folder at once would run each other's cases over each other's logs and records
    (the sweep's form of row 7); an output folder under a file was a traceback (row 6)."""
    from orchestrator.errors import SweepError
    from orchestrator.sweep.engine import LOCK_FILE, LocalRunner, lock_output_folder, run_sweep
    from orchestrator.sweep.plan import make_plan

    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(fmu=linear_fmu, isolation="none").replace(", fail_hang_at_s = 0.05", ""))
    out = tmp_path / "out"
    plan = make_plan(path, grid=["lin.x0=1"], output_dir=out)
    held = lock_output_folder(out)  # another sweep runs there now (this process)
    try:
        with pytest.raises(SweepError, match=f"another sweep running now \\(pid {os.getpid()}"):
            run_sweep(plan, LocalRunner(1), progress=False)
    finally:
        os.close(held)
    assert (out / LOCK_FILE).exists() and not list(out.glob("*.mcap"))  # nothing ran
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(SweepError, match=f"--output-dir: {a_file} is a file, not a folder"):
        make_plan(path, grid=["lin.x0=1"], output_dir=a_file)
