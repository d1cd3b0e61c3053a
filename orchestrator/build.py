"""The built-in FMUs (``fmus/fmus.toml``): where their sources and builds are, and building them with pythonfmu
only when their sources change.

This module decides whether a build is up to date: a SHA-256 digest of the FMU's sources and of what packages
them, against the stamp written beside the build (``<name>.fmu.sha256``). It stays light, because every command
that loads a scenario asks it; the building itself (pythonfmu in a subprocess, then the units, requirements and
bytecode the project adds) is orchestrator/packaging.py, imported only when an FMU is built.

FMI 3.0 builds (``spacecosim build --fmi 3``; a scenario names one ``"<name>@fmi3"``, ``spacecosim run --fmi 3``
all of them) are made with pythonfmu3 from the FMU's FMI 3.0 script (fmus.toml ``fmi3``), which hosts the FMI
2.0 façade (spacecosim_fmukit.fmi3): the FMI 2.0 script and pythonfmu's Python modules are bundled beside the
packages. They go to ``<build_dir>/fmi3/<name>.fmu``, with their own digest stamp, and get their units the
same way.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tomllib
from dataclasses import dataclass, replace
from functools import cache
from importlib.machinery import PathFinder
from pathlib import Path

from .errors import BuildError
from .paths import REPO_ROOT

FMU_SOURCES = REPO_ROOT / "fmus"
BUILD_FORMAT = "units-2+imports+bytecode-1"  # what the build adds to pythonfmu output (in the digest: changes rebuild)
PYPROJECT = REPO_ROOT / "pyproject.toml"
BUNDLED_BY_PYTHONFMU = {"pythonfmu", "pythonfmu3"}  # pythonfmu(3) copies itself into every FMU's resources/
REQUIREMENTS_ENTRY = "resources/requirements.txt"
FMI_VERSIONS = (2, 3)
_VERSIONED = re.compile(r"(.+)@fmi([23])")  # "tether@fmi3": the FMI 3.0 build of the built-in FMU "tether"
_VERSION = re.compile(r"""^__version__\s*=\s*["']([^"']+)["']""", re.MULTILINE)


def build_dir() -> Path:
    """The folder that holds built FMUs: ``$SPACECOSIM_BUILD_DIR`` or ``build/fmus`` in the repository."""
    return Path(os.environ.get("SPACECOSIM_BUILD_DIR", REPO_ROOT / "build" / "fmus"))


@dataclass(frozen=True)
class FmuSource:
    """Where one built-in FMU's sources are."""

    name: str
    script: Path
    packages: tuple[Path, ...]
    options: tuple[str, ...] = ()  # pythonfmu model options, e.g. "handle-state", "serialize-state"
    fmi3_script: Path | None = None  # the FMI 3.0 façade script (fmus.toml "fmi3"), which hosts ``script``
    fmi: int = 2  # the FMI version this source builds

    def for_fmi3(self) -> FmuSource:
        """The FMI 3.0 build of this FMU: its FMI 3.0 script, with the FMI 2.0 script bundled as a module."""
        if self.fmi3_script is None:
            raise BuildError(f"FMU '{self.name}' has no FMI 3.0 script (fmus.toml: fmi3)")
        return replace(self, script=self.fmi3_script, packages=(self.script, *self.packages), fmi3_script=None,
                       fmi=3)  # the same options: the FMI 3.0 façade's state is the FMI 2.0 one's

    def files(self) -> list[Path]:
        found = [self.script]
        for package in self.packages:
            found += [package] if package.is_file() else [
                p for p in package.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
        return sorted(found)

    def digest(self) -> str:
        """SHA-256 over the sources (paths and bytes), the versions of the tools that package them, the build's own
        format, the interpreter whose bytecode it bundles, its pythonfmu options and the project's dependency
        pins (which ``resources/requirements.txt`` copies)."""
        tools = tool_version("pythonfmu") + (f"+pythonfmu3-{tool_version('pythonfmu3')}" if self.fmi == 3 else "")
        sha = hashlib.sha256(tools.encode() + BUILD_FORMAT.encode() + str(sys.implementation.cache_tag).encode())
        for option in self.options:
            sha.update(f"--{option}".encode())
        sha.update("\n".join(project_dependencies()).encode())
        for path in self.files():
            sha.update(os.path.relpath(path, self.script.parent).encode())
            sha.update(path.read_bytes())
        return sha.hexdigest()


def tool_version(package: str) -> str:
    """The version of an installed packaging tool (pythonfmu, pythonfmu3), read from the ``__version__`` of its
    ``_version.py`` without importing it; from ``importlib.metadata`` (30 ms of imports) if it has none."""
    spec = PathFinder.find_spec(package)
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    for folder in folders:
        try:
            text = (Path(folder) / "_version.py").read_text()
        except OSError:
            continue
        found = _VERSION.search(text)
        if found:
            return found.group(1)
    from importlib import metadata

    return metadata.version(package)


def _toml(path: Path) -> dict:
    """The parsed TOML file at ``path``, parsed again only when its size or modification time changes."""
    status = path.stat()
    return _parsed_toml(path, status.st_mtime_ns, status.st_size)


@cache
def _parsed_toml(path: Path, mtime_ns: int, size: int) -> dict:
    return tomllib.loads(path.read_text())


def project_dependencies() -> list[str]:
    """The ``[project] dependencies`` of pyproject.toml (PEP 508 requirement strings)."""
    return list(_toml(PYPROJECT)["project"]["dependencies"])


def builtin_sources() -> dict[str, FmuSource]:
    """The built-in FMUs declared in ``fmus/fmus.toml``, by name."""
    table = _toml(FMU_SOURCES / "fmus.toml")
    return {
        name: FmuSource(
            name=name,
            script=FMU_SOURCES / entry["script"],
            packages=tuple(FMU_SOURCES / p for p in entry.get("packages", [])),
            options=tuple(entry.get("options", [])),
            fmi3_script=FMU_SOURCES / entry["fmi3"] if "fmi3" in entry else None,
        )
        for name, entry in table.items()
    }


def builtin_fmu_path(name: str, fmi: int = 2) -> Path:
    """The path of a built-in FMU (built or not): ``<build_dir>/<name>.fmu``, FMI 3.0 ``<build_dir>/fmi3/...``."""
    return (build_dir() if fmi == 2 else build_dir() / "fmi3") / f"{name}.fmu"


def builtin_reference(reference: str, fmi: int = 2) -> tuple[str, int] | None:
    """``(name, FMI version)`` of a reference to a built-in FMU, None for anything else: "tps" is its build of
    version ``fmi``, "tps@fmi3" ("tps@fmi2") its FMI 3.0 (2.0) build."""
    versioned = _VERSIONED.fullmatch(reference)
    name, fmi = (versioned.group(1), int(versioned.group(2))) if versioned else (reference, fmi)
    return (name, fmi) if name in builtin_sources() else None


@dataclass(frozen=True)
class BuildResult:
    name: str
    path: Path
    rebuilt: bool


def build_fmu(source: FmuSource, target: Path | None = None, force: bool = False) -> BuildResult:
    """Build one FMU unless an up-to-date build exists; returns where it is and whether it was rebuilt.

    ``target`` defaults to the built-in location (``builtin_fmu_path``).
    """
    target = (target or builtin_fmu_path(source.name, source.fmi)).resolve()
    stamp = target.with_suffix(".fmu.sha256")
    digest = source.digest()
    if not force and target.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        return BuildResult(source.name, target, rebuilt=False)
    missing = [str(p) for p in (source.script, *source.packages) if not p.exists()]
    if missing:
        raise BuildError(f"FMU '{source.name}': sources missing: {', '.join(missing)}")
    from .packaging import package  # only when building: docs/benchmarks.md, "Start-up"

    package(source, target)
    stamp.write_text(digest + "\n")
    return BuildResult(source.name, target, rebuilt=True)


def build_all(names: list[str] | None = None, force: bool = False, fmi: tuple[int, ...] = (2,)) -> list[BuildResult]:
    """Build the named built-in FMUs (all by default), for each FMI version in ``fmi``."""
    sources = builtin_sources()
    unknown = sorted(set(names or []) - set(sources))
    if unknown:
        raise BuildError(f"unknown built-in FMU(s): {', '.join(unknown)}; known: {', '.join(sources)}")
    return [build_fmu(sources[n] if version == 2 else sources[n].for_fmi3(), force=force)
            for version in fmi for n in (names or list(sources))]


def ensure_built(name: str, fmi: int = 2) -> Path:
    """The path of a built-in FMU (of FMI version ``fmi``), building it first if it is missing or stale."""
    sources = builtin_sources()
    if name not in sources:
        raise BuildError(f"unknown built-in FMU '{name}'; known: {', '.join(sources)}")
    return build_fmu(sources[name] if fmi == 2 else sources[name].for_fmi3()).path
