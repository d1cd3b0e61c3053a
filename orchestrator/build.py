"""Build the built-in FMUs (``fmus/fmus.toml``) with pythonfmu, only when their sources change.

Each FMU is built in a subprocess (``python -m pythonfmu build``): pythonfmu imports the façade to write the
model description, and that import must not happen inside the orchestrator's interpreter (the orchestrator
never imports physics, and a module imported here would shadow the FMU's bundled copy later; see
docs/architecture.md). After the build, the unit in brackets at the end of each variable's description
("Tension in the tether [N]") is written into the model description as an FMI ``unit`` attribute with its
``UnitDefinitions`` entry, which pythonfmu 0.7 does not do by itself, and ``resources/requirements.txt`` lists
the distributions the FMU's Python code imports with the version ranges of pyproject.toml (what
``pythonfmu deploy`` installs; the FMU bundles only its own packages and pythonfmu).

FMI 3.0 builds (``spacecosim build --fmi 3``; a scenario names one ``"<name>@fmi3"``, ``spacecosim run --fmi 3``
all of them) are made with pythonfmu3 from the FMU's FMI 3.0 script (fmus.toml ``fmi3``), which hosts the FMI
2.0 façade (spacecosim_fmukit.fmi3): the FMI 2.0 script and pythonfmu's Python modules are bundled beside the
packages. They go to ``<build_dir>/fmi3/<name>.fmu``, with their own digest stamp, and get their units the
same way.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import marshal
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache
from importlib import metadata
from pathlib import Path
from xml.etree import ElementTree

from .errors import BuildError
from .paths import REPO_ROOT
from .units import BASE_UNITS, SiUnit, si_unit

FMU_SOURCES = REPO_ROOT / "fmus"
BUILD_FORMAT = "units-2+imports+bytecode-1"  # what the build adds to pythonfmu output (in the digest: changes rebuild)
UNIT_IN_DESCRIPTION = re.compile(r"\[([^\[\]]+)\]\s*$")
PYPROJECT = REPO_ROOT / "pyproject.toml"
BUNDLED_BY_PYTHONFMU = {"pythonfmu", "pythonfmu3"}  # pythonfmu(3) copies itself into every FMU's resources/
REQUIREMENTS_ENTRY = "resources/requirements.txt"
FMI_VERSIONS = (2, 3)
_VERSIONED = re.compile(r"(.+)@fmi([23])")  # "tether@fmi3": the FMI 3.0 build of the built-in FMU "tether"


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
        tools = metadata.version("pythonfmu") + (f"+pythonfmu3-{metadata.version('pythonfmu3')}" if self.fmi == 3
                                                 else "")
        sha = hashlib.sha256(tools.encode() + BUILD_FORMAT.encode() + str(sys.implementation.cache_tag).encode())
        for option in self.options:
            sha.update(f"--{option}".encode())
        sha.update("\n".join(project_dependencies()).encode())
        for path in self.files():
            sha.update(os.path.relpath(path, self.script.parent).encode())
            sha.update(path.read_bytes())
        return sha.hexdigest()


def project_dependencies() -> list[str]:
    """The ``[project] dependencies`` of pyproject.toml (PEP 508 requirement strings)."""
    return list(tomllib.loads(PYPROJECT.read_text())["project"]["dependencies"])


def _distribution_name(requirement: str) -> str:
    """The normalized distribution name of a requirement string (PEP 503)."""
    found = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    return re.sub(r"[-_.]+", "-", found.group(1)).lower() if found else ""


@cache
def _module_distributions() -> dict[str, list[str]]:
    return metadata.packages_distributions()


def imported_modules(source: FmuSource) -> set[str]:
    """The top-level modules the FMU's Python files import that are neither the standard library's nor bundled."""
    bundled = {p.stem if p.is_file() else p.name for p in source.packages} | {source.script.stem} | BUNDLED_BY_PYTHONFMU
    found: set[str] = set()
    for path in source.files():
        if path.suffix != ".py":
            continue
        for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
            if isinstance(node, ast.Import):
                found |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m not in bundled}


def requirements(source: FmuSource) -> list[str]:
    """The lines of the FMU's ``resources/requirements.txt``: each distribution its code imports, with the
    version range pyproject.toml pins it to and, as pip's inline comment, the modules it provides
    (``pyerfa>=2.0,<3  # import erfa``: what the FMU names when a host lacks one, spacecosim_fmukit.host_packages);
    ``BuildError`` for an import pyproject.toml does not declare."""
    pins = {_distribution_name(r): r for r in project_dependencies()}
    lines: dict[str, set[str]] = {}
    problems = []
    for module in sorted(imported_modules(source)):
        distributions = _module_distributions().get(module)
        if not distributions:
            problems.append(f"imports {module!r}, which no installed distribution provides")
            continue
        pinned = [pins[d] for d in map(_distribution_name, distributions) if d in pins]
        if not pinned:
            problems.append(f"imports {module!r} (distribution {distributions[0]}), which pyproject.toml does not "
                            "declare in [project] dependencies")
        for pin in pinned:
            lines.setdefault(pin, set()).add(module)
    if problems:
        raise BuildError(f"FMU '{source.name}': " + "; ".join(problems))
    return [f"{pin}  # import {', '.join(sorted(lines[pin]))}" for pin in sorted(lines, key=str.lower)]


def builtin_sources() -> dict[str, FmuSource]:
    """The built-in FMUs declared in ``fmus/fmus.toml``, by name."""
    table = tomllib.loads((FMU_SOURCES / "fmus.toml").read_text())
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
    required = requirements(source)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"build-{source.name}-", dir=target.parent) as tmp:
        staged = Path(tmp) / f"{source.name}.fmu"
        packages = [str(p.resolve()) for p in source.packages]
        if source.fmi == 2:
            tool, destination = "pythonfmu", staged
        else:  # pythonfmu3 writes <modelIdentifier>.fmu into a folder; the FMI 2.0 façade needs pythonfmu
            tool, destination = "pythonfmu3", Path(tmp) / "out"
            packages.append(str(_pythonfmu_modules(Path(tmp))))
        command = [sys.executable, "-m", tool, "build", "-f", str(source.script.resolve()), "-d", str(destination),
                   *(f"--{option}" for option in source.options), *packages]
        done = subprocess.run(command, capture_output=True, text=True, cwd=tmp)
        if source.fmi == 3 and done.returncode == 0:
            built = list(destination.glob("*.fmu"))
            if len(built) == 1:
                os.replace(built[0], staged)
        if done.returncode != 0 or not staged.exists():
            raise BuildError(f"FMU '{source.name}': {tool} build failed:\n{done.stdout}{done.stderr}")
        write_units(staged)
        write_requirements(staged, required)
        write_bytecode(staged)
        os.replace(staged, target)  # atomic: a reader never sees a half-written FMU
    stamp.write_text(digest + "\n")
    return BuildResult(source.name, target, rebuilt=True)


def _pythonfmu_modules(folder: Path) -> Path:
    """A copy of pythonfmu's Python modules (not its binaries) in ``folder``/pythonfmu, to bundle."""
    import pythonfmu

    copy = folder / "pythonfmu"
    copy.mkdir()
    for module in Path(pythonfmu.__file__).parent.glob("*.py"):
        shutil.copy2(module, copy / module.name)
    return copy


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


def write_requirements(fmu_path: Path, lines: list[str]) -> None:
    """Add ``resources/requirements.txt`` (pip's format, what ``pythonfmu deploy`` installs) to an FMU."""
    text = ("# Python distributions this FMU's code imports, with the version ranges of spacecosim's pyproject.toml.\n"
            "# Install them into the Python that will host the FMU: pythonfmu deploy -f <this FMU>\n"
            + "".join(f"{line}\n" for line in lines))
    with zipfile.ZipFile(fmu_path, "a", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(REQUIREMENTS_ENTRY, text)


def write_bytecode(fmu_path: Path) -> None:
    """Add the compiled bytecode of the FMU's own Python modules in ``resources/`` for this interpreter
    (``__pycache__/<module>.<cache tag>.pyc``, PEP 3147), checked against its source by hash (PEP 552): a host
    unzips an FMU afresh for every instance, so without it the interpreter compiles the FMU's modules at every
    instantiation (30–35 ms an FMU on a loaded 2-core machine; a sweep's case pays it for each of its FMUs).
    Another Python version ignores them; an edited source makes Python compile it again (the hash no longer
    matches). Not for the copy of pythonfmu that pythonfmu bundles: a host with pythonfmu installed imports its
    own."""
    tag = sys.implementation.cache_tag
    if tag is None:  # an interpreter that caches no bytecode
        return
    with zipfile.ZipFile(fmu_path) as archive:
        sources = {info.filename: archive.read(info) for info in archive.infolist()
                   if info.filename.startswith("resources/") and info.filename.endswith(".py")
                   and info.filename.split("/")[1] not in BUNDLED_BY_PYTHONFMU}
    compiled = {}
    for name, source in sources.items():
        try:
            code = compile(source, name, "exec", dont_inherit=True)
        except SyntaxError:  # not a module this interpreter can import: it reports that itself when it tries
            continue
        folder, _, file = name.rpartition("/")
        pyc = f"{folder}/__pycache__/{file[:-3]}.{tag}.pyc"
        # magic, flags (hash-based, checked), the source's hash, the marshalled code (importlib's layout)
        compiled[pyc] = (importlib.util.MAGIC_NUMBER + (0b11).to_bytes(4, "little")
                         + importlib.util.source_hash(source) + marshal.dumps(code))
    with zipfile.ZipFile(fmu_path, "a", zipfile.ZIP_DEFLATED) as archive:
        for name, data in compiled.items():
            archive.writestr(name, data)


_ORDER = ["ModelExchange", "CoSimulation", "ScheduledExecution", "UnitDefinitions", "TypeDefinitions",
          "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure"]


def _real_variables(root: ElementTree.Element) -> list[tuple[ElementTree.Element, ElementTree.Element]]:
    """(variable, element that carries its unit) of every real variable: FMI 2.0's ScalarVariable and its Real,
    FMI 3.0's Float64 or Float32 (twice)."""
    if root.get("fmiVersion", "").startswith("3."):
        return [(v, v) for v in root.iterfind("ModelVariables/*") if v.tag in ("Float64", "Float32")]
    return [(v, v.find("Real")) for v in root.iter("ScalarVariable") if v.find("Real") is not None]


def set_unit_definitions(root: ElementTree.Element, units: Mapping[str, SiUnit | None]) -> None:
    """Replace the model description's ``UnitDefinitions`` by one ``Unit`` per name of ``units``, in its order,
    with its SI ``BaseUnit`` where known (FMI 2.0 §2.2.2, FMI 3.0 §2.4.3: value_SI = factor·value + offset,
    exponents of the SI base units), in the place the FMI schemas give it."""
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    definitions = ElementTree.Element("UnitDefinitions")
    for unit, si in units.items():
        element = ElementTree.SubElement(definitions, "Unit", name=unit)
        if si is not None:
            factor, offset, exponents = si
            base = {name: str(exponents[name]) for name in BASE_UNITS if exponents.get(name)}
            if factor != 1.0:
                base["factor"] = repr(factor)
            if offset:
                base["offset"] = repr(offset)
            ElementTree.SubElement(element, "BaseUnit", base)
    position = sum(1 for child in root if child.tag in _ORDER
                   and _ORDER.index(child.tag) < _ORDER.index("UnitDefinitions"))
    root.insert(position, definitions)


def write_units(fmu_path: Path) -> None:
    """Give every Real (FMI 3.0: Float64, Float32) variable whose description ends in "[unit]" an FMI unit,
    and each unit its SI ``BaseUnit`` where orchestrator/units.py knows it (in place)."""
    with zipfile.ZipFile(fmu_path) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist()}
    root = ElementTree.fromstring(entries["modelDescription.xml"])
    units: list[str] = []
    for variable, real in _real_variables(root):
        found = UNIT_IN_DESCRIPTION.search(variable.get("description", ""))
        if found:
            unit = found.group(1).strip()
            real.set("unit", unit)
            if unit not in units:
                units.append(unit)
    if not units:
        return
    set_unit_definitions(root, {unit: si_unit(unit) for unit in units})
    ElementTree.indent(root)
    entries["modelDescription.xml"] = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
    with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
