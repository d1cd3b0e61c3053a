"""Hypothesis strategies for the edges of issue 21: archives with bad members (FMUs, SSP packages), damaged
checkpoints, unwritable and colliding output paths, a tiny full file system. Used by tests/fuzz/test_fuzz.py
(the CI suite) and tests/fuzz/run_fuzz.py (``make fuzz``).

Each ``*_outcome`` function returns ``(outcome, detail)``; the outcome ``crash`` is a failure: an exception that
is not the project's own (``SpacecosimError``), or a broken promise —

- an archive: ``verify`` passing while ``extract`` fails (or the reverse), extracted bytes that differ from
  the archive's, anything written outside the target folder, files left behind by a refused extraction or SSP
  import;
- a checkpoint: one used that was never written (``find_checkpoint`` may only return a checkpoint the run
  wrote, bit for bit, or refuse);
- an output path: ``run_output_problems`` raising, or finding no problem with a log that then cannot be
  claimed (orchestrator/logfile.py);
- a full file system: a run that neither completes nor fails with the log's write error, or leaves a log
  the reader cannot open (finished, cut short, or empty).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import struct
import subprocess
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hypothesis import strategies as st

from orchestrator.errors import SpacecosimError

# ----------------------------------------------------------------------------------------------- archives

HOSTILE_NAMES = ["../escape.txt", "/abs.txt", "a\\b.txt", "C:drive.txt", "dir/../../up.txt", "nul\0.txt",
                 "resources/../../x", "", "resources/", "modelDescription.xml"]
METHODS = [0, 8, 1, 6, 9, 12, 14, 93, 95, 98, 99, 0xFFFF]


@dataclass
class ArchiveCase:
    data: bytes
    kind: str


def _members(data: bytes) -> list[tuple[int, int]]:
    """(central directory offset, local header offset) of each member, by the zip layout (APPNOTE 4.3)."""
    found, at = [], data.find(b"PK\x01\x02")
    while at >= 0 and at + 46 <= len(data):
        found.append((at, struct.unpack_from("<I", data, at + 42)[0]))
        at = data.find(b"PK\x01\x02", at + 4)
    return found


def draw_archive(draw: Callable, good: bytes) -> ArchiveCase:
    """One damaged or hostile copy of the zip archive ``good``."""
    data = bytearray(good)
    kind = draw(st.sampled_from(["add", "bomb", "header", "flip", "header", "add", "overwrite", "truncate", "flips"]),
                label="archive damage")
    if kind in ("flip", "flips"):
        for _ in range(1 if kind == "flip" else draw(st.integers(2, 8))):
            data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
    elif kind == "overwrite":
        start = draw(st.integers(0, len(data) - 1))
        fill = draw(st.binary(min_size=1, max_size=64))
        data[start:start + len(fill)] = fill[:len(data) - start]
    elif kind == "truncate":
        del data[draw(st.integers(0, len(data) - 1)):]
    elif kind == "header":
        members = _members(bytes(data))
        central, local = members[draw(st.integers(0, len(members) - 1))] if members else (0, 0)
        field = draw(st.sampled_from(["method", "flag", "size", "csize", "crc", "offset"]), label="field")
        kind = f"header:{field}"
        with contextlib.suppress(struct.error):
            if field == "method":
                value = draw(st.sampled_from(METHODS))
                struct.pack_into("<H", data, central + 10, value)
                struct.pack_into("<H", data, local + 8, value)
            elif field == "flag":
                struct.pack_into("<H", data, central + 8, draw(st.sampled_from([1, 8, 0x41, 0xFFFF])))
            else:
                at = {"size": 24, "csize": 20, "crc": 16, "offset": 42}[field]
                struct.pack_into("<I", data, central + at, draw(st.sampled_from([0, 1, 2**31, 2**32 - 1])
                                                                | st.integers(0, 2**32 - 1)))
    else:
        extra = bytes(draw(st.sampled_from([4, 8])) << 20) if kind == "bomb" else b"spacecosim"
        name = draw(st.sampled_from(HOSTILE_NAMES)) if kind == "add" else "resources/zeros.bin"
        buffer = _with_member(bytes(data), name, extra)
        data = bytearray(buffer)
    return ArchiveCase(bytes(data), kind)


def _with_member(data: bytes, name: str, content: bytes) -> bytes:
    import io

    stream = io.BytesIO(data)
    try:
        with warnings.catch_warnings(), zipfile.ZipFile(stream, "a", zipfile.ZIP_DEFLATED) as archive:
            warnings.simplefilter("ignore")  # "Duplicate name": a duplicate is one of the hostile cases
            info = zipfile.ZipInfo("placeholder")
            info.filename = name  # as another tool might write it: zipfile would clean it up
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, content)
    except (ValueError, zipfile.BadZipFile):
        return data
    return stream.getvalue()


def _tree(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()


ONE_FMU = '[simulation]\nname = "a"\nstop = 1.0\nstep = 0.1\n[fmus.a]\nfmu = "{fmu}"\n'


def archive_outcome(case: ArchiveCase, resolve) -> tuple[str, str]:
    """(outcome, detail) of a damaged FMU: ``verify``, ``extract`` and the scenario loader on it. Outcomes:
    ``intact`` (it verifies and extracts), ``refused`` (``ArchiveError``), or ``crash``."""
    from orchestrator.archives import ArchiveError, extract, verify
    from orchestrator.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="fuzz-archive-") as tmp:
        root = Path(tmp)
        work = root / "work"
        work.mkdir()
        fmu = work / "lin.fmu"
        fmu.write_bytes(case.data)
        before = _tree(root)
        verdicts = []
        try:
            for check in (lambda: verify(fmu), lambda: extract(fmu, work / "out")):
                try:
                    check()
                    verdicts.append(True)
                except ArchiveError as exc:
                    if not exc.problems:
                        return "crash", "an ArchiveError without problems"
                    verdicts.append(False)
            (work / "s.toml").write_text(ONE_FMU.format(fmu=fmu))
            with contextlib.suppress(SpacecosimError):
                load_scenario(work / "s.toml", resolve=resolve)
        except Exception as exc:  # noqa: BLE001 - exactly what the fuzzing looks for
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        if verdicts[0] != verdicts[1]:
            return "crash", f"verify {'passed' if verdicts[0] else 'refused'} but extract " \
                            f"{'passed' if verdicts[1] else 'refused'}"
        outside = _tree(root) - before - {f"work/out/{p}" for p in _tree(work / "out")} - {"work/out", "work/s.toml"}
        if outside:
            return "crash", f"written outside the target folder: {sorted(outside)[:3]}"
        if not verdicts[1]:
            return ("crash", "a refused extraction left files behind") if (work / "out").exists() else ("refused", "")
        with zipfile.ZipFile(fmu) as archive:
            for info in archive.infolist():
                if not info.is_dir() and (work / "out" / info.filename).read_bytes() != archive.read(info):
                    return "crash", f"extracted {info.filename} differs from the archive's"
        return "intact", ""


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="one"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="One">
    <ssd:Elements><ssd:Component name="a" source="resources/linear.fmu"/></ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.5">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.1"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def make_package(fmu: Path) -> bytes:
    """A small valid SSP package of the linear test FMU (its SSD deflated, the FMU stored)."""
    import io

    stream = io.BytesIO()
    with zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", SSD)
        archive.write(fmu, "resources/linear.fmu", compress_type=zipfile.ZIP_STORED)
    return stream.getvalue()


def package_outcome(case: ArchiveCase) -> tuple[str, str]:
    """(outcome, detail) of ``import_ssp`` on a damaged package: ``imported``, ``refused`` or ``crash``; a
    refused import must leave its FMU folder as it was (not there)."""
    from orchestrator.errors import SspImportError
    from orchestrator.ssp_import import import_ssp

    with tempfile.TemporaryDirectory(prefix="fuzz-ssp-") as tmp:
        root = Path(tmp)
        package = root / "p.ssp"
        package.write_bytes(case.data)
        try:
            imported = import_ssp(package, root / "fmus")
        except SspImportError as exc:
            if not exc.problems or any(not (p.file and p.key and p.message) for p in exc.problems):
                return "crash", "an SspImportError without file, key or message"
            return ("crash", "a refused import left files behind") if (root / "fmus").exists() else ("refused", "")
        except Exception as exc:  # noqa: BLE001
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        if not all(path.is_file() for path in imported.fmus.values()):
            return "crash", "an imported FMU is missing"
        return "imported", ""


# ----------------------------------------------------------------------------------------------- checkpoints


def make_checkpoint_log(folder: Path) -> tuple[bytes, set[bytes]]:
    """A real log with four checkpoints (mock slaves, tests/mock_systems.py) and the bytes of each checkpoint
    in it as ``Checkpoint.to_bytes`` gives them, read back with the ``mcap`` library's reader."""
    from mcap.reader import make_reader
    from mock_systems import RING, ring, scenario_of

    from orchestrator.checkpoint import Checkpoint
    from orchestrator.execution import run_scenario
    from orchestrator.logformat import CHECKPOINT_PREFIX

    slaves = ring()
    log = folder / "checkpoints.mcap"
    run_scenario(scenario_of(slaves, RING, step_s=0.05, stop_s=2.0), log_path=log, overwrite=True,
                 make_slave=lambda i: slaves[i.name], checkpoint_every_ns=500_000_000)
    with open(log, "rb") as stream:
        written = {Checkpoint.from_bytes(a.data, a.name).to_bytes()
                   for a in make_reader(stream).iter_attachments() if a.name.startswith(CHECKPOINT_PREFIX)}
    assert len(written) == 4  # at 0.5, 1, 1.5 and 2 s
    return log.read_bytes(), written


def draw_checkpoint_damage(draw: Callable, data: bytes) -> tuple[bytes, str]:
    """A damaged copy of a checkpoint log: bits flipped (anywhere, or inside a checkpoint attachment), bytes
    overwritten or zeroed, or the file cut."""
    damaged = bytearray(data)
    kind = draw(st.sampled_from(["flip", "flip in a checkpoint", "flips", "overwrite", "zero", "truncate"]),
                label="checkpoint damage")
    spans = [(m.start(), m.start() + 600) for m in re.finditer(rb'"scenario_digest"', data)]
    if kind == "flip in a checkpoint" and spans:
        start, end = spans[draw(st.integers(0, len(spans) - 1))]
        damaged[draw(st.integers(start, min(end, len(data)) - 1))] ^= 1 << draw(st.integers(0, 7))
    elif kind in ("flip", "flips"):
        for _ in range(1 if kind == "flip" else draw(st.integers(2, 8))):
            damaged[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
    elif kind in ("overwrite", "zero"):
        start, length = draw(st.integers(0, len(data) - 1)), draw(st.integers(1, 64))
        fill = bytes(length) if kind == "zero" else draw(st.binary(min_size=length, max_size=length))
        damaged[start:start + length] = fill[:len(data) - start]
    else:
        del damaged[draw(st.integers(0, len(data) - 1)):]
    return bytes(damaged), kind


LAST_CHECKPOINT_NS = 2_000_000_000


def checkpoint_outcome(data: bytes, written: set[bytes]) -> tuple[str, str]:
    """(outcome, detail) of ``find_checkpoint`` on a damaged log: ``last`` (the last checkpoint), ``earlier``
    (an earlier one, with a note on each damaged one after it), ``refused`` (CheckpointError), ``crash``."""
    from orchestrator.checkpoint import find_checkpoint

    fd, name = tempfile.mkstemp(suffix=".mcap", prefix="fuzz-checkpoint-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        try:
            checkpoint, notes = find_checkpoint(Path(name))
        except SpacecosimError:
            return "refused", ""
        except Exception as exc:  # noqa: BLE001
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        if checkpoint.to_bytes() not in written:
            return "crash", f"a checkpoint at t = {checkpoint.t_ns} ns that was never written was used"
        if checkpoint.t_ns == LAST_CHECKPOINT_NS:
            return "last", ""
        return ("earlier", "") if notes else ("earlier, no note", "")  # (the later ones lost their records)
    finally:
        os.unlink(name)


# ----------------------------------------------------------------------------------------------- output paths


@dataclass
class OutputCase:
    log: str | None
    output_dir: str | None
    summary: str | None
    overwrite: bool
    resume: str | None
    kind: str


ATOMS = ["new.mcap", "file", "folder", "file/under.mcap", "folder/new.mcap", "deep/er/new.mcap", "s.toml",
         "existing.mcap", "empty.mcap", "x" * 300 + ".mcap", "bad\0name.mcap", "/dev/null", "/proc/self/new.mcap",
         "fifo", "summary.json", "notes.json", "readonly/new.mcap", "readonly", "link-to-file", "loop/x.mcap"]


def draw_outputs(draw: Callable) -> OutputCase:
    pick = st.none() | st.sampled_from(ATOMS)
    log, output_dir, summary = draw(pick, label="--log"), draw(pick, label="-o"), draw(pick, label="--summary-json")
    resume = draw(st.none() | st.sampled_from(["existing.mcap", "empty.mcap", "file", "new.mcap"]), label="resume")
    if draw(st.booleans(), label="collide") and log is not None:  # the same path twice
        summary = log if draw(st.booleans()) else summary
        resume = log if draw(st.booleans()) else resume
    overwrite = draw(st.booleans(), label="--overwrite")
    kind = "+".join(name for name, value in (("log", log), ("o", output_dir), ("summary", summary),
                                             ("resume", resume)) if value is not None) or "none"
    return OutputCase(log, output_dir, summary, overwrite, resume, kind)


def output_world(root: Path, read_only: Path | None) -> None:
    """The files the atoms name, made once per case in ``root``."""
    (root / "file").write_text("x")
    (root / "folder").mkdir()
    (root / "s.toml").write_text("[simulation]\n")
    (root / "existing.mcap").write_bytes(b"\x89MCAP0\r\nnot really")
    (root / "empty.mcap").write_bytes(b"")
    (root / "summary.json").write_text('{"scenario": "s", "status": "completed", "statistics": {}}')
    (root / "notes.json").write_text('{"mine": true}')
    os.mkfifo(root / "fifo")
    (root / "link-to-file").symlink_to(root / "file")
    (root / "loop").symlink_to(root / "loop")
    if read_only is not None:
        (root / "readonly").symlink_to(read_only)


def output_outcome(case: OutputCase, read_only: Path | None) -> tuple[str, str]:
    """(outcome, detail): ``writable`` (no problem, and the log could then be claimed), ``problems``, or
    ``crash`` (a traceback, or no problem found for a log that cannot be claimed)."""
    from orchestrator.errors import RecordingError
    from orchestrator.logfile import LogFile
    from orchestrator.outputs import run_output_problems

    with tempfile.TemporaryDirectory(prefix="fuzz-outputs-") as tmp:
        root = Path(tmp)
        output_world(root, read_only)

        def at(atom: str | None) -> Path | None:
            return None if atom is None else (Path(atom) if atom.startswith("/") else root / atom)

        try:
            problems = run_output_problems(log=at(case.log), output_dir=at(case.output_dir), record=True,
                                           summary_json=at(case.summary), overwrite=case.overwrite,
                                           resume=at(case.resume), inputs=[root / "s.toml"])
        except Exception as exc:  # noqa: BLE001
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        if any(not (p.file and p.key and p.message) for p in problems):
            return "crash", "a problem without file, key or message"
        if problems:
            return "problems", problems[0].key
        if case.log is not None:
            try:
                LogFile.claim(at(case.log), overwrite=case.overwrite).close()
            except RecordingError as exc:
                return "crash", f"no problem found, but the log cannot be claimed: {exc}"[:200]
            except Exception as exc:  # noqa: BLE001
                return "crash", f"{type(exc).__name__}: {exc}"[:200]
        return "writable", ""


# ----------------------------------------------------------------------------------------------- a full disk


@contextlib.contextmanager
def small_file_system(size_bytes: int):
    """A tmpfs of ``size_bytes`` mounted at a fresh folder (None where this machine cannot mount one: not
    root, no tmpfs), unmounted afterwards."""
    point = Path(tempfile.mkdtemp(prefix="fuzz-tmpfs-"))
    mounted = shutil.which("mount") is not None and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(point)], capture_output=True).returncode == 0
    try:
        yield point if mounted else None
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(point)], capture_output=True)
        shutil.rmtree(point, ignore_errors=True)


@dataclass
class FullDiskCase:
    free_bytes: int
    steps: int
    chunk_size_bytes: int
    compression: str
    checkpoints: bool
    kind: str


def draw_full_disk(draw: Callable, size_bytes: int) -> FullDiskCase:
    free = draw(st.integers(0, size_bytes), label="free bytes")
    steps = draw(st.sampled_from([1, 10, 100, 1000, 4000]) | st.integers(1, 4000), label="steps")
    chunk = draw(st.sampled_from([1024, 4096, 65536]), label="chunk")
    compression = draw(st.sampled_from(["none", "zstd", "lz4"]), label="compression")
    checkpoints = draw(st.booleans(), label="checkpoints")
    return FullDiskCase(free, steps, chunk, compression, checkpoints, f"{compression}, chunk {chunk}")


def full_disk_outcome(case: FullDiskCase, mount: Path) -> tuple[str, str]:
    """(outcome, detail) of a run of mock slaves into ``mount`` with ``case.free_bytes`` left: ``completed``,
    ``disk full`` (RunFailed with the log's write error, or the log not even created), or ``crash``; the log
    left must open in the reader (finished, cut short), or be empty."""
    from dataclasses import replace

    from mock_systems import RING, ring, scenario_of

    from orchestrator.errors import LogFormatError, LogWriteError, RecordingError, RunFailed
    from orchestrator.execution import run_scenario
    from orchestrator.replay.reader import open_log

    for leftover in mount.iterdir():
        leftover.unlink()
    free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
    (mount / "filler").write_bytes(b"\0" * max(0, free - case.free_bytes))
    slaves = ring()
    scenario = scenario_of(slaves, RING, step_s=0.01, stop_s=case.steps * 0.01)
    scenario = replace(scenario, record=replace(scenario.record, chunk_size_bytes=case.chunk_size_bytes,
                                                compression=case.compression))
    log = mount / "run.mcap"
    try:
        summary = run_scenario(scenario, log_path=log, make_slave=lambda i: slaves[i.name],
                               checkpoint_every_ns=100_000_000 if case.checkpoints else None)
        outcome = "completed" if summary.ok else "crash"
    except RunFailed as exc:
        if not isinstance(exc.error, LogWriteError):
            return "crash", f"failed otherwise: {exc}"[:200]
        outcome = "disk full"
    except RecordingError:
        outcome = "disk full"
    except Exception as exc:  # noqa: BLE001
        return "crash", f"{type(exc).__name__}: {exc}"[:200]
    if log.exists() and log.stat().st_size:
        try:
            with open_log(log) as opened:
                status = opened.status
                sum(1 for _ in opened.messages())
        except LogFormatError:
            status = "refused"  # too little of it to be a log (a header cut short)
        except Exception as exc:  # noqa: BLE001
            return "crash", f"the log left cannot be read: {type(exc).__name__}: {exc}"[:200]
        if outcome == "completed" and status != "finished":
            return "crash", f"completed, but its log is {status}"
    return outcome, ""
