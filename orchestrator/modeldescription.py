"""An FMU's model description, read for the master: what ``FmuModel`` and each ``Variable`` hold.

fmpy's reader (``fmpy.read_model_description``) parses the XML; this module keeps what the orchestrator needs
of it, the same for FMI 2.0 and 3.0 (``Variable.type`` is the master's kind of value, ``Variable.fmi_type`` the
FMI type of its calls), with each variable's unit in SI (orchestrator/units.py). What was read of a built FMU is
kept beside it, so that validating a scenario of built-in FMUs needs neither fmpy nor numpy.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path
from typing import Any

from .archives import verify as verify_archive
from .build import build_dir
from .model import FmuModel, Value, Variable
from .units import base_unit_si, si_unit

# FMI 3.0 type -> the master's kind (Variable.type)
FMI3_KINDS = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer",
              "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
              "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration"}
_UNIT = re.compile(r"\[([^\[\]]+)\]\s*$")  # "Tension in the tether [N]": the unit that ends a description
MODEL_CACHE_SUFFIX = ".model.json"  # beside a built FMU: what read_fmu_model read from it (format below)
MODEL_CACHE_FORMAT = 1


def read_fmu_model(path: Path) -> FmuModel:
    """Read what the orchestrator needs from an FMI 2.0 or 3.0 co-simulation FMU's model description.

    FMI 3.0 variables the master cannot exchange (arrays, Binary, Clock) are left out of ``variables`` and
    named in ``unsupported``, so that a scenario using one is told why.

    An FMU in the build folder (``build.build_dir``: the built-in FMUs) is read once: what was read is kept
    beside it (``<name>.fmu.model.json``, for the file's size and modification time), so that validating a
    scenario of built-in FMUs needs neither fmpy nor numpy (``spacecosim validate`` in a tenth of a second).
    Any other FMU is read once per process for its size and modification time: a sweep validates every case,
    the fuzzing thousands of scenarios, against the same few FMUs (4 ms a parse of a small one).
    """
    path = Path(path)
    cache = _model_cache_file(path)
    if cache is not None:
        model = _cached_model(path, cache)
        if model is not None:
            return model
        model = _read_model_description(path)
        _write_model_cache(model, cache)
        return model
    try:
        key = (str(path), *_stamp(path))
    except (OSError, ValueError):  # no such file (or no usable name): the reading below says what is wrong
        key = None
    model = _READ.get(key) if key is not None else None
    if model is None:
        model = _read_model_description(path)
        if key is not None:
            if len(_READ) >= _READ_MOST:
                _READ.pop(next(iter(_READ)))
            _READ[key] = model
    return model


_READ: dict[tuple, FmuModel] = {}  # (path, size, modification time) -> what was read from it in this process
_READ_MOST = 256


def _model_cache_file(path: Path) -> Path | None:
    """Where the model of an FMU in the build folder is kept; None for any other FMU."""
    try:
        folder = build_dir().resolve()
        resolved = path.resolve()
    except (OSError, ValueError):
        return None
    return resolved.with_name(resolved.name + MODEL_CACHE_SUFFIX) if resolved.is_relative_to(folder) else None


def _stamp(path: Path) -> list[int]:
    status = path.stat()
    return [status.st_size, status.st_mtime_ns]


_START_TYPES = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool, "String": str}


def _cached_model(path: Path, cache: Path) -> FmuModel | None:
    """The model kept in ``cache`` if it was read from this very file (same size and time) and is whole (every
    value of its type), else None."""
    import json

    try:
        data = json.loads(cache.read_text(encoding="utf-8"))
        if data["format"] != MODEL_CACHE_FORMAT or data["stamp"] != _stamp(path):
            return None
        variables = {}
        for entry in data["variables"]:
            name, vr, kind, causality, variability, unit, description, start, si, fmi_type = entry
            if not (all(isinstance(x, str) for x in (name, causality, variability, unit, description, fmi_type))
                    and type(vr) is int and kind in _START_TYPES
                    and (start is None or type(start) is _START_TYPES[kind])
                    and (si is None or (len(si) == 3 and all(type(x) in (int, float) for x in si[:2])
                                        and all(isinstance(k, str) and type(e) is int for k, e in si[2].items())))):
                return None
            si = None if si is None else (si[0], si[1], dict(si[2]))
            variables[name] = Variable(name, vr, kind, causality, variability, unit, description, start, si, fmi_type)
        texts = [data[k] for k in ("model_name", "model_identifier", "guid", "generation_tool", "version",
                                   "fmi_version")]
        flags = [data["can_get_and_set_state"], data["can_serialize_state"]]
        unsupported = data["unsupported"]
        if not (all(isinstance(x, str) for x in texts) and all(type(x) is bool for x in flags)
                and all(isinstance(k, str) and isinstance(v, str) for k, v in unsupported.items())):
            return None
        return FmuModel(path, *texts[:5], variables, *flags, texts[5], dict(unsupported))
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError, RecursionError):
        return None  # none yet, or damaged: read the FMU again


def _write_model_cache(model: FmuModel, cache: Path) -> None:
    """Keep ``model`` beside its FMU (written whole or not at all; a folder that cannot be written keeps none)."""
    import json
    import threading

    data = {"format": MODEL_CACHE_FORMAT, "stamp": _stamp(model.path), "model_name": model.model_name,
            "model_identifier": model.model_identifier, "guid": model.guid, "generation_tool": model.generation_tool,
            "version": model.version, "can_get_and_set_state": model.can_get_and_set_state,
            "can_serialize_state": model.can_serialize_state, "fmi_version": model.fmi_version,
            "unsupported": dict(model.unsupported),
            "variables": [[v.name, v.value_reference, v.type, v.causality, v.variability, v.unit, v.description,
                           v.start, None if v.si is None else [v.si[0], v.si[1], v.si[2]], v.fmi_type]
                          for v in model.variables.values()]}
    temporary = cache.with_name(f"{cache.name}.{os.getpid()}-{threading.get_ident()}.tmp")
    try:
        temporary.write_text(json.dumps(data), encoding="utf-8")
        os.replace(temporary, cache)
    except OSError:
        with contextlib.suppress(OSError):
            temporary.unlink()


def _read_model_description(path: Path) -> FmuModel:
    """``read_fmu_model`` from the FMU itself (fmpy's model description reader)."""
    from fmpy import read_model_description  # fmpy imports numpy: only when an FMU must be read

    verify_archive(path)  # every member's name, method, size and CRC (orchestrator/archives.py)
    description = read_model_description(str(path), validate=False)
    if description.coSimulation is None:
        raise ValueError("not a co-simulation FMU")
    version = description.fmiVersion or ""
    if version != "2.0" and not version.startswith("3."):
        raise ValueError(f"FMI version {version}; spacecosim runs FMI 2.0 and 3.0 co-simulation FMUs")
    variables: dict[str, Variable] = {}
    unsupported: dict[str, str] = {}
    declared = {u.name: base_unit_si(u.baseUnit) for u in description.unitDefinitions if u.baseUnit is not None}
    for v in description.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        if not unit:
            found = _UNIT.search(v.description or "")
            unit = found.group(1).strip() if found else ""
        if version == "2.0":
            kind, fmi_type = v.type, ""
        elif v.dimensions or v.type not in FMI3_KINDS:
            unsupported[v.name] = (f"an array variable ({v.type} with dimensions)" if v.dimensions
                                   else f"of FMI 3.0 type {v.type}") + ", which spacecosim does not exchange"
            continue
        else:
            kind, fmi_type = FMI3_KINDS[v.type], "Int64" if v.type == "Enumeration" else v.type
        si = (declared.get(unit) or si_unit(unit)) if unit else None  # the FMU's BaseUnit first, then the name
        variables[v.name] = Variable(v.name, v.valueReference, kind, v.causality, v.variability, unit,
                                     v.description or "", _typed_start(kind, v.start), si, fmi_type=fmi_type)
    cs = description.coSimulation
    return FmuModel(path, description.modelName, cs.modelIdentifier, description.guid,
                    description.generationTool or "", description.version or "", variables,
                    bool(cs.canGetAndSetFMUstate), bool(cs.canSerializeFMUstate), version, unsupported)


def _typed_start(kind: str, start: Any) -> Value | None:
    if start is None:
        return None
    if kind == "Real":
        return float(start)
    if kind in ("Integer", "Enumeration"):
        return int(start)
    if kind == "Boolean":
        return start in (True, "true", "1", 1)
    return str(start)
