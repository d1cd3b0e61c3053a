"""Packaging a built-in FMU: pythonfmu's build, then what the project adds to its output.

``orchestrator.build`` decides *whether* an FMU needs building (its sources' digest against the stamp beside
the build) and imports this module only when one does: the standard-library modules for building (subprocess,
tempfile, zipfile, ast, ElementTree) and ``importlib.metadata`` stay out of every command that only finds its
FMUs up to date (``spacecosim validate``: docs/benchmarks.md, "Start-up").

Each FMU is built in a subprocess (``python -m pythonfmu build``): pythonfmu imports the façade to write the
model description, and that import must not happen inside the orchestrator's interpreter (the orchestrator
never imports physics, and a module imported here would shadow the FMU's bundled copy later; see
docs/architecture.md). After the build, the unit in brackets at the end of each variable's description
("Tension in the tether [N]") is written into the model description as an FMI ``unit`` attribute with its
``UnitDefinitions`` entry, which pythonfmu 0.7 does not do by itself; ``resources/requirements.txt`` lists the
distributions the FMU's Python code imports with the version ranges of pyproject.toml (what ``pythonfmu
deploy`` installs; the FMU bundles only its own packages and pythonfmu); and the FMU's own modules get their
bytecode for this interpreter.
"""

from __future__ import annotations

import ast
import importlib.util
import marshal
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from functools import cache
from importlib import metadata
from pathlib import Path
from xml.etree import ElementTree

from .build import BUNDLED_BY_PYTHONFMU, REQUIREMENTS_ENTRY, FmuSource, project_dependencies
from .errors import BuildError
from .units import BASE_UNITS, SiUnit, si_unit

UNIT_IN_DESCRIPTION = re.compile(r"\[([^\[\]]+)\]\s*$")


def package(source: FmuSource, target: Path) -> None:
    """Build ``source`` into ``target`` (replaced atomically: a reader never sees a half-written FMU);
    ``BuildError`` with pythonfmu's output when its build fails."""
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


def distribution_name(requirement: str) -> str:
    """The normalized distribution name of a requirement string (PEP 503)."""
    found = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    return re.sub(r"[-_.]+", "-", found.group(1)).lower() if found else ""


@cache
def module_distributions() -> dict[str, list[str]]:
    return metadata.packages_distributions()


# The part of a required package that the FMUs import and that its top-level import leaves lazy, preloaded with
# it: scipy's root finders (brentq, minimize), 0.7 s of CPU (``scipy.optimize`` imports ``scipy.special``)
HEAVY_SUBMODULES = {"scipy": ("scipy.optimize",)}


def preloaded_modules(fmus: Iterable) -> list[str]:
    """What a fork server imports for the cases or workers of these FMU files: ``required_modules``, each
    followed by its ``HEAVY_SUBMODULES``."""
    return [name for module in required_modules(fmus) for name in (module, *HEAVY_SUBMODULES.get(module, ()))]


def required_modules(fmus: Iterable) -> list[str]:
    """The top-level modules of the project's dependencies that these FMU files require, sorted."""
    wanted = {distribution_name(line) for path in fmus for line in _requirement_lines(str(path))}
    own = {distribution_name(requirement) for requirement in project_dependencies()}
    return sorted({module for module, dists in module_distributions().items() if not module.startswith("_")
                   and any(distribution_name(d) in wanted & own for d in dists)})


@cache
def _requirement_lines(fmu: str) -> tuple[str, ...]:
    """The requirement lines of an FMU's ``resources/requirements.txt`` (none when it has none or is unreadable)."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            text = archive.read(REQUIREMENTS_ENTRY).decode("utf-8", "replace")
    except (OSError, KeyError, zipfile.BadZipFile, ValueError):
        return ()
    return tuple(line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#"))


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
    pins = {distribution_name(r): r for r in project_dependencies()}
    lines: dict[str, set[str]] = {}
    problems = []
    for module in sorted(imported_modules(source)):
        distributions = module_distributions().get(module)
        if not distributions:
            problems.append(f"imports {module!r}, which no installed distribution provides")
            continue
        pinned = [pins[d] for d in map(distribution_name, distributions) if d in pins]
        if not pinned:
            problems.append(f"imports {module!r} (distribution {distributions[0]}), which pyproject.toml does not "
                            "declare in [project] dependencies")
        for pin in pinned:
            lines.setdefault(pin, set()).add(module)
    if problems:
        raise BuildError(f"FMU '{source.name}': " + "; ".join(problems))
    return [f"{pin}  # import {', '.join(sorted(lines[pin]))}" for pin in sorted(lines, key=str.lower)]


def _pythonfmu_modules(folder: Path) -> Path:
    """A copy of pythonfmu's Python modules (not its binaries) in ``folder``/pythonfmu, to bundle."""
    import pythonfmu

    copy = folder / "pythonfmu"
    copy.mkdir()
    for module in Path(pythonfmu.__file__).parent.glob("*.py"):
        shutil.copy2(module, copy / module.name)
    return copy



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


# ----------------------------------------------------------------------------------------------- numba's cache

# Distributions the built-in FMUs require whose code numba compiles at its first call in an environment: the
# helio FMU's lamberthub (its Izzo solver: 7 s of CPU on a 2-core machine, then 0.05 s loaded from numba's
# on-disk cache, which spacecosim_helio.lambert turns on; docs/trajectories.md, "The `helio` FMU")
COMPILED_BY_NUMBA = ("lamberthub",)
WARM_UP_TIMEOUT_S = 600.0
_WARM_UP = """
import sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=1.0)
"""


def numba_cache_is_missing(module: str) -> bool:
    """True when numba's on-disk cache holds nothing for the installed package ``module``: no index (``*.nbi``)
    where numba keeps it, under ``NUMBA_CACHE_DIR`` when that is set, else beside the package's sources, or in
    numba's user-wide folder (``~/.cache/numba``) when those are read-only. False when the package is absent."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.submodule_search_locations:
        return False
    folders = [Path(p) for p in spec.submodule_search_locations]
    if os.environ.get("NUMBA_CACHE_DIR"):
        folders = [Path(os.environ["NUMBA_CACHE_DIR"])]
    elif not all(os.access(folder, os.W_OK) for folder in folders):
        folders.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba")
    return not any(next(folder.rglob("*.nbi"), None) for folder in folders if folder.is_dir())


def warm_numba_cache(fmu: Path) -> list[str]:
    """Run the built FMU ``fmu`` for one second in a fresh interpreter (fmpy) when it requires a package that
    numba compiles (``COMPILED_BY_NUMBA``) and numba's cache holds nothing for it yet: its first use then
    compiles once and writes the cache, which every later process of this environment loads (a run, each case of
    a sweep) instead of compiling again. The packages warmed; ``BuildError`` when the run fails."""
    wanted = {distribution_name(line) for line in _requirement_lines(str(fmu))}
    missing = [m for m in COMPILED_BY_NUMBA if distribution_name(m) in wanted and numba_cache_is_missing(m)]
    if not missing:
        return []
    try:
        done = subprocess.run([sys.executable, "-c", _WARM_UP, str(fmu)], capture_output=True, text=True,
                              timeout=WARM_UP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise BuildError(f"FMU '{fmu.stem}': its first run, which fills numba's cache, took over "
                         f"{WARM_UP_TIMEOUT_S:g} s") from None
    if done.returncode != 0:
        raise BuildError(f"FMU '{fmu.stem}': its first run, which fills numba's cache, failed:\n"
                         f"{(done.stdout + done.stderr)[-2000:]}")
    return missing
