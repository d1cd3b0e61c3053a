"""Where a command's scenario comes from: a scenario file, or an SSP package imported first (``load_source``,
what ``spacecosim run``/``validate`` and ``orchestrator.api.run`` load through). A module of its own, light to
import, so that ``spacecosim validate`` imports neither the Python API nor the run's modules."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from .errors import InputKindError
from .model import Scenario, Value


def load_source(path: str | Path, overrides: Mapping[str, Value] | None = None, *, fmi: int = 2,
                note: Callable[[str], None] | None = None) -> Scenario:
    """The scenario at ``path`` with its ``overrides``, its built-in FMUs built if stale (FMI ``fmi``); an SSP
    package (``.ssp``, its unzipped folder, or a bare ``.ssd``: ``ssp_import.package_kind``) is imported first,
    each of its notes passed to ``note``; a folder without a system structure, or an FMU, is refused in one line
    (``InputKindError``). ``spacecosim run`` and ``validate`` load through this."""
    from .resolver import BuildingResolver
    from .scenario import load_scenario

    path = Path(path)
    if path.suffix.lower() != ".toml" or path.is_dir():  # a scenario file, the common case, imports no SSP code
        imported = _refuse_or_import(path, overrides, fmi, note)
        if imported is not None:
            return imported
    return load_scenario(path, overrides, resolve=BuildingResolver(fmi))


def _refuse_or_import(path: Path, overrides: Mapping[str, Value] | None, fmi: int,
                      note: Callable[[str], None] | None) -> Scenario | None:
    """An SSP package imported, a folder without a system structure or an FMU refused; None for anything
    else (read as a scenario file)."""
    from .resolver import BuildingResolver
    from .ssp_import import SSD_NAME, load_ssp, package_kind

    if package_kind(path) is not None:
        scenario, notes = load_ssp(path, overrides, resolve=BuildingResolver(fmi))
        for text in notes:
            if note is not None:
                note(text)
        return scenario
    if path.is_dir():
        raise InputKindError(f"{path} is a folder without {SSD_NAME}: expected a scenario file (.toml), an "
                             f"SSP package (.ssp), a folder holding {SSD_NAME}, or a system structure (.ssd)")
    if path.suffix.lower() == ".fmu" and path.is_file():
        raise InputKindError(f"{path} is an FMU, not a scenario: name it in a scenario file (.toml), "
                             f"[fmus.NAME] fmu = \"{path}\" (docs/orchestrator.md, \"Scenario files\")")
    return None
