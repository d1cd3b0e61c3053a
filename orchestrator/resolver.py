"""Model resolution: from an FMU reference as a scenario writes it (a built-in name or a path) to an .fmu file.

Validation (``scenario.load_scenario``) never builds anything itself: it asks a *resolver*, a callable
``(reference, folder) -> Path`` (``folder``: the scenario file's folder, against which a relative path is
read) that raises ``SpacecosimError`` with a message a user can act on when the reference names nothing.
Building happens once per command:

* ``BuildingResolver`` — what each command creates: a built-in FMU ("tps"; its FMI 3.0 build: "tps@fmi3") is
  built (only if its sources changed: ``build.ensure_built`` hashes them) the first time it is named, a path is
  checked the first time; every later call answers from its cache, so a command that loads many scenarios (a
  sweep's base and its cases, a study's missions) builds and hashes each FMU once.
* ``MappedResolver`` — only maps the references another resolver already resolved (``BuildingResolver.
  mapped()``): a sweep plan resolves its base scenario's FMUs once and validates every case with it, so no
  case builds, hashes or touches the FMU sources (one dictionary look-up per FMU).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

from .build import builtin_reference, builtin_sources, ensure_built
from .errors import UnresolvedFmu
from .model import Scenario


class Resolver(Protocol):
    """``(reference, folder) -> .fmu path``; raises ``SpacecosimError`` when the reference names no FMU."""

    def __call__(self, reference: str, folder: Path) -> Path: ...


def _key(reference: str, folder: Path) -> tuple[str, Path]:
    return reference, Path(folder).resolve()


class BuildingResolver:
    """Resolves built-in names (building them if missing or stale) and paths, each once; then from its cache.

    ``fmi``: the FMI version of the built-in FMUs named without a version (``spacecosim run --fmi 3``).

    ``calls`` counts the calls, ``builds`` the built-in FMUs it checked or built (one hash of their sources
    each), for tests and benchmarks.
    """

    def __init__(self, fmi: int = 2) -> None:
        self.fmi = fmi  # the FMI version of the builds a plain built-in name ("tps") resolves to
        self._paths: dict[tuple[str, Path], Path] = {}
        self._builtins: list[str] | None = None
        self.calls = 0
        self.builds = 0

    def __call__(self, reference: str, folder: Path) -> Path:
        self.calls += 1
        key = _key(reference, folder)
        found = self._paths.get(key)
        if found is None:
            found = self._paths[key] = self._resolve(reference, key[1])
        return found

    def _resolve(self, reference: str, folder: Path) -> Path:
        if self._builtins is None:
            self._builtins = list(builtin_sources())
        builtin = builtin_reference(reference, self.fmi)  # "tps", "tps@fmi3" or "tps@fmi2"
        if builtin is not None:
            self.builds += 1
            return ensure_built(*builtin)  # BuildError (a SpacecosimError) when the build fails
        unknown = f"unknown FMU {reference!r}: neither a built-in FMU ({', '.join(self._builtins)}) nor"
        try:
            path = (folder / reference).resolve()
            if path.is_file():
                return path
            folder_named = path.is_dir()
        except (OSError, ValueError) as exc:  # a NUL byte, a name too long for the file system
            raise UnresolvedFmu(f"{unknown} a usable file name ({_os_reason(exc)})") from None
        raise UnresolvedFmu(f"{unknown} an existing file" + (" (it names a folder)" if folder_named else ""))

    def mapped(self) -> MappedResolver:
        """A resolver that knows exactly what this one resolved so far, and builds nothing."""
        return MappedResolver(dict(self._paths))


def _os_reason(exc: Exception) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


class MappedResolver:
    """Maps references already resolved (``{(reference, folder): path}``) and refuses every other one."""

    def __init__(self, paths: Mapping[tuple[str, Path], Path]):
        self._paths = {_key(reference, folder): path for (reference, folder), path in paths.items()}
        self.calls = 0

    @classmethod
    def of_scenario(cls, scenario: Scenario, scenario_path: Path) -> MappedResolver:
        """The FMUs ``scenario`` (loaded from ``scenario_path``) resolved: for loading it again with other
        overrides (a sweep's cases), which cannot change which FMUs it names. A relative path is relative to
        the file that names it (``Scenario.place``)."""
        def folder(name: str) -> Path:
            file, _ = scenario.place(f"fmus.{name}.fmu")
            return Path(file).parent if file != str(scenario.file) else Path(scenario_path).parent

        return cls({(instance.reference, folder(name)): instance.model.path
                    for name, instance in scenario.fmus.items()})

    def __call__(self, reference: str, folder: Path) -> Path:
        self.calls += 1
        found = self._paths.get(_key(reference, folder))
        if found is None:
            known = ", ".join(sorted({r for r, _ in self._paths})) or "none"
            raise UnresolvedFmu(f"FMU {reference!r} is not one of the FMUs resolved for this command ({known})")
        return found
