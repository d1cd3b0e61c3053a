"""``spacecosim sweep --checkpoint-every``: a case that did not finish continues from its last checkpoint.

The cases are made to stop mid-run deterministically: a test FMU sleeps 0.2 s in every step from
``slow_at_s`` on while its marker file does not exist, so with ``--case-timeout`` the cases time out after
their first checkpoints (which come at the fast start). The test then creates the marker and resumes the
sweep (the same command): the marker is not a parameter, so the cases, their hashes and the scenario digest
of their checkpoints are the same. Real FMUs built by pythonfmu, real case processes, a real Dask cluster.
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import pytest
from helpers import run_cli

from orchestrator.build import FmuSource, build_fmu
from orchestrator.checkpoint import last_checkpoint
from orchestrator.logformat import CHECKPOINT_MEDIA_TYPE, CHECKPOINT_PREFIX

pytestmark = pytest.mark.slow  # sweeps whose cases time out after 6 s, resumed: 4-7 s each

NS = 1_000_000_000

PAUSE_FMU = '''\
import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class ScTestPause(Fmi2Slave):
    description = "x' = a x, slow from slow_at_s on while its marker file is missing (spacecosim test fixture)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a_per_s = -1.0
        self.x0 = 1.0
        self.marker = ""
        self.slow_at_s = -1.0
        self.y = 0.0
        self.steps = 0.0
        for name in ("a_per_s", "x0", "slow_at_s"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(String("marker", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed, description="fast once this file exists"))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Real("steps", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self) -> None:
        self.y = self.x0

    def do_step(self, current_time, step_size):
        if 0 <= self.slow_at_s <= current_time + 1e-9 and not os.path.exists(self.marker):
            time.sleep(0.2)
        self.y = self.y * math.exp(self.a_per_s * step_size) + 1e-3 * math.sin(current_time)
        self.steps += 1
        return True
'''

SCENARIO = """\
[simulation]
name = "pause"
stop = 1.0
step = 0.01

[fmus.p]
fmu = "{fmu}"
parameters = {{ a_per_s = -1.0, x0 = 1.0, marker = "{marker}", slow_at_s = 0.3 }}

[sweep]
name = "pause"
outputs = ["p.y", "p.steps"]
"""


@pytest.fixture(scope="module")
def pause_fmu(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("pause")
    script = folder / "sc_test_pause.py"
    script.write_text(PAUSE_FMU)
    return build_fmu(FmuSource("sc_test_pause", script, (), ("handle-state", "serialize-state")),
                     target=folder / "pause.fmu").path


def scenario(folder: Path, fmu: Path) -> tuple[Path, Path]:
    """The scenario and its marker file (missing: the cases are slow after 0.3 s)."""
    path, marker = folder / "pause.toml", folder / "marker"
    path.write_text(SCENARIO.format(fmu=fmu, marker=marker))
    return path, marker


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def records(folder: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


GRID = ("--grid", "p.a_per_s=-1,-2")


def interrupted_then_resumed(tmp_path: Path, path: Path, marker: Path, *engine: str, timeout_s: float = 6) -> Path:
    """A sweep whose two cases time out after their checkpoints, then the same sweep resumed; its folder."""
    out = tmp_path / "out"
    args = ("sweep", str(path), *GRID, "--checkpoint-every", "0.1", "-o", str(out), *engine)
    # 6 s: the case's start (its FMU's worker) and the fast steps to t = 0.3 s take 1-2 s on two busy cores; the
    # limit counts from the case's start, not its fork server's; the slow steps after it would take 14 s
    first = run_cli(*args, "--case-timeout", str(timeout_s))
    assert first.returncode == 1, first.stderr
    assert [r["status"] for r in read_table(out / "results.csv")] == ["timed out"] * 2
    for case in ("grid-0001", "grid-0002"):
        assert last_checkpoint(out / f"{case}.mcap").t_ns >= round(0.3 * NS)
    marker.touch()
    resumed = run_cli(*args)
    assert resumed.returncode == 0, resumed.stderr
    assert "2 ok, 0 failed, 0 already done, 2 run" in resumed.stdout and "2 resumed from a checkpoint" in resumed.stdout
    assert "Traceback" not in resumed.stderr and "restarted" not in resumed.stderr
    return out


def assert_same_as_uninterrupted(out: Path, reference: Path) -> None:
    rows, whole = read_table(out / "results.csv"), read_table(reference / "results.csv")
    assert [r["status"] for r in rows] == ["completed"] * 2
    for row, ref in zip(rows, whole, strict=True):
        assert (row["case"], row["p.y"], row["p.steps"], row["hash"]) == (ref["case"], ref["p.y"], ref["p.steps"],
                                                                          ref["hash"])
        assert float(row["resumed_from_s"]) >= 0.3 and row["note"] == ""
        assert row["log"] == str(out / f"{row['case']}.resumed-1.mcap")
    assert "resumed_from_s" not in whole[0]  # the table without --checkpoint-every is as before
    for case, record in records(out).items():
        ref = records(reference)[case]
        assert record["outputs"] == ref["outputs"]  # bit for bit: the JSON floats are repr's
        assert record["outputs"]["p.steps"] == 100.0
        assert record["resumed_from_log"] == str(out / f"{case}.mcap")
        assert record["resumed_from_s"] == last_checkpoint(out / f"{case}.mcap").t_ns / NS


def test_timed_out_cases_continue_from_their_checkpoints_and_equal_the_uninterrupted_sweep(tmp_path, pause_fmu):
    path, marker = scenario(tmp_path, pause_fmu)
    out = interrupted_then_resumed(tmp_path, path, marker, "--workers", "2")
    reference = tmp_path / "whole"
    whole = run_cli("sweep", str(path), *GRID, "-o", str(reference), "--workers", "2")
    assert whole.returncode == 0, whole.stderr
    assert_same_as_uninterrupted(out, reference)
    again = run_cli("sweep", str(path), *GRID, "--checkpoint-every", "0.1", "-o", str(out))
    assert "2 already done, 0 run" in again.stdout  # a resumed case that finished is done


def test_resume_on_a_dask_cluster(tmp_path, pause_fmu, dask_cluster):
    path, marker = scenario(tmp_path, pause_fmu)
    engine = ("--scheduler", dask_cluster)
    out = interrupted_then_resumed(tmp_path, path, marker, *engine)
    reference = tmp_path / "whole"
    whole = run_cli("sweep", str(path), *GRID, "-o", str(reference), *engine)
    assert whole.returncode == 0, whole.stderr
    assert_same_as_uninterrupted(out, reference)


def write_log(path: Path, checkpoint_data: bytes, t_ns: int) -> None:
    """A log holding only one checkpoint attachment (as a damaged or foreign one would be)."""
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        writer.add_attachment(0, 0, f"{CHECKPOINT_PREFIX}{t_ns}", CHECKPOINT_MEDIA_TYPE, checkpoint_data)
        writer.finish()


def test_an_unusable_checkpoint_restarts_the_case_with_a_note(tmp_path, pause_fmu):
    path, marker = scenario(tmp_path, pause_fmu)
    marker.touch()  # fast cases
    out = tmp_path / "out"
    args = ("sweep", str(path), *GRID, "--checkpoint-every", "0.1", "-o", str(out))
    assert run_cli(*args).returncode == 0
    good = last_checkpoint(out / "grid-0002.mcap")
    for case in ("grid-0001", "grid-0002"):
        (out / f"{case}.json").unlink()  # as if the sweep had been killed: both cases run again
    write_log(out / "grid-0001.mcap", b'{"format": 1, "k": 3}', round(0.5 * NS))  # damaged JSON
    # a well-formed checkpoint of the right scenario whose FMU state is garbage: the FMU cannot take it back
    write_log(out / "grid-0002.mcap", replace(good, slaves={"p": b"not a state"}).to_bytes(), good.t_ns)
    (out / "grid-0002.resumed-1.mcap").write_bytes(b"not an MCAP file")  # the newest log, cut to nothing
    done = run_cli(*args)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "resumed from a checkpoint" not in done.stdout
    rows = {r["case"]: r for r in read_table(out / "results.csv")}
    assert all(r["status"] == "completed" and r["resumed_from_s"] == "" for r in rows.values())
    assert rows["grid-0001"]["note"].startswith("restarted from the start: ")
    assert "damaged checkpoint" in rows["grid-0001"]["note"]
    note = rows["grid-0002"]["note"]
    assert "grid-0002.resumed-1.mcap" in note and "cannot take the checkpoint's state back" in note
    assert "case grid-0001: restarted from the start" in done.stderr
    assert not (out / "grid-0002.resumed-1.mcap").exists()  # a restart starts the case's logs over
    assert all(r["log"] == str(out / f"{case}.mcap") for case, r in rows.items())
    assert last_checkpoint(out / "grid-0002.mcap").t_ns == good.t_ns  # the restart wrote checkpoints again
    reference = tmp_path / "whole"
    assert run_cli("sweep", str(path), *GRID, "-o", str(reference)).returncode == 0
    for case, record in records(out).items():
        assert record["outputs"] == records(reference)[case]["outputs"]


def test_checkpoints_need_logs_and_fmus_that_serialize_their_state(tmp_path, native_fmu):
    path = tmp_path / "native.toml"
    path.write_text(f'[simulation]\nname = "nat"\nstop = 0.1\nstep = 0.01\n[fmus.lin]\nfmu = "{native_fmu}"\n')
    out = tmp_path / "out"
    done = run_cli("sweep", str(path), "--grid", "lin.x0=1,2", "--checkpoint-every", "0.05", "--no-record",
                   "-o", str(out))
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "2 problems with --checkpoint-every" in done.stderr and "--no-record" in done.stderr
    assert "these cannot: lin (" in done.stderr
    assert not out.exists()  # nothing ran
