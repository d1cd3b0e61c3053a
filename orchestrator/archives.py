"""Zip archives that may be damaged or hostile (FMUs, SSP packages): every member checked before it is used.

An FMU and an SSP package are zip files (PKWARE's APPNOTE.TXT). Every member that spacecosim reads or extracts
is checked, and every failure is a problem naming the archive and the member, never a traceback:

- **its name**: a relative path with forward slashes, no ``..``, no drive or device letter, no NUL, not
  empty, not twice in the archive, and extracted nowhere but inside the target folder;
- **encryption**: refused (general purpose flag bit 0; spacecosim holds no passwords);
- **compression method**: store (0) or deflate (8), the two the FMI standard permits in an FMU and every zip
  tool writes by default (Deflate64, bzip2, LZMA, … are refused by name);
- **sizes**: the uncompressed sizes the archive declares, against ``MAX_ARCHIVE_BYTES`` (all members) and,
  for a member over ``RATIO_FLOOR_BYTES``, a compression ratio of at most ``MAX_RATIO`` (a zip bomb declares
  a gigabyte of zeros in a megabyte: deflate's ceiling is about 1 032:1, real binaries and XML compress 2–20:1);
  at most ``MAX_MEMBERS`` members;
- **reading**: each member's CRC-32 and its actual size (``zipfile`` never inflates past the declared size,
  and a member that holds more or less fails its CRC), and decompression errors.

``verify(path)`` reads every member of a file once (its result cached by the file's identity, so a sweep's
cases validate without reading the FMU again); ``extract(path, folder)`` writes the members into ``folder``
as it checks them and leaves nothing behind when one fails.
"""

from __future__ import annotations

import contextlib
import io
import os
import posixpath
import shutil
import struct
import zipfile
import zlib
from functools import lru_cache
from pathlib import Path

from .errors import SpacecosimError

MAX_ARCHIVE_BYTES = 4 << 30  # 4 GiB uncompressed, all members together
MAX_RATIO = 200  # uncompressed / compressed size of one member, for members over RATIO_FLOOR_BYTES
RATIO_FLOOR_BYTES = 1 << 20
MAX_MEMBERS = 100_000
METHODS = {zipfile.ZIP_STORED: "store", zipfile.ZIP_DEFLATED: "deflate"}
_METHOD_NAMES = {1: "Shrink", 6: "Implode", 9: "Deflate64", 12: "bzip2", 14: "LZMA", 93: "Zstandard", 95: "XZ",
                 98: "PPMd", 99: "AES encryption"}
_BLOCK = 1 << 20


class ArchiveError(SpacecosimError):
    """A zip archive (an FMU, an SSP package) with members that cannot be used safely: ``problems`` names each
    (the archive and the member)."""

    def __init__(self, archive: str | Path, problems: list[str]):
        self.archive = str(archive)
        self.problems = list(problems)
        shown = "; ".join(self.problems[:5]) + (f"; … and {len(self.problems) - 5} more" if len(problems) > 5 else "")
        super().__init__(f"{Path(archive).name}: {shown}")


def member_problem(info: zipfile.ZipInfo) -> str | None:
    """What is wrong with one member as its headers declare it (name, encryption, method, ratio), or None."""
    name = info.filename
    if not name.strip("/"):
        return f"member {name!r}: an empty name"
    if "\0" in name or "\\" in name or name.startswith("/") or ":" in name:
        return f"member {name!r}: not a relative path with forward slashes (no drive, device or NUL)"
    if any(part == ".." for part in name.split("/")):
        return f"member {name!r}: its path leads out of the archive's folder ('..')"
    if info.flag_bits & 0x1:
        return f"member {name}: encrypted (spacecosim reads no encrypted members)"
    if info.compress_type not in METHODS:
        method = _METHOD_NAMES.get(info.compress_type, f"method {info.compress_type}")
        return f"member {name}: compressed with {method}; only store and deflate are read"
    if info.file_size > RATIO_FLOOR_BYTES and info.file_size > MAX_RATIO * max(info.compress_size, 1):
        return (f"member {name}: declares {info.file_size:,} bytes from {info.compress_size:,} compressed, a ratio "
                f"beyond {MAX_RATIO}:1 (a zip bomb)")
    return None


def archive_problems(archive: zipfile.ZipFile) -> list[str]:
    """Every problem of an archive's members as their headers declare them (nothing is read)."""
    members = archive.infolist()
    if len(members) > MAX_MEMBERS:
        return [f"{len(members):,} members, more than the {MAX_MEMBERS:,} an archive may hold"]
    problems = [p for p in map(member_problem, members) if p is not None]
    seen: set[str] = set()
    for twice in sorted({info.filename for info in members if info.filename in seen or seen.add(info.filename)}):
        problems.append(f"member {twice}: appears more than once (which one is meant cannot be told)")
    total = sum(info.file_size for info in members)
    if total > MAX_ARCHIVE_BYTES:
        problems.append(f"its members declare {total:,} bytes in all, beyond the limit of {MAX_ARCHIVE_BYTES:,}")
    return problems


def _open(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile, ValueError, NotImplementedError, EOFError, struct.error) as exc:
        raise ArchiveError(path, [f"not a readable zip archive ({exc})"]) from None


def copy_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, sink) -> int:
    """Copy one member's bytes into ``sink`` (``None``: only read them), checking its CRC and its size;
    the number of bytes. ``ValueError`` saying what is wrong."""
    problem = member_problem(info)
    if problem is not None:
        raise ValueError(problem)
    copied = 0
    try:
        with archive.open(info) as source:
            while block := source.read(_BLOCK):
                copied += len(block)
                if copied > info.file_size:  # zipfile stops at the declared size; a guard all the same
                    raise ValueError(f"member {info.filename}: holds more than the {info.file_size:,} bytes it "
                                     "declares")
                if sink is not None:
                    sink.write(block)
    except zipfile.BadZipFile as exc:  # "Bad CRC-32 for file …", a bad local header, …
        text = str(exc)
        raise ValueError(f"member {info.filename}: fails its CRC-32 (the archive is damaged)" if "CRC" in text
                         else f"member {info.filename}: {text}") from None
    except (zlib.error, EOFError) as exc:
        raise ValueError(f"member {info.filename}: cannot be decompressed ({exc}; the archive is damaged)") from None
    except (NotImplementedError, RuntimeError) as exc:  # a method or an encryption the headers did not say
        raise ValueError(f"member {info.filename}: {exc}") from None
    if copied != info.file_size:
        raise ValueError(f"member {info.filename}: holds {copied:,} bytes, not the {info.file_size:,} it declares")
    return copied


def read_member(archive: zipfile.ZipFile, name: str) -> bytes:
    """The bytes of member ``name``, checked (``copy_member``); ``KeyError`` when there is none,
    ``ValueError`` saying what is wrong."""
    buffer = io.BytesIO()
    copy_member(archive, archive.getinfo(name), buffer)
    return buffer.getvalue()


@lru_cache(maxsize=256)
def _verified(path: str, identity: tuple[int, int, int, int]) -> tuple[str, ...]:  # noqa: ARG001 (cache key)
    with _open(Path(path)) as archive:
        problems = archive_problems(archive)
        if problems:
            return tuple(problems)
        for info in archive.infolist():
            try:
                copy_member(archive, info, None)
            except ValueError as exc:
                problems.append(str(exc))
    return tuple(problems)


def file_identity(path: str | Path) -> tuple[int, int, int, int]:
    """The file's device, inode, size and modification time [ns]: what changes when it is rebuilt or replaced
    (``OSError`` when it cannot be read)."""
    st = os.stat(path)
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def verify(path: str | Path) -> None:
    """Check every member of the archive at ``path``, reading each (CRC-32, size, decompression);
    ``ArchiveError`` naming every problem. Cached by the file's device, inode, size and modification time."""
    path = Path(path)
    try:
        identity = file_identity(path)
    except OSError as exc:
        raise ArchiveError(path, [f"cannot be read ({exc.strerror or exc})"]) from None
    problems = _verified(str(path.resolve()), identity)
    if problems:
        raise ArchiveError(path, list(problems))


def extract(path: str | Path, folder: str | Path) -> Path:
    """Extract every member of the archive at ``path`` into ``folder`` (created), each checked as it is
    written; on any problem nothing extracted is left and ``ArchiveError`` names it. Returns ``folder``."""
    path, folder = Path(path), Path(folder)
    with _open(path) as archive:
        problems = archive_problems(archive)
        if problems:
            raise ArchiveError(path, problems)
        created = not folder.exists()
        root = folder.resolve()
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for info in archive.infolist():
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:
                    raise ValueError(f"member {info.filename!r}: its path leads out of the target folder")
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with open(target, "wb") as sink:
                    copy_member(archive, info, sink)
        except (ValueError, OSError) as exc:
            if created:
                shutil.rmtree(folder, ignore_errors=True)
            else:
                _remove_members(root, archive)
            text = str(exc) if isinstance(exc, ValueError) else f"cannot be extracted into {folder}: {exc.strerror}"
            raise ArchiveError(path, [text]) from None
    return folder


def _remove_members(root: Path, archive: zipfile.ZipFile) -> None:
    for info in archive.infolist():
        target = root / posixpath.normpath(info.filename)
        if not info.is_dir():
            with contextlib.suppress(OSError):
                target.unlink(missing_ok=True)
