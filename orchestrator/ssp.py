"""SSP 1.0 export: a scenario as a System Structure and Parameterization package that other tools load.

An ``.ssp`` file is a zip with ``SystemStructure.ssd`` at its root and the FMUs under ``resources/``
(SSP 1.0, section 7). The system structure holds

- one ``ssd:Component`` per FMU instance (``source="resources/<file>.fmu"``), with a ``ssd:Connector`` for each
  input, output and parameter, typed (``ssc:Real unit="km"``, ``ssc:Integer``, ``ssc:Boolean``, ``ssc:String``);
- the scenario's parameter values (``epoch_utc`` included) as an ``ssd:ParameterBinding`` with an inline
  ``ssv:ParameterSet`` per component (names relative to the component, as SSP 1.0 defines them);
- one ``ssd:Connection`` per connection (startElement/startConnector → endElement/endConnector);
- ``ssd:Units``: every unit used, as an SI ``ssc:BaseUnit`` with factor and offset;
- ``ssd:DefaultExperiment`` (startTime, stopTime) whose annotations carry the communication step: the Open
  Simulation Platform's ``osp:FixedStepAlgorithm baseStepSize`` (read by libcosim), and spacecosim's own
  ``sc:Experiment`` (step, algorithm, epoch); a step multiple becomes libcosim's ``osp:StepSizeHint``.

What SSP 1.0 cannot express is reported, not silently dropped: scheduled events, ``stop_when``, and the
Gauss–Seidel ordering (SSP tools use their own master algorithm, e.g. libcosim's Jacobi-like fixed step).
Prefixes are the standard's (``ssd``, ``ssc``, ``ssv``): libcosim's parser matches them literally.
"""

from __future__ import annotations

import contextlib
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from .errors import SspExportError
from .model import NS_PER_S, FmuInstance, Scenario, Value, Variable
from .units import si_unit

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
SC = "urn:spacecosim:ssp-annotations:1"
NAMESPACES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "sc": SC}
SSD_NAME = "SystemStructure.ssd"
FMU_MIME = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME = "application/x-ssp-parameter-set"  # ssd:ParameterBinding type (the SSP 1.0 default)
OSP_ANNOTATION = "com.opensimulationplatform"  # ssc:Annotation type of libcosim's osp:* elements
SC_ANNOTATION = "org.spacecosim.experiment"  # ssc:Annotation type of spacecosim's sc:Experiment
CONNECTOR_KINDS = {"input": "input", "output": "output", "parameter": "parameter"}
TYPE_ELEMENTS = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}

for _prefix, _uri in NAMESPACES.items():
    ElementTree.register_namespace(_prefix, _uri)


@dataclass(frozen=True)
class SspExport:
    """What ``export_ssp`` wrote: the package, its FMU resources, and what SSP 1.0 could not carry."""

    path: Path
    resources: Mapping[str, str]  # FMU instance -> resource path in the package
    notes: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------------------------- units

# ----------------------------------------------------------------------------------------------- XML


def _q(prefix: str, tag: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


def _sub(parent: ElementTree.Element, prefix: str, tag: str, **attributes: Any) -> ElementTree.Element:
    return ElementTree.SubElement(parent, _q(prefix, tag), {k: str(v) for k, v in attributes.items()})


def _number(value: float) -> str:
    """A double as XML Schema writes it: shortest round-trip repr."""
    return repr(float(value))


def _literal(kind: str, value: Value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return _number(value)
    if kind in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _connector(parent: ElementTree.Element, variable: Variable) -> None:
    connector = _sub(parent, "ssd", "Connector", name=variable.name, kind=CONNECTOR_KINDS[variable.causality])
    kind = TYPE_ELEMENTS.get(variable.type)
    if kind == "Real" and variable.unit:
        _sub(connector, "ssc", kind, unit=variable.unit)
    elif kind is not None:
        _sub(connector, "ssc", kind)
    # an Enumeration connector needs its type's name, which a scenario does not keep: left untyped (SSP
    # 1.0 then takes the FMU variable's type)


def _parameter_set(parent: ElementTree.Element, instance: FmuInstance) -> None:
    set_ = _sub(parent, "ssv", "ParameterSet", version="1.0", name=f"{instance.name}.parameters")
    parameters = _sub(set_, "ssv", "Parameters")
    for name, value in instance.parameters.items():
        variable = instance.model.variables[name]
        kind = "Integer" if variable.type == "Enumeration" else variable.type
        parameter = _sub(parameters, "ssv", "Parameter", name=name)
        attributes = {"value": _literal(kind, value)}
        if kind == "Real" and variable.unit:
            attributes["unit"] = variable.unit
        _sub(parameter, "ssv", kind, **attributes)


def _component(parent: ElementTree.Element, instance: FmuInstance, source: str, step_ns: int) -> None:
    component = _sub(parent, "ssd", "Component", name=instance.name, type=FMU_MIME, source=source,
                     implementation="CoSimulation")
    connectors = _sub(component, "ssd", "Connectors")
    for variable in instance.model.variables.values():
        if variable.causality in CONNECTOR_KINDS and variable.variability != "constant":
            _connector(connectors, variable)
    if instance.parameters:
        binding = _sub(_sub(component, "ssd", "ParameterBindings"), "ssd", "ParameterBinding")
        _parameter_set(_sub(binding, "ssd", "ParameterValues"), instance)
    if instance.step_multiple != 1:
        annotation = _sub(_sub(component, "ssd", "Annotations"), "ssc", "Annotation", type=OSP_ANNOTATION)
        _sub(annotation, "osp", "StepSizeHint", value=_number(instance.step_multiple * step_ns / NS_PER_S))


def _units(parent: ElementTree.Element, scenario: Scenario, notes: list[str]) -> None:
    used = list(dict.fromkeys(v.unit for i in scenario.fmus.values() for v in i.model.variables.values()
                              if v.unit and v.type == "Real" and v.causality in CONNECTOR_KINDS))
    defined = []
    for unit in used:
        si = si_unit(unit)
        if si is None:
            notes.append(f"unit {unit!r} has no SI definition here; it is written as a name only")
            continue
        defined.append((unit, si))
    if not defined:
        return
    units = _sub(parent, "ssd", "Units")
    for unit, (factor, offset, exponents) in defined:
        base = {k: v for k, v in exponents.items()}
        if factor != 1.0:
            base["factor"] = _number(factor)
        if offset:
            base["offset"] = _number(offset)
        _sub(_sub(units, "ssc", "Unit", name=unit), "ssc", "BaseUnit", **base)


def _default_experiment(parent: ElementTree.Element, scenario: Scenario) -> None:
    sim = scenario.simulation
    attributes = {"startTime": _number(sim.start_ns / NS_PER_S)}
    if sim.stop_ns is not None:
        attributes["stopTime"] = _number(sim.stop_ns / NS_PER_S)
    experiment = _sub(parent, "ssd", "DefaultExperiment", **attributes)
    annotations = _sub(experiment, "ssd", "Annotations")
    osp = _sub(annotations, "ssc", "Annotation", type=OSP_ANNOTATION)
    _sub(_sub(osp, "osp", "Algorithm"), "osp", "FixedStepAlgorithm", baseStepSize=_number(sim.step_s))
    own = _sub(annotations, "ssc", "Annotation", type=SC_ANNOTATION)
    _sub(own, "sc", "Experiment", stepSize=_number(sim.step_s), stepSizeNanoseconds=sim.step_ns,
         algorithm=sim.algorithm, epoch=sim.epoch.isoformat().replace("+00:00", "Z"),
         **({"stopWhen": str(sim.stop_when)} if sim.stop_when is not None else {}))


def system_structure(scenario: Scenario, sources: Mapping[str, str], notes: list[str] | None = None
                     ) -> ElementTree.Element:
    """The ``ssd:SystemStructureDescription`` of a scenario; ``sources`` maps FMU instance → resource path."""
    notes = notes if notes is not None else []
    sim = scenario.simulation
    root = ElementTree.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": sim.name, "generationTool": f"spacecosim {metadata.version('spacecosim')}",
        "generationDateAndTime": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
    })
    system = _sub(root, "ssd", "System", name=sim.name, **({"description": sim.description}
                                                             if sim.description else {}))
    elements = _sub(system, "ssd", "Elements")
    for name, instance in scenario.fmus.items():
        _component(elements, instance, sources[name], sim.step_ns)
    if scenario.connections:
        connections = _sub(system, "ssd", "Connections")
        for c in scenario.connections:
            _sub(connections, "ssd", "Connection", startElement=c.source.fmu, startConnector=c.source.variable,
                 endElement=c.target.fmu, endConnector=c.target.variable)
    _units(root, scenario, notes)
    _default_experiment(root, scenario)
    ElementTree.indent(root)
    return root


def _resources(scenario: Scenario) -> dict[str, tuple[str, Path]]:
    """FMU instance → (resource path, file): one resource per distinct FMU file, names made unique."""
    by_file: dict[Path, str] = {}
    taken: set[str] = set()
    chosen = {}
    for name, instance in scenario.fmus.items():
        path = Path(instance.model.path).resolve()
        if path not in by_file:
            stem, n = path.stem, 1
            entry = f"resources/{stem}.fmu"
            while entry in taken:
                n += 1
                entry = f"resources/{stem}-{n}.fmu"
            taken.add(entry)
            by_file[path] = entry
        chosen[name] = (by_file[path], path)
    return chosen


def _limits(scenario: Scenario) -> list[str]:
    sim = scenario.simulation
    notes = []
    if sim.algorithm == "gauss-seidel":
        notes.append("the scenario uses gauss-seidel; SSP carries no algorithm ordering and SSP tools use their "
                     "own master (libcosim's fixed step is Jacobi-like): expect differences of the order of one "
                     "step's change where FMUs feed each other (spacecosim's import-ssp reads it back from the "
                     "sc:Experiment annotation)")
    if scenario.events:
        notes.append(f"{len(scenario.events)} scheduled event(s) are not exported: SSP 1.0 has no events")
    if sim.stop_when is not None:
        notes.append(f"stop_when = {sim.stop_when} is kept only as a spacecosim annotation: SSP 1.0 has no "
                     "stop condition")
    if sim.stop_ns is None:
        notes.append("the scenario has no stop time: DefaultExperiment has no stopTime")
    return notes


def export_ssp(scenario: Scenario, target: str | Path) -> SspExport:
    """Write ``scenario`` as an SSP 1.0 package at ``target``; returns what was written and what was not.

    Raises ``SspExportError`` when the package cannot be written.
    """
    target = Path(target)
    resources = _resources(scenario)
    notes = _limits(scenario)
    root = system_structure(scenario, {name: entry for name, (entry, _) in resources.items()}, notes)
    document = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
    staged = target.with_name(f".{target.name}.part")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, document)
            for entry, path in dict(resources.values()).items():
                archive.write(path, entry, compress_type=zipfile.ZIP_STORED)  # an FMU is a zip already
        staged.replace(target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            staged.unlink(missing_ok=True)
        raise SspExportError(f"cannot write {target}: {exc}") from exc
    return SspExport(target, {name: entry for name, (entry, _) in resources.items()}, notes)


def fmpy_parameter_set(ssp_path: str | Path):
    """The package's component parameter bindings as one fmpy ``ParameterSet`` for ``simulate_ssp``.

    fmpy 0.3's ``simulate_ssp`` reads the bindings but does not apply them; it applies only the
    ``parameter_set`` argument, whose names are ``<component>.<variable>``.
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    merged = ParameterSet(name="bindings")
    for component in find_components(read_ssd(str(ssp_path)).system):
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    merged.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type,
                                                       value=p.value, unit=p.unit))
    return merged
