"""A scenario as one FMU: a co-simulation container of its FMUs, for hosts that take a single FMU.

The container is FMU Manipulation Toolbox's ``fmucontainer`` (``pip install fmu-manipulation-toolbox``, the
``container`` extra), driven through its Python API (``AssemblyNode``): one embedded FMU per scenario instance
(named after it), the scenario's connections as its links, the parameter values as start values, the recorded
outputs exposed as ``<fmu>.<variable>``, every input no connection feeds exposed as the container's input
``<fmu>.<variable>`` (its start value the scenario's, else the FMU's), and the communication step as its
internal step. Its runtime steps every embedded FMU from t_k with the inputs of t_k, then transfers the
outputs: spacecosim's ``jacobi``.

The container is an FMI 3.0 FMU when every embedded FMU is one (``spacecosim export-fmu --fmi 3``), else an FMI
2.0 FMU: the toolbox exposes a variable only as a type of the container's own FMI version, so an FMI 3.0
Boolean (or Float32, Int8, …) cannot be an output of an FMI 2.0 container, nor an FMI 2.0 Boolean one of an FMI
3.0 container; such a variable is left out and reported.

The toolbox writes a model description that ``fmpy validate`` rejects; ``fix_model_description`` corrects it
after the toolbox has written the container: the local variables that hold linked values take the names of the
exposed outputs ("a.y" twice), so they become ``links.<name>``, and the model structure lists as initial
unknowns every output, also those with ``initial="exact"``, which FMI 2.0 (section 2.2.8) and FMI 3.0 (section
2.4.8) leave out. The exposed variables also get back the units of the embedded FMUs' variables, which the
toolbox drops, each unit with its SI ``BaseUnit``. ``resources/requirements.txt`` gathers the embedded FMUs'
requirement files, so that ``pythonfmu deploy -f container.fmu`` prepares a Python host for all of them.

What a container cannot carry is reported, not silently dropped: scheduled events, ``stop_when``, the
Gauss–Seidel ordering, step multiples (the toolbox steps every embedded FMU at its one internal step), step
control, and variables of a type the container's FMI version has not.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

from .build import REQUIREMENTS_ENTRY
from .errors import FmuExportError
from .model import NS_PER_S, Scenario, Value, Variable, recorded_signals
from .packaging import set_unit_definitions
from .units import SiUnit, si_unit

LINK_PREFIX = "links."  # the container's local variables that hold linked values


@dataclass(frozen=True)
class FmuExport:
    """What ``export_fmu`` wrote: the container, the outputs and inputs it exposes, and what it could not carry."""

    path: Path
    outputs: list[str]
    notes: list[str] = field(default_factory=list)
    inputs: list[str] = field(default_factory=list)
    fmi_version: int = 2


def container_fmi_version(scenario: Scenario) -> int:
    """3 when every FMU of the scenario is an FMI 3.0 FMU, else 2 (see the module docstring)."""
    return 3 if scenario.fmus and all(i.model.is_fmi3 for i in scenario.fmus.values()) else 2


def exposable(variable: Variable, fmi3: bool, container_version: int) -> bool:
    """Whether the toolbox can expose ``variable`` (of an FMI 3.0 FMU if ``fmi3``) in a container of that version."""
    from fmu_manipulation_toolbox.container.types import CONTAINER_TO_FMI, FMI_TO_CONTAINER

    kind = FMI_TO_CONTAINER[3 if fmi3 else 2].get(variable.fmi_type)
    return kind is not None and kind in CONTAINER_TO_FMI[container_version]


def _signals(scenario: Scenario) -> tuple[list[tuple[str, Variable]], list[tuple[str, Variable]]]:
    """(recorded outputs, inputs no connection feeds) as ``(fmu, variable)``, in scenario and model order."""
    outputs = [(name, v) for name, variables in recorded_signals(scenario).items() for v in variables
               if v.causality == "output"]
    fed = {(c.target.fmu, c.target.variable) for c in scenario.connections}
    inputs = [(name, v) for name, instance in scenario.fmus.items() for v in instance.model.variables.values()
              if v.causality == "input" and (name, v.name) not in fed]
    return outputs, inputs


def exposed_outputs(scenario: Scenario) -> list[str]:
    """``<fmu>.<variable>`` of every recorded output, in scenario and model-description order."""
    return [f"{name}.{v.name}" for name, v in _signals(scenario)[0]]


def limits(scenario: Scenario) -> list[str]:
    """What the container does not carry of ``scenario``."""
    sim = scenario.simulation
    notes = []
    if sim.algorithm == "gauss-seidel":
        notes.append("the scenario uses gauss-seidel; the container steps its FMUs Jacobi-like (every FMU from t_k "
                     "with the inputs of t_k): compare with `spacecosim run --set simulation.algorithm=jacobi`")
    if scenario.events:
        notes.append(f"{len(scenario.events)} scheduled event(s) are not carried: a container has no events")
    if sim.stop_when is not None:
        notes.append(f"stop_when = {sim.stop_when} is not carried: the container runs to its host's stop time "
                     f"(the output {sim.stop_when} is exposed when recorded)")
    multiples = {name: i.step_multiple for name, i in scenario.fmus.items() if i.step_multiple != 1}
    if multiples:
        notes.append("step multiples are not carried: the container steps every FMU at the base step "
                     f"{sim.step_s:g} s (" + ", ".join(f"{n}: {m}" for n, m in multiples.items()) + ")")
    if sim.step_control is not None:
        notes.append(f"step control is not carried: the container steps at the fixed step {sim.step_s:g} s "
                     "(simulation.step)")
    return notes


def _start_value(value: Value) -> str | bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, float):
        return repr(value)
    return str(value)


class _Collect(logging.Handler):
    """The toolbox's error messages (it logs them and goes on), for one ``FmuExportError``."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.errors: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.errors.append(record.getMessage())


def export_fmu(scenario: Scenario, target: str | Path) -> FmuExport:
    """Write ``scenario`` as one co-simulation FMU at ``target``; returns what was written and what not.

    Raises ``FmuExportError`` when the toolbox is missing or cannot build the container.
    """
    try:
        from fmu_manipulation_toolbox.assembly import AssemblyError, AssemblyNode
        from fmu_manipulation_toolbox.container import FMUContainerError
    except ImportError as exc:
        raise FmuExportError(f"FMU Manipulation Toolbox is not installed ({exc}): pip install "
                             "'spacecosim[container]' (or fmu-manipulation-toolbox)") from None
    target = Path(target)
    sim = scenario.simulation
    identifier = re.sub(r"\W", "_", target.stem, flags=re.ASCII) or "container"
    if identifier[0].isdigit():
        identifier = f"_{identifier}"
    version = container_fmi_version(scenario)
    notes = limits(scenario)
    outputs, inputs = ([(fmu, v) for fmu, v in chosen if _keep(scenario, fmu, v, version, notes)]
                       for chosen in _signals(scenario))
    exposed = {f"{fmu}.{v.name}": v for fmu, v in (*outputs, *inputs)}
    logger = logging.getLogger("fmu_manipulation_toolbox")
    collect, level = _Collect(), logger.level
    logger.addHandler(collect)
    logger.setLevel(logging.ERROR)  # its infos and warnings (unconnected outputs, …) are not the user's business
    try:
        with tempfile.TemporaryDirectory(prefix="spacecosim-fmu-") as tmp:
            work = Path(tmp)
            node = AssemblyNode(f"{identifier}.fmu", step_size=sim.step_s, auto_link=False, auto_input=False,
                                auto_output=False, auto_parameter=False, auto_local=False)
            for name, instance in scenario.fmus.items():  # one embedded FMU per instance, named after it
                shutil.copyfile(instance.model.path, work / f"{name}.fmu")
                node.add_fmu(f"{name}.fmu")
            for c in scenario.connections:
                node.add_link(f"{c.source.fmu}.fmu", c.source.variable, f"{c.target.fmu}.fmu", c.target.variable)
            for fmu, variable in inputs:  # the toolbox gives the container input the start value set below
                node.add_input(f"{fmu}.{variable.name}", f"{fmu}.fmu", variable.name)
            for name, instance in scenario.fmus.items():
                for parameter, value in instance.parameters.items():
                    node.add_start_value(f"{name}.fmu", parameter, _start_value(value))
            for fmu, variable in outputs:
                node.add_output(f"{fmu}.fmu", variable.name, f"{fmu}.{variable.name}")
            node.make_fmu(work, fmi_version=version)
            built = work / f"{identifier}.fmu"
            if collect.errors or not built.exists():
                raise FmuExportError("FMU Manipulation Toolbox could not build the container: "
                                     + ("; ".join(collect.errors) or "no FMU written"))
            fix_model_description(built, start_s=sim.start_ns / NS_PER_S,
                                  stop_s=None if sim.stop_ns is None else sim.stop_ns / NS_PER_S,
                                  description=sim.description or f"spacecosim scenario {sim.name}",
                                  units={name: (v.unit, v.si if v.si is not None else si_unit(v.unit))
                                         for name, v in exposed.items() if v.unit})
            write_requirements(built, [instance.model.path for instance in scenario.fmus.values()])
            target.parent.mkdir(parents=True, exist_ok=True)
            staged = target.with_name(f".{target.name}.part")
            shutil.copyfile(built, staged)
            os.replace(staged, target)
    except (AssemblyError, FMUContainerError) as exc:
        raise FmuExportError(f"FMU Manipulation Toolbox could not build the container: {exc}") from None
    except OSError as exc:
        with contextlib.suppress(OSError):
            target.with_name(f".{target.name}.part").unlink(missing_ok=True)
        raise FmuExportError(f"cannot write {target}: {exc}") from exc
    finally:
        logger.removeHandler(collect)
        logger.setLevel(level)
    return FmuExport(target, [f"{fmu}.{v.name}" for fmu, v in outputs], notes,
                     [f"{fmu}.{v.name}" for fmu, v in inputs], version)


def _keep(scenario: Scenario, fmu: str, variable: Variable, version: int, notes: list[str]) -> bool:
    """Whether the container can expose the variable; if not, a note says why."""
    fmi3 = scenario.fmus[fmu].model.is_fmi3
    if exposable(variable, fmi3, version):
        return True
    kind = "input" if variable.causality == "input" else "output"
    notes.append(f"the {kind} {fmu}.{variable.name} (FMI {3 if fmi3 else 2}.0 {variable.fmi_type}) is not exposed: "
                 f"an FMI {version}.0 container has no such type (a container of FMI 3.0 FMUs only is FMI 3.0)")
    return False


def write_requirements(container: Path, fmus: list[Path]) -> None:
    """Add ``resources/requirements.txt`` to the container: the lines of every embedded FMU's own, each
    requirement once (pip's format: what ``pythonfmu deploy -f`` installs). Nothing when none has one."""
    lines: dict[str, str] = {}  # requirement -> its line (with the comment naming its modules)
    for path in fmus:
        with zipfile.ZipFile(path) as archive:
            if REQUIREMENTS_ENTRY not in archive.namelist():
                continue
            text = archive.read(REQUIREMENTS_ENTRY).decode("utf-8", errors="replace")
        for line in text.splitlines():
            requirement = line.split("#", 1)[0].strip()
            if requirement:
                lines.setdefault(requirement, line.strip())
    if not lines:
        return
    text = ("# Python distributions the container's embedded FMUs import (their own requirements files).\n"
            "# Install them into the Python that will host it: pythonfmu deploy -f <this FMU>\n"
            + "".join(f"{lines[r]}\n" for r in sorted(lines, key=str.lower)))
    with zipfile.ZipFile(container, "a", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(REQUIREMENTS_ENTRY, text)


def fix_model_description(fmu: Path, *, start_s: float, stop_s: float | None, description: str,
                          units: Mapping[str, tuple[str, SiUnit | None]] | None = None) -> None:
    """Make the container's ``modelDescription.xml`` valid FMI 2.0 or 3.0 (in place; see the module docstring) and
    give it the scenario's default experiment, description and the exposed variables' units (``units``: name →
    (unit, its SI definition or None), which the toolbox leaves out) with their ``BaseUnit``s."""
    with zipfile.ZipFile(fmu) as archive:
        entries = [(info, archive.read(info)) for info in archive.infolist()]
    index = next(i for i, (info, _) in enumerate(entries) if info.filename == "modelDescription.xml")
    root = ElementTree.fromstring(entries[index][1])
    fmi3 = root.get("fmiVersion", "").startswith("3.")
    variables = root.findall("ModelVariables/*" if fmi3 else "ModelVariables/ScalarVariable")
    exposed = {v.get("name") for v in variables if v.get("causality") not in ("local", "independent")}
    for variable in variables:
        if variable.get("causality") == "local" and variable.get("name") in exposed:
            variable.set("name", LINK_PREFIX + variable.get("name"))
    # InitialUnknowns are the outputs with initial "approx" or "calculated" (the default of an output), the
    # calculated parameters, and the derivatives and states (a co-simulation container has none): FMI 2.0 §2.2.8
    # (by index, from 1), FMI 3.0 §2.4.8 (by value reference)
    unknown = [(i, v) for i, v in enumerate(variables, start=1)
               if (v.get("causality") == "output" and v.get("initial", "calculated") != "exact")
               or v.get("causality") == "calculatedParameter"]
    structure = root.find("ModelStructure")
    if fmi3:
        for old in structure.findall("InitialUnknown"):
            structure.remove(old)
        for _, v in unknown:
            ElementTree.SubElement(structure, "InitialUnknown", valueReference=v.get("valueReference"))
    else:
        for old in structure.findall("InitialUnknowns"):
            structure.remove(old)
        if unknown:
            unknowns = ElementTree.SubElement(structure, "InitialUnknowns")
            for i, _ in unknown:
                ElementTree.SubElement(unknowns, "Unknown", index=str(i))
    units = units or {}
    used: dict[str, SiUnit | None] = {}
    for variable in variables:
        real = variable if fmi3 and variable.tag in ("Float64", "Float32") else variable.find("Real")
        if real is not None and variable.get("name") in units:
            unit, si = units[variable.get("name")]
            real.set("unit", unit)
            used.setdefault(unit, si)
    if used:
        set_unit_definitions(root, used)
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        experiment.set("startTime", repr(start_s))
        if stop_s is not None:
            experiment.set("stopTime", repr(stop_s))
    root.set("description", description)
    ElementTree.indent(root)
    entries[index] = (entries[index][0], ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True))
    staged = fmu.with_name(f".{fmu.name}.part")
    with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, data in entries:
            archive.writestr(info, data)
    os.replace(staged, fmu)
