"""SSP 1.0 import: a System Structure and Parameterization package as a spacecosim scenario.

An ``.ssp`` package (a zip with ``SystemStructure.ssd`` at its root, SSP 1.0 section 7) becomes the TOML document
that ``scenario.load_scenario`` validates, so every check and message of a scenario applies to it; the FMUs are
extracted from the package into a folder and referenced by path. As libcosim does, the package may also be given
unzipped — a folder with ``SystemStructure.ssd`` — or as a bare system structure file (``X.ssd``), whose
references (``resources/helio.fmu``) are then files beside it (``package_files``). Read:

- ``ssd:Component`` (FMU, co-simulation) → ``[fmus.<name>]``; its ``ssd:Connector`` s are checked against the FMU's
  model description (name, type, unit);
- ``ssd:ParameterBinding`` on a component or on the system, with the parameter set inline
  (``ssd:ParameterValues``) or in an ``.ssv`` file (``source``, against the SSD or the component's source), with
  ``prefix``; bindings apply in document order, the system's after the components' (outer level wins). A value
  in another unit than the FMU variable's is converted (``ssd:Units``/``ssv:Units`` base units, or the units
  spacecosim knows, ``units.si_unit``);
- ``ssd:Connection`` → ``[[connections]]``; a unit conversion between the connectors (km → m) or an
  ``ssc:LinearTransformation`` becomes the connection's ``factor``/``offset`` (the master applies
  target = factor·source + offset); both on one connection, or a mapping transformation, are refused, naming it;
- ``ssd:DefaultExperiment`` (startTime, stopTime) with libcosim's annotations (``osp:FixedStepAlgorithm
  baseStepSize``; a component's ``osp:StepSizeHint`` becomes a step multiple, rounded up as libcosim does) and
  spacecosim's own ``sc:Experiment`` (exact step, algorithm, epoch, stop_when), which the exporter writes.

What a spacecosim scenario cannot hold is named, as an error when it changes what runs (nested systems, system
connectors, signal dictionaries, parameter mappings, transformations, model exchange, other component types) or
as a note when it does not (annotations of other tools, variant SSDs, a step rounded up). Graphical information
(geometry, notes of the diagram) is left out.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import posixpath
import re
import shutil
import struct
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree

import tomli_w

from .archives import ArchiveError, archive_problems, copy_member, read_member
from .errors import Problem, ScenarioError, SspImportError
from .model import NS_PER_S, FmuModel, Scenario, Value, Variable
from .modeldescription import read_fmu_model
from .resolver import Resolver
from .scenario import load_scenario
from .ssp import (
    FMU_MIME,
    NAMESPACES,
    OSP_ANNOTATION,
    PARAMETER_SET_MIME,
    SC_ANNOTATION,
    SSD_NAME,
    TYPE_ELEMENTS,
)
from .units import BASE_UNITS, SiUnit, si_unit
from .units import conversion as si_conversion

GRAPHICAL = {"ElementGeometry", "ConnectorGeometry", "ConnectionGeometry", "SystemGeometry", "GraphicalElements"}
_INSTANCE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

Units = Mapping[str, SiUnit]  # unit → (factor, offset, SI exponents): orchestrator/units.py


@dataclass
class SspImport:
    """A package read as a scenario: its TOML document, the FMU files it references, what was noted."""

    package: Path
    document: dict[str, Any]
    fmus: dict[str, Path]  # instance → extracted .fmu
    notes: list[str] = field(default_factory=list)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NAMESPACES[prefix]}}}{name}"


def _local(element: ElementTree.Element) -> tuple[str, str]:
    """(namespace prefix or the URI, local name) of an element."""
    uri, _, name = element.tag[1:].partition("}") if element.tag.startswith("{") else ("", "", element.tag)
    prefix = next((p for p, u in NAMESPACES.items() if u == uri), uri)
    return prefix, name


def _float(text: str | None, default: float | None = None) -> float | None:
    if text is None:
        return default
    return float(text)  # ValueError for the caller to report


# ----------------------------------------------------------------------------------------------- units


def _units(parent: ElementTree.Element | None, prefix: str) -> dict[str, SiUnit]:
    """The ``ssc:Unit`` definitions under ``parent`` (``ssd:Units`` or ``ssv:Units``); ``ssc:BaseUnit`` has the
    exponents of FMI 2.0's ``BaseUnit`` (``units.BASE_UNITS``)."""
    found: dict[str, SiUnit] = {}
    if parent is None:
        return found
    for unit in parent.iterfind(f"{prefix}:Units/ssc:Unit", NAMESPACES):
        base = unit.find("ssc:BaseUnit", NAMESPACES)
        if base is None or not unit.get("name"):
            continue
        exponents = {b: int(base.get(b, "0")) for b in BASE_UNITS if int(base.get(b, "0"))}
        found[unit.get("name")] = (float(base.get("factor", "1")), float(base.get("offset", "0")), exponents)
    return found


def conversion(source: str, target: str, units: Units) -> tuple[float, float] | str:
    """``(factor, offset)`` with value_target = factor·value_source + offset, or why there is none.

    A unit is looked up in ``units`` (the package's definitions), then among the units spacecosim knows; an
    empty unit (not declared) converts as the identity.
    """
    if not source or not target or source == target:
        return 1.0, 0.0
    a, b = (units.get(u) or si_unit(u) for u in (source, target))
    if a is None or b is None:
        unknown = [u for u, d in ((source, a), (target, b)) if d is None]
        return f"unit {' and '.join(map(repr, unknown))} has no definition in the package (ssd:Units) and is not " \
               f"one spacecosim knows"
    found = si_conversion(a, b)
    return f"{source!r} and {target!r} are not of the same dimension" if found is None else found


def _compose(*maps: tuple[float, float]) -> tuple[float, float]:
    factor, offset = 1.0, 0.0
    for f, o in maps:
        factor, offset = f * factor, f * offset + o
    return factor, offset


def _is_identity(factor: float, offset: float) -> bool:
    return math.isclose(factor, 1.0, rel_tol=4e-16, abs_tol=0.0) and abs(offset) < 1e-300


# ----------------------------------------------------------------------------------------------- reading


class _Reader:
    """Walks the SSD, collecting the scenario document, the problems and the notes."""

    def __init__(self, files: PackageFiles, fmu_dir: Path):
        self.package = files.path
        self.files = files
        self.fmu_dir = fmu_dir
        self.unreadable: set[str] = set()  # components named in a problem already (their FMU is missing, …)
        self.problems: list[Problem] = []
        self.notes: list[str] = []
        self.units: dict[str, tuple[float, float, dict[str, int]]] = {}
        self.components: dict[str, _Component] = {}  # by SSD name
        self.extracted: dict[str, Path | None] = {}  # package entry → extracted file (None: it could not be)
        self.base_step_ns: int | None = None

    def problem(self, where: str, message: str, file: str | None = None) -> None:
        self.problems.append(Problem(self.files.where(file or self.files.ssd), where, message))

    def xml(self, name: str, where: str) -> ElementTree.Element | None:
        try:
            return ElementTree.fromstring(self.files.read(name))
        except KeyError:
            self.problem(where, f"the package has no file {name!r}")
        except ValueError as exc:  # the member is damaged or unsafe (orchestrator/archives.py)
            self.problem(where, str(exc), name)
        except ElementTree.ParseError as exc:
            self.problem(where, f"{name} is not well-formed XML: {exc}")
        return None

    def extract(self, entry: str, where: str) -> Path | None:
        """Extract one FMU of the package into the FMU folder (once per entry, file names kept unique), its
        member checked as it is copied (orchestrator/archives.py); None, with a problem, when it cannot be."""
        if entry not in self.extracted:
            stem, n = posixpath.splitext(posixpath.basename(entry))[0], 1
            target = self.fmu_dir / f"{stem}.fmu"
            while target in self.extracted.values():
                n += 1
                target = self.fmu_dir / f"{stem}-{n}.fmu"
            self.fmu_dir.mkdir(parents=True, exist_ok=True)
            self.extracted[entry] = target  # (removed with the others if the import fails)
            try:
                with open(target, "wb") as sink:
                    self.files.copy(entry, sink)
            except ValueError as exc:  # a damaged or unsafe member (orchestrator/archives.py)
                target.unlink(missing_ok=True)
                self.problem(where, str(exc), entry)
                self.extracted[entry] = None
        return self.extracted[entry]

    def remove_extracted(self, created: bool) -> None:
        """Remove the files this import extracted (and the FMU folder, when it made it)."""
        for path in self.extracted.values():
            if path is not None:
                with contextlib.suppress(OSError):
                    path.unlink(missing_ok=True)
        if created:
            shutil.rmtree(self.fmu_dir, ignore_errors=True)

    def unsupported_children(self, element: ElementTree.Element, known: set[str], where: str) -> None:
        """A problem for every child element this reader does not know (never dropped silently)."""
        for child in element:
            prefix, name = _local(child)
            if name in known or name in GRAPHICAL:
                continue
            self.problem(where, f"{prefix}:{name} is not supported by spacecosim's SSP import")

    def annotations(self, element: ElementTree.Element, where: str) -> dict[str, ElementTree.Element]:
        """The ``ssc:Annotation`` s under ``ssd:Annotations``, by type; a note for each that is not read."""
        found = {}
        for annotation in element.iterfind("ssd:Annotations/ssc:Annotation", NAMESPACES):
            kind = annotation.get("type", "")
            if kind in (OSP_ANNOTATION, SC_ANNOTATION):
                found[kind] = annotation
            else:
                self.notes.append(f"{where}: annotation of type {kind!r} ignored (not one spacecosim reads)")
        return found

    # -- the document
    def read(self) -> dict[str, Any]:
        root = self.xml(self.files.ssd, "(package)")
        if root is None:
            return {}
        if root.tag != _q("ssd:SystemStructureDescription"):
            self.problem("(root)", f"the root element is {root.tag}, not ssd:SystemStructureDescription (SSP 1.0)")
            return {}
        if root.get("version") != "1.0":
            self.notes.append(f"the SSD says version {root.get('version')!r}; it is read as SSP 1.0")
        variants = self.files.other_ssds()
        if variants:
            self.notes.append(f"variant system structures not imported (only {self.files.ssd}): "
                              f"{', '.join(variants)}")
        self.units = _units(root, "ssd")
        self.unsupported_children(root, {"System", "Units", "DefaultExperiment", "Annotations", "Enumerations"},
                                  "SystemStructureDescription")
        self.annotations(root, "SystemStructureDescription")
        document: dict[str, Any] = {"simulation": self.simulation(root)}
        system = root.find("ssd:System", NAMESPACES)
        if system is None:
            self.problem("System", "missing ssd:System")
            return document
        document["simulation"] = {**self.system_identity(root, system), **document["simulation"]}
        document["fmus"], document["connections"] = self.system(system, document["simulation"])
        document["record"] = {"signals": ["*"]}
        return document

    def system_identity(self, root: ElementTree.Element, system: ElementTree.Element) -> dict[str, Any]:
        raw = root.get("name") or system.get("name") or self.package.stem
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", raw).strip("_") or "ssp"
        if name != raw:
            self.notes.append(f"the system {raw!r} is named {name!r} in the scenario (letters, digits, '-', '_', '.')")
        identity = {"name": name}
        if system.get("description"):
            identity["description"] = system.get("description")
        return identity

    # -- ssd:DefaultExperiment
    def simulation(self, root: ElementTree.Element) -> dict[str, Any]:
        simulation: dict[str, Any] = {}
        experiment = root.find("ssd:DefaultExperiment", NAMESPACES)
        where = "DefaultExperiment"
        if experiment is None:
            self.notes.append("the package has no ssd:DefaultExperiment: give simulation.stop and simulation.step "
                              "(--set simulation.stop=S --set simulation.step=S)")
            return simulation
        try:
            start = _float(experiment.get("startTime"), 0.0)
            stop = _float(experiment.get("stopTime"))
        except ValueError as exc:
            self.problem(where, f"startTime/stopTime: {exc}")
            return simulation
        if start:
            simulation["start"] = start
        if stop is not None:
            simulation["stop"] = stop
        annotations = self.annotations(experiment, where)
        osp = annotations.get(OSP_ANNOTATION)
        if osp is not None:
            for algorithm in osp.iterfind("osp:Algorithm/*", NAMESPACES):
                prefix, name = _local(algorithm)
                if name != "FixedStepAlgorithm":
                    self.problem(where, f"{prefix}:{name}: only osp:FixedStepAlgorithm runs here (fixed step)")
                    continue
                try:
                    step = float(algorithm.get("baseStepSize", ""))
                except ValueError:
                    self.problem(where, "osp:FixedStepAlgorithm needs a baseStepSize in seconds")
                    continue
                simulation["step"] = step
                self.base_step_ns = round(step * NS_PER_S)
                if algorithm.get("numWorkerThreads"):
                    self.notes.append("osp:FixedStepAlgorithm numWorkerThreads ignored (spacecosim steps the FMUs "
                                      "one after another in one process)")
        own = annotations.get(SC_ANNOTATION)
        experiment_sc = own.find("sc:Experiment", NAMESPACES) if own is not None else None
        if experiment_sc is not None:  # spacecosim's own, exact: it wins over the OSP step
            if experiment_sc.get("stepSizeNanoseconds"):
                self.base_step_ns = int(experiment_sc.get("stepSizeNanoseconds"))
                simulation["step"] = self.base_step_ns / NS_PER_S
            for attribute, key in (("algorithm", "algorithm"), ("epoch", "epoch"), ("stopWhen", "stop_when")):
                if experiment_sc.get(attribute):
                    simulation[key] = experiment_sc.get(attribute)
        if "step" not in simulation:
            self.notes.append("the package gives no communication step (no osp:FixedStepAlgorithm baseStepSize): "
                              "give one with --set simulation.step=S")
        return simulation

    # -- ssd:System
    def system(self, system: ElementTree.Element, simulation: dict[str, Any]) -> tuple[dict, list]:
        self.unsupported_children(system, {"Elements", "Connections", "ParameterBindings", "Annotations",
                                           "Connectors"}, "System")
        self.annotations(system, "System")
        connectors = [c.get("name") for c in system.iterfind("ssd:Connectors/ssd:Connector", NAMESPACES)]
        if connectors:
            self.notes.append(f"the system's own connectors are not exposed (a scenario runs as a whole): "
                              f"{', '.join(connectors)}")
        elements = system.find("ssd:Elements", NAMESPACES)
        if elements is not None:
            taken: set[str] = set()
            for element in elements:
                prefix, kind = _local(element)
                name = element.get("name", "")
                if kind == "Component":
                    component = _Component.read(self, element, taken)
                    if component is not None:
                        self.components[name] = component
                        taken.add(component.instance)
                    else:  # its problem is named: what refers to it is not a problem more
                        self.unreadable.add(name)
                elif kind in ("System", "SignalDictionaryReference"):
                    self.problem(f"Elements/{kind} {name!r}", f"{prefix}:{kind} is not supported: spacecosim runs "
                                 "flat systems of FMU components (no nested systems, no signal dictionaries)")
                else:
                    self.problem(f"Elements/{prefix}:{kind}", "not a component spacecosim can run")
        if not self.components and not self.problems:
            self.problem("Elements", "the system has no FMU component")
        self.bindings(system, None, "System")
        for component in self.components.values():
            component.step_multiple(self)
        fmus = {c.instance: c.table() for c in self.components.values()}
        return fmus, self.connections(system)

    # -- ssd:ParameterBindings
    def bindings(self, element: ElementTree.Element, component: _Component | None, where: str) -> None:
        for i, binding in enumerate(element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NAMESPACES)):
            here = f"{where}/ParameterBinding[{i + 1}]"
            kind = binding.get("type", PARAMETER_SET_MIME)
            if kind != PARAMETER_SET_MIME:
                self.problem(here, f"type {kind!r}: only SSP parameter sets ({PARAMETER_SET_MIME}) are read")
                continue
            self.unsupported_children(binding, {"ParameterValues", "Annotations"}, here)
            self.annotations(binding, here)
            if binding.find("ssd:ParameterMapping", NAMESPACES) is not None:
                continue  # named by unsupported_children: a mapping renames or transforms the values
            prefix = binding.get("prefix", "")
            source = binding.get("source")
            sets: list[tuple[ElementTree.Element, str]] = []
            if source is not None:
                base = self.files.ssd
                if binding.get("sourceBase", "SSD") == "component":
                    base = component.source if component is not None else self.files.ssd
                name = _resource(base, source)
                root = self.xml(name, here) if name is not None else None
                if name is None:
                    self.problem(here, f"source {source!r} is not a file of the package")
                elif root is not None and root.tag != _q("ssv:ParameterSet"):
                    self.problem(here, f"{name} is not an ssv:ParameterSet", file=name)
                elif root is not None:
                    sets.append((root, name))
            sets += [(s, self.files.ssd)
                     for s in binding.iterfind("ssd:ParameterValues/ssv:ParameterSet", NAMESPACES)]
            for parameter_set, file in sets:
                self.parameter_set(parameter_set, file, here, prefix, component)

    def parameter_set(self, parameter_set: ElementTree.Element, file: str, where: str, prefix: str,
                      component: _Component | None) -> None:
        units = {**self.units, **_units(parameter_set, "ssv")}
        for parameter in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NAMESPACES):
            name = prefix + parameter.get("name", "")
            here = f"{where}: Parameter {name!r}"
            target = component
            if target is None:  # a system-level name: <component>.<variable>
                owner = max((c for c in self.components if name.startswith(f"{c}.")), key=len, default=None)
                if owner is None and any(name.startswith(f"{c}.") for c in self.unreadable):
                    continue  # a component already named in a problem
                if owner is None:
                    self.problem(here, "names no component of the system (<component>.<parameter>)", file)
                    continue
                target, name = self.components[owner], name[len(owner) + 1:]
            if len(parameter) != 1:
                self.problem(here, "needs exactly one value element (ssv:Real, ssv:Integer, …)", file)
                continue
            value = target.value(self, parameter[0], name, units, here, file)
            if value is not None:
                target.parameters[name] = value

    # -- ssd:Connections
    def connections(self, system: ElementTree.Element) -> list[dict[str, str]]:
        found = []
        for connection in system.iterfind("ssd:Connections/ssd:Connection", NAMESPACES):
            start, end = connection.get("startElement"), connection.get("endElement")
            text = f"{start or '(system)'}.{connection.get('startConnector')} → " \
                   f"{end or '(system)'}.{connection.get('endConnector')}"
            where = f"Connection {text}"
            self.unsupported_children(connection, {"LinearTransformation", "Annotations"}, where)
            self.annotations(connection, where)
            if start is None or end is None:
                self.problem(where, "connects a connector of the system itself; spacecosim connects FMU components "
                             "only")
                continue
            ends = [self.components.get(start), self.components.get(end)]
            for name, component in zip((start, end), ends, strict=True):
                if component is None and name not in self.unreadable:  # an unreadable one is named already
                    self.problem(where, f"no component named {name!r} in the system")
            if None in ends:
                continue
            source, target = ends
            sv, tv = (c.variable(n) for c, n in ((source, connection.get("startConnector")),
                                                  (target, connection.get("endConnector"))))
            entry: dict[str, Any] = {"from": f"{source.instance}.{connection.get('startConnector')}",
                                     "to": f"{target.instance}.{connection.get('endConnector')}"}
            if sv is not None and tv is not None:
                mapped = self.transformation(connection, where, source, sv, target, tv)
                if mapped is not None and not _is_identity(*mapped):
                    entry["factor"], entry["offset"] = mapped
            found.append(entry)
        return found

    def transformation(self, connection: ElementTree.Element, where: str, source: _Component, sv: Variable,
                       target: _Component, tv: Variable) -> tuple[float, float] | None:
        """(factor, offset) of what the connection does to the value: its unit conversion or its linear
        transformation (None with a problem when it cannot be carried)."""
        maps = []
        unit_map = (1.0, 0.0)
        if sv.type == "Real" and tv.type == "Real":
            start_unit, end_unit = source.unit_of(sv.name) or sv.unit, target.unit_of(tv.name) or tv.unit
            steps = [(sv.unit, start_unit), (end_unit, tv.unit)]
            if connection.get("suppressUnitConversion", "false") not in ("true", "1"):
                steps.insert(1, (start_unit, end_unit))
            for a, b in steps:
                found = conversion(a, b, self.units)
                if isinstance(found, str):
                    self.problem(where, f"cannot pass {a} to {b}: {found}")
                    return None
                maps.append(found)
            unit_map = _compose(*maps)
        linear = connection.find("ssc:LinearTransformation", NAMESPACES)
        if linear is None:
            return unit_map
        try:
            factor, offset = float(linear.get("factor", "1")), float(linear.get("offset", "0"))
        except ValueError as exc:
            self.problem(where, f"ssc:LinearTransformation: {exc}")
            return None
        if not _is_identity(factor, offset) and not _is_identity(*unit_map):
            self.problem(where, f"both converts units (× {unit_map[0]:.17g} + {unit_map[1]:.17g}) and has an "
                         f"ssc:LinearTransformation (factor={factor:g} offset={offset:g}): which applies first is "
                         "not carried")
            return None
        return (factor, offset) if not _is_identity(factor, offset) else unit_map


def _resource(base: str, source: str) -> str | None:
    """The package entry a URI reference names, resolved against the entry ``base``; None if outside the package."""
    parsed = urlparse(source)
    if parsed.scheme or parsed.netloc:
        return None
    path = posixpath.normpath(posixpath.join(posixpath.dirname(base), unquote(parsed.path)))
    return None if path.startswith("..") or path.startswith("/") else path


@dataclass
class _Component:
    """One ``ssd:Component``: its FMU, its connectors and the parameter values bound to it."""

    name: str
    instance: str
    source: str  # package entry of the FMU
    path: Path  # extracted FMU
    model: FmuModel
    connectors: dict[str, ElementTree.Element]
    step_size_hint_s: float | None = None
    multiple: int = 1
    parameters: dict[str, Value] = field(default_factory=dict)

    @classmethod
    def read(cls, reader: _Reader, element: ElementTree.Element, taken: set[str]) -> _Component | None:
        name = element.get("name", "")
        where = f"Component {name!r}"
        kind = element.get("type", FMU_MIME)
        if kind != FMU_MIME:
            reader.problem(where, f"type {kind!r}: spacecosim runs FMU components ({FMU_MIME}) only")
            return None
        if element.get("implementation", "any") == "ModelExchange":
            reader.problem(where, "implementation=\"ModelExchange\": spacecosim runs FMUs as co-simulation")
            return None
        reader.unsupported_children(element, {"Connectors", "ParameterBindings", "Annotations"}, where)
        source = element.get("source", "")
        entry = _resource(reader.files.ssd, source)
        if entry is None or not reader.files.exists(entry):
            inside = ("below the folder of the system structure" if isinstance(reader.files, _Folder)
                      else "inside the package")
            reader.problem(where, f"source {source!r} is not a file of the package (the FMU must be {inside})")
            return None
        path = reader.extract(entry, where)
        if path is None:
            return None
        try:
            model = read_fmu_model(path)
        except ArchiveError as exc:
            reader.problem(where, f"the FMU {source} cannot be used: {'; '.join(exc.problems)}", entry)
            return None
        except Exception as exc:  # a broken FMU: report it, do not crash
            reader.problem(where, f"cannot read {source} as an FMI 2.0 co-simulation FMU: {exc}")
            return None
        instance = re.sub(r"\W", "_", name, flags=re.ASCII) or "fmu"
        if not _INSTANCE_NAME.fullmatch(instance):
            instance = f"_{instance}"
        while instance in taken:
            instance += "_"
        if instance != name:
            reader.notes.append(f"component {name!r} is FMU instance {instance!r} in the scenario (an instance name "
                                "is letters, digits and '_')")
        connectors = {c.get("name", ""): c for c in element.iterfind("ssd:Connectors/ssd:Connector", NAMESPACES)}
        component = cls(name, instance, entry, path, model, connectors)
        component.check_connectors(reader, where)
        osp = reader.annotations(element, where).get(OSP_ANNOTATION)
        hint = osp.find("osp:StepSizeHint", NAMESPACES) if osp is not None else None
        if hint is not None:
            try:
                component.step_size_hint_s = float(hint.get("value", ""))
            except ValueError:
                reader.problem(where, "osp:StepSizeHint needs a value in seconds")
        reader.bindings(element, component, where)
        return component

    def check_connectors(self, reader: _Reader, where: str) -> None:
        for name, connector in self.connectors.items():
            here = f"{where}: Connector {name!r}"
            variable = self.model.variables.get(name)
            if variable is None:
                reader.problem(here, f"the FMU {self.source} ({self.model.model_name}) has no variable {name!r}")
                continue
            typed = [_local(child)[1] for child in connector if _local(child)[1] in (*TYPE_ELEMENTS, "Enumeration",
                                                                                       "Binary")]
            expected = "Integer" if variable.type == "Enumeration" else variable.type
            if typed and typed[0] not in (variable.type, expected):
                reader.problem(here, f"is ssc:{typed[0]} but the FMU variable is {variable.type}")
            kind = connector.get("kind", "")
            if kind in ("input", "output", "parameter") and kind != variable.causality:
                reader.notes.append(f"{here}: kind {kind!r}, the FMU variable's causality is "
                                    f"{variable.causality!r} (the FMU's is used)")

    def variable(self, name: str | None) -> Variable | None:
        """The FMU variable of a connector (None when the FMU has none: the scenario check names it)."""
        return self.model.variables.get(name or "")

    def unit_of(self, connector: str) -> str:
        real = self.connectors.get(connector)
        real = real.find("ssc:Real", NAMESPACES) if real is not None else None
        return real.get("unit", "") if real is not None else ""

    def value(self, reader: _Reader, element: ElementTree.Element, name: str, units: Units, where: str,
              file: str) -> Value | None:
        """The typed value of one ``ssv:Parameter``'s value element, in the FMU variable's unit."""
        _, kind = _local(element)
        text = element.get("value")
        if kind == "Binary":
            reader.problem(where, "ssv:Binary parameters are not supported", file)
            return None
        if text is None:
            reader.problem(where, f"ssv:{kind} has no value", file)
            return None
        variable = self.model.variables.get(name)
        try:
            if kind == "Real":
                value: Value = float(text)
                unit, fmu_unit = element.get("unit", ""), variable.unit if variable is not None else ""
                found = conversion(unit, fmu_unit, units)
                if isinstance(found, str):
                    reader.problem(where, f"cannot convert {unit} to {fmu_unit}: {found}", file)
                    return None
                if not _is_identity(*found):
                    converted = found[0] * value + found[1]
                    reader.notes.append(f"{self.instance}.{name} = {text} {unit} converted to {converted!r} "
                                        f"{fmu_unit}")
                    value = converted
                return value
            if kind == "Integer":
                return int(text)
            if kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError(f"not an xs:boolean: {text!r}")
                return text in ("true", "1")
            if kind == "String":
                return text
            if kind == "Enumeration":
                return self.enumeration_value(name, text)
        except (ValueError, KeyError) as exc:
            reader.problem(where, f"ssv:{kind} value {text!r}: {exc}", file)
            return None
        reader.problem(where, f"ssv:{kind} is not an SSP 1.0 parameter type", file)
        return None

    def enumeration_value(self, name: str, item: str) -> int:
        from fmpy import read_model_description

        description = read_model_description(str(self.path), validate=False)
        variable = next((v for v in description.modelVariables if v.name == name), None)
        if variable is None or variable.declaredType is None:
            raise ValueError(f"{name!r} is not an Enumeration variable of the FMU")
        for candidate in variable.declaredType.items:
            if candidate.name == item:
                return int(candidate.value)
        raise ValueError(f"no item {item!r} in {variable.declaredType.name}")

    def step_multiple(self, reader: _Reader) -> None:
        """osp:StepSizeHint → a whole number of base steps, rounded up as libcosim's fixed-step algorithm does."""
        if self.step_size_hint_s is None:
            return
        where = f"Component {self.name!r}"
        if reader.base_step_ns is None:
            reader.problem(where, "osp:StepSizeHint needs the base step (osp:FixedStepAlgorithm baseStepSize)")
            return
        hint_ns = round(self.step_size_hint_s * NS_PER_S)
        self.multiple = max(1, -(-hint_ns // reader.base_step_ns))
        if self.multiple * reader.base_step_ns != hint_ns:
            reader.notes.append(f"{where}: osp:StepSizeHint {self.step_size_hint_s:g} s is not a whole number of "
                                f"base steps; it steps every {self.multiple} steps "
                                f"({self.multiple * reader.base_step_ns / NS_PER_S:g} s), as libcosim does")

    def table(self) -> dict[str, Any]:
        table: dict[str, Any] = {"fmu": str(self.path)}
        if self.multiple != 1:
            table["step_multiple"] = self.multiple
        if self.parameters:
            table["parameters"] = dict(self.parameters)
        return table


def import_ssp(package: str | Path, fmu_dir: str | Path) -> SspImport:
    """Read an SSP 1.0 package as a scenario document, extracting its FMUs into ``fmu_dir``.

    Raises ``SspImportError`` listing every problem (what the package holds that spacecosim cannot run, or
    cannot run as the package means it).
    """
    package, fmu_dir = Path(package), Path(fmu_dir)
    files = package_files(package)
    try:
        reader = _Reader(files, fmu_dir)
        created = not fmu_dir.exists()
        try:
            document = reader.read()
        except OSError as exc:  # the FMU folder cannot be written (or a file of a folder package read)
            reader.remove_extracted(created)
            raise SspImportError([Problem(str(package), "(FMUs)", f"cannot extract into {fmu_dir}: {exc}")]) from None
        except BaseException:
            reader.remove_extracted(created)
            raise
    finally:
        files.close()
    if reader.problems:
        reader.remove_extracted(created)
        raise SspImportError(reader.problems)
    return SspImport(package, document, {c.instance: c.path for c in reader.components.values()}, reader.notes)


# ----------------------------------------------------------------------------------------------- the package


class _Zip:
    """The files of an ``.ssp`` package (a zip), by entry name."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.archive = zipfile.ZipFile(path)
        except (OSError, zipfile.BadZipFile, ValueError, NotImplementedError, EOFError, struct.error) as exc:
            raise SspImportError([Problem(str(path), "(file)", f"not a readable SSP package (zip): {exc}")]) from None
        unsafe = archive_problems(self.archive)  # names, methods, encryption, declared sizes: before any read
        if unsafe:
            self.archive.close()
            raise SspImportError([Problem(str(path), "(file)", text) for text in unsafe])
        self.names = set(self.archive.namelist())
        self.ssd = SSD_NAME

    def where(self, entry: str) -> str:
        return f"{self.path}!{entry}"

    def exists(self, entry: str) -> bool:
        return entry in self.names

    def read(self, entry: str) -> bytes:
        """The member's bytes, checked (orchestrator/archives.py): ``KeyError`` when absent, ``ValueError`` when
        damaged."""
        return read_member(self.archive, entry)

    def copy(self, entry: str, sink: BinaryIO) -> None:
        """Copy the member into ``sink``, checking its CRC and size (``ValueError`` when damaged)."""
        copy_member(self.archive, self.archive.getinfo(entry), sink)

    def other_ssds(self) -> list[str]:
        return sorted(n for n in self.names if n.endswith(".ssd") and "/" not in n and n != self.ssd)

    def close(self) -> None:
        self.archive.close()


class _Folder:
    """The files of an unzipped package: a folder with ``SystemStructure.ssd``, or the folder of a bare ``.ssd``
    file (which is then the system structure, whatever its name)."""

    def __init__(self, root: Path, ssd: str):
        self.root, self.ssd = root, ssd
        self.path = root if ssd == SSD_NAME else root / ssd

    def where(self, entry: str) -> str:
        return str(self.root / entry)

    def exists(self, entry: str) -> bool:
        return (self.root / entry).is_file()

    def read(self, entry: str) -> bytes:
        try:
            return (self.root / entry).read_bytes()
        except FileNotFoundError:
            raise KeyError(entry) from None

    def copy(self, entry: str, sink: BinaryIO) -> None:
        with open(self.root / entry, "rb") as source:
            shutil.copyfileobj(source, sink)

    def other_ssds(self) -> list[str]:
        return [] if self.ssd != SSD_NAME else sorted(
            p.name for p in self.root.glob("*.ssd") if p.is_file() and p.name != self.ssd)

    def close(self) -> None:
        pass


PackageFiles = _Zip | _Folder


def package_kind(path: Path) -> str | None:
    """How ``path`` is read as an SSP package: "zip" (``.ssp``), "folder" (a folder with ``SystemStructure.ssd``),
    "ssd" (a bare ``.ssd``), or None (not an SSP package: a scenario file, or nothing spacecosim reads)."""
    if path.is_dir():
        return "folder" if (path / SSD_NAME).is_file() else None
    suffix = path.suffix.lower()
    return {".ssp": "zip", ".ssd": "ssd"}.get(suffix)


def package_files(path: str | Path) -> PackageFiles:
    """The files of the SSP package at ``path`` (see ``package_kind``); ``SspImportError`` when it is none."""
    path = Path(path)
    kind = package_kind(path)
    if kind == "zip":
        return _Zip(path)
    if kind == "folder":
        return _Folder(path, SSD_NAME)
    if kind == "ssd":
        if not path.is_file():
            raise SspImportError([Problem(str(path), "(file)", "file not found")])
        return _Folder(path.parent, path.name)
    raise SspImportError([Problem(str(path), "(file)", f"not an SSP package: expected an .ssp file, a folder with "
                                                       f"{SSD_NAME} or an .ssd file")])


# ----------------------------------------------------------------------------------------------- TOML


def scenario_toml(imported: SspImport, target: Path) -> str:
    """The scenario document as TOML text for the file ``target`` (FMU paths relative to its folder), written
    by tomli-w."""
    document = imported.document
    folder = target.resolve().parent
    lines = [f"# Imported from the SSP package {imported.package.name} by `spacecosim import-ssp`.",
             "# FMUs extracted from the package; edit freely (docs/other-tools.md)."]
    lines += [f"# note: {note}" for note in imported.notes]
    fmus = {}
    for instance, spec in document["fmus"].items():
        path = Path(spec["fmu"]).resolve()
        with contextlib.suppress(ValueError):
            path = path.relative_to(folder)
        fmus[instance] = {"fmu": path.as_posix(), **{k: v for k, v in spec.items() if k not in ("fmu", "parameters")}}
        if spec.get("parameters"):
            fmus[instance]["parameters"] = spec["parameters"]
    parts = [tomli_w.dumps({"simulation": document["simulation"], "fmus": fmus})]
    parts += [f"[[connections]]\n{tomli_w.dumps(connection)}" for connection in document["connections"]]
    parts.append(tomli_w.dumps({"record": document["record"]}))  # (tomli-w writes [[tables]] inline)
    return "\n".join(lines) + "\n\n" + "\n".join(parts)


def write_scenario(imported: SspImport, target: str | Path) -> Path:
    """Write the imported scenario as TOML at ``target``; ``SspImportError`` when it cannot be written."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(scenario_toml(imported, target))
    except OSError as exc:
        raise SspImportError([Problem(str(imported.package), "(scenario)", f"cannot write {target}: {exc}")]) from None
    return target


# ----------------------------------------------------------------------------------------------- running


def _hash_file(digest, path: Path) -> None:
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)


def cache_folder(package: Path) -> Path:
    """Where ``load_ssp`` extracts a package: one folder per package content, shared by the runs of it. The
    content of an unzipped package is its system structure and every file below its folder that the system
    structure names as a ``source`` (FMUs, parameter sets), by name and bytes."""
    digest = hashlib.sha256(Path(__file__).read_bytes())  # a changed importer writes a new scenario
    files = package_files(package)
    try:
        if isinstance(files, _Zip):
            _hash_file(digest, package)
        else:
            digest.update(str(files.path.resolve()).encode() + b"\0")
            ssd = files.read(files.ssd)
            digest.update(ssd)
            for entry in _sources(ssd, files.ssd):
                if files.exists(entry):
                    digest.update(entry.encode() + b"\0")
                    _hash_file(digest, files.root / entry)
    except KeyError:  # no system structure: the import names the problem
        pass
    finally:
        files.close()
    stem = package.stem if package.is_file() else package.resolve().name
    return Path(tempfile.gettempdir()) / "spacecosim-ssp" / f"{stem}-{digest.hexdigest()[:16]}"


def _sources(ssd: bytes, ssd_entry: str) -> list[str]:
    """The package entries an SSD's ``source`` attributes name (components, parameter sets), resolved."""
    try:
        root = ElementTree.fromstring(ssd)
    except ElementTree.ParseError:
        return []
    found = []
    for component in root.iter(_q("ssd:Component")):
        base = _resource(ssd_entry, component.get("source", ""))
        found.append(base)
        for binding in component.iter(_q("ssd:ParameterBinding")):
            if binding.get("source"):
                relative_to = base if binding.get("sourceBase") == "component" and base else ssd_entry
                found.append(_resource(relative_to, binding.get("source")))
    for binding in root.iter(_q("ssd:ParameterBinding")):
        if binding.get("source") and binding.get("sourceBase", "SSD") != "component":
            found.append(_resource(ssd_entry, binding.get("source")))
    return sorted({entry for entry in found if entry})


def prepare(package: str | Path) -> tuple[Path, list[str]]:
    """The scenario file of an SSP package (extracted once into ``cache_folder``) and the import's notes."""
    package = Path(package)
    if package_kind(package) is None or not (package.is_file() or package.is_dir()):
        raise SspImportError([Problem(str(package), "(file)", "file not found" if not package.exists() else
                                      f"not an SSP package: expected an .ssp file, a folder with {SSD_NAME} or an "
                                      ".ssd file")])
    folder = cache_folder(package)
    scenario_file = folder / "scenario.toml"
    notes_file = folder / "notes.json"
    if not scenario_file.exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
        try:
            imported = import_ssp(package, staging)
            text = scenario_toml(imported, staging / "scenario.toml")
            (staging / "scenario.toml").write_text(text)
            (staging / "notes.json").write_text(json.dumps(imported.notes))
            try:
                staging.rename(folder)  # atomic: a concurrent run sees all of it or none
            except OSError:  # another run was first
                shutil.rmtree(staging, ignore_errors=True)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return scenario_file, json.loads(notes_file.read_text())


def load_ssp(package: str | Path, overrides: Mapping[str, Value] | None = None, *,
             resolve: Resolver | None = None) -> tuple[Scenario, list[str]]:
    """An SSP package as a validated ``Scenario`` (with ``overrides``), and the import's notes.

    A problem of the scenario names the package and the scenario file it was imported as.
    """
    scenario_file, notes = prepare(package)
    try:
        return load_scenario(scenario_file, overrides, resolve=resolve), notes
    except ScenarioError as exc:
        where = f"{package} (imported as {scenario_file})"
        raise ScenarioError([Problem(where if p.file == str(scenario_file) else p.file, p.key, p.message)
                             for p in exc.problems]) from None
