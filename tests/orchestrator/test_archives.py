"""Every member of an FMU or SSP archive is checked before it is used: CRC-32, compression method, encryption,
declared and actual size against the limits, paths inside the target folder; each failure is a named problem
(issue 21, rows 3, 4 and 10). The damaged archives are made here from good ones by patching the zip headers as
PKWARE's APPNOTE.TXT lays them out (local header ``PK\\3\\4``, central directory ``PK\\1\\2``), independently of
the code under test.
"""

from __future__ import annotations

import contextlib
import struct
import zipfile
from pathlib import Path

import pytest
from fuzz.edges import SSD  # one SSP system structure for the fuzz and these tests

from orchestrator.archives import MAX_RATIO, ArchiveError, extract, verify
from orchestrator.cli import main
from orchestrator.errors import RunFailed, ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

# ----------------------------------------------------------------------------------------------- zip surgery


def _central(data: bytes, name: str) -> int:
    """Offset of ``name``'s central directory header (APPNOTE 4.3.12: name at +46, its length at +28)."""
    at = data.index(b"PK\x01\x02")
    while at >= 0:
        length = struct.unpack_from("<H", data, at + 28)[0]
        if data[at + 46:at + 46 + length] == name.encode():
            return at
        at = data.find(b"PK\x01\x02", at + 4)
    raise KeyError(name)


def patch(data: bytes, name: str, *, flag: int | None = None, method: int | None = None,
          size: int | None = None, flip_data_at: int | None = None) -> bytes:
    """``data`` with the member ``name``'s general purpose flags, method or uncompressed size set (in the local
    and the central header), or one byte of its stored data flipped."""
    out = bytearray(data)
    central = _central(data, name)
    local = struct.unpack_from("<I", data, central + 42)[0]
    for offset, field in ((6, flag), (8, method)):  # local header: flag +6, method +8; central: +8, +10
        if field is not None:
            struct.pack_into("<H", out, local + offset, field)
            struct.pack_into("<H", out, central + offset + 2, field)
    if size is not None:  # uncompressed size: local +22, central +24
        struct.pack_into("<I", out, local + 22, size)
        struct.pack_into("<I", out, central + 24, size)
    if flip_data_at is not None:
        name_length, extra_length = struct.unpack_from("<HH", data, local + 26)
        out[local + 30 + name_length + extra_length + flip_data_at] ^= 0x10
    return bytes(out)


def restored(source: Path, target: Path, method: int = zipfile.ZIP_STORED, extra: dict[str, bytes] | None = None,
             ) -> Path:
    """A copy of the archive ``source`` with every member re-compressed with ``method`` (and ``extra`` added)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", method) as new:
        for info in old.infolist():
            new.writestr(info.filename, old.read(info))
        for name, data in (extra or {}).items():
            new.writestr(name, data)
    return target


def binary_of(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as archive:
        return next(n for n in archive.namelist() if n.startswith("binaries/") and n.endswith(".so"))


def oscillator_with(oscillator, fmu: Path) -> Path:
    return oscillator(stop=0.5, step=0.1, fmu_a=fmu)


# ----------------------------------------------------------------------------------------------- FMUs (row 4)


def test_an_fmu_whose_binary_fails_its_crc_is_a_problem_of_validate(oscillator, linear_fmu, tmp_path, capsys):
    """Row 4: it passed validate."""
    stored = restored(linear_fmu, tmp_path / "stored.fmu")
    binary = binary_of(stored)
    damaged = tmp_path / "damaged.fmu"
    damaged.write_bytes(patch(stored.read_bytes(), binary, flip_data_at=5000))
    assert main(["validate", str(oscillator_with(oscillator, damaged))]) == 1
    err = capsys.readouterr().err
    assert "fmus.a.fmu: the FMU" in err and f"member {binary}: fails its CRC-32 (the archive is damaged)" in err
    assert "Traceback" not in err
    verify(stored)  # the stored copy itself is intact


@pytest.mark.parametrize("isolation", ["process", "none"])
def test_an_fmu_damaged_after_validation_fails_the_run_naming_the_fmu(oscillator, linear_fmu, tmp_path, isolation):
    """Row 4: the run named the FMU '?' (isolated) or printed a traceback (isolation = "none")."""
    fmu = restored(linear_fmu, tmp_path / "lin.fmu")
    scenario = load_scenario(oscillator_with(oscillator, fmu), {"simulation.isolation": isolation})
    fmu.write_bytes(patch(fmu.read_bytes(), binary_of(fmu), flip_data_at=5000))
    with pytest.raises(RunFailed) as caught:
        run_scenario(scenario, log_path=tmp_path / "run.mcap")
    assert caught.value.error.fmu == "a" and "fails its CRC-32" in str(caught.value)
    assert caught.value.summary.status == "failed"


def test_fmu_members_with_unsafe_names_methods_or_sizes_are_problems(oscillator, linear_fmu, tmp_path):
    good = restored(linear_fmu, tmp_path / "good.fmu", zipfile.ZIP_DEFLATED, {"resources/x.txt": b"x" * 5000})
    cases = {
        "encrypted": (patch(good.read_bytes(), "resources/x.txt", flag=1), "encrypted"),
        "deflate64": (patch(good.read_bytes(), "resources/x.txt", method=9), "compressed with Deflate64"),
        "declared": (patch(good.read_bytes(), "resources/x.txt", size=1 << 30), f"a ratio beyond {MAX_RATIO}:1"),
        "bzip2": (restored(linear_fmu, tmp_path / "bz.fmu", zipfile.ZIP_BZIP2).read_bytes(), "compressed with bzip2"),
    }
    escape = tmp_path / "escape.fmu"
    with zipfile.ZipFile(linear_fmu) as old, zipfile.ZipFile(escape, "w") as new:
        for info in old.infolist():
            new.writestr(info.filename, old.read(info))
        new.writestr("../outside.txt", b"out")
    cases["escape"] = (escape.read_bytes(), "its path leads out of the archive's folder")
    for name, (data, expected) in cases.items():
        path = tmp_path / f"{name}.fmu"
        path.write_bytes(data)
        with pytest.raises(ScenarioError) as caught:
            load_scenario(oscillator_with(oscillator, path))
        assert expected in str(caught.value), name
        with pytest.raises(ArchiveError, match=expected.split(" (")[0]):
            extract(path, tmp_path / f"{name}-out")
        assert not (tmp_path / f"{name}-out").exists() and not (tmp_path / "outside.txt").exists()


# ----------------------------------------------------------------------------------------------- SSP (rows 3, 10)


def package(path: Path, fmu: Path, method: int = zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", method) as archive:
        archive.writestr("SystemStructure.ssd", SSD)
        archive.write(fmu, "resources/linear.fmu", compress_type=zipfile.ZIP_STORED)
    return path


def _both_commands_refuse(package_path: Path, tmp_path: Path, expected: str, capsys) -> None:
    out = tmp_path / f"{package_path.stem}-import"
    for command in (["import-ssp", str(package_path), "-o", str(out / "s.toml")], ["run", str(package_path), "-q"]):
        assert main(command) == 1, command
        err = capsys.readouterr().err
        assert expected in err and "Traceback" not in err, (command, err)
    assert not out.exists() or not any(out.rglob("*.fmu"))  # nothing extracted is left behind


def test_ssp_members_encrypted_deflate64_corrupt_or_failing_their_crc_are_named_problems(linear_fmu, tmp_path,
                                                                                          capsys):
    """Row 3: each was a traceback in `run` and `import-ssp`."""
    good = package(tmp_path / "good.ssp", linear_fmu)
    stored = package(tmp_path / "stored.ssp", linear_fmu, zipfile.ZIP_STORED)
    ssd = "SystemStructure.ssd"
    with zipfile.ZipFile(good) as archive:
        deflated_size = archive.getinfo(ssd).compress_size
    cases = {
        "encrypted": (patch(good.read_bytes(), ssd, flag=1), f"member {ssd}: encrypted"),
        "deflate64": (patch(good.read_bytes(), ssd, method=9), f"member {ssd}: compressed with Deflate64"),
        "corrupt": (patch(good.read_bytes(), ssd, flip_data_at=deflated_size // 2), f"member {ssd}: "),
        "crc": (patch(stored.read_bytes(), ssd, flip_data_at=200), f"member {ssd}: fails its CRC-32"),
        "fmu-crc": (patch(stored.read_bytes(), "resources/linear.fmu", flip_data_at=3000),
                    "member resources/linear.fmu: fails its CRC-32"),
    }
    for name, (data, expected) in cases.items():
        path = tmp_path / f"{name}.ssp"
        path.write_bytes(data)
        _both_commands_refuse(path, tmp_path, expected, capsys)


def test_an_ssp_holding_a_zip_bomb_fmu_is_refused_before_anything_is_extracted(linear_fmu, tmp_path, capsys):
    """Row 10: a 1 GiB zip-bomb FMU was refused only after its gigabyte had been written out, and left there.
    Here a real bomb of 64 MiB of zeros (deflate packs it some 1000:1, beyond the ratio limit), and one whose
    header declares 1 GiB."""
    zeros = 64 << 20
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", SSD)
        archive.writestr(zipfile.ZipInfo("resources/linear.fmu"), bytes(zeros), compress_type=zipfile.ZIP_DEFLATED,
                         compresslevel=1)
    with zipfile.ZipFile(bomb) as archive:
        assert archive.getinfo("resources/linear.fmu").file_size == zeros  # what it claims, and holds
    _both_commands_refuse(bomb, tmp_path, f"a ratio beyond {MAX_RATIO}:1 (a zip bomb)", capsys)
    declared = tmp_path / "declared.ssp"
    small = package(tmp_path / "small.ssp", linear_fmu, zipfile.ZIP_DEFLATED)
    declared.write_bytes(patch(small.read_bytes(), "SystemStructure.ssd", size=1 << 30))
    _both_commands_refuse(declared, tmp_path, f"a ratio beyond {MAX_RATIO}:1", capsys)


def test_a_member_that_holds_more_than_it_declares_is_refused(tmp_path):
    """The actual size, not only the declared one: zipfile stops at the declared size and the CRC (of all the
    data) then fails."""
    path = tmp_path / "more.zip"
    data = b"spacecosim " * 1000
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr("resources/x.txt", data)
    path.write_bytes(patch(path.read_bytes(), "resources/x.txt", size=len(data) - 100))
    with pytest.raises(ArchiveError, match="fails its CRC-32"):
        extract(path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_an_empty_or_repeated_member_name_is_a_problem(linear_fmu, tmp_path):
    """Found by the fuzzing (tests/fuzz/edges.py): an empty name was an IndexError, a repeated one extracted
    the second over the first."""
    for name, expected in (("", "an empty name"), ("modelDescription.xml", "appears more than once")):
        path = restored(linear_fmu, tmp_path / "named.fmu")
        with pytest.warns(UserWarning) if name else contextlib.nullcontext(), zipfile.ZipFile(path, "a") as archive:
            info = zipfile.ZipInfo("x")
            info.filename = name  # as another tool may write it (zipfile itself would refuse or warn)
            archive.writestr(info, b"<fmiModelDescription/>")
        with pytest.raises(ArchiveError, match=expected):
            verify(path)
        with pytest.raises(ArchiveError, match=expected):
            extract(path, tmp_path / "out")
        assert not (tmp_path / "out").exists()
