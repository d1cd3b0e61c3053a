"""The FMU façades' import contract (docs/architecture.md): a façade script imports pythonfmu or pythonfmu3, the
FMU kit (``spacecosim_fmukit``), the physics packages its FMU bundles (fmus/fmus.toml) and the standard library,
nothing else. import-linter cannot check them (pyproject.toml): pythonfmu bundles them by path, they are no
importable modules; this reads their imports as written."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

import pytest
from helpers import REPO_ROOT

FMUS = REPO_ROOT / "fmus"
TABLE = tomllib.loads((FMUS / "fmus.toml").read_text(encoding="utf-8"))
FMI_LIBRARIES = {"pythonfmu", "pythonfmu3", "spacecosim_fmukit"}


def imported(script: Path) -> set[str]:
    """The top-level names of every module a script imports (at module level or inside a function)."""
    names = set()
    for node in ast.walk(ast.parse(script.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names - {"__future__"}


@pytest.mark.parametrize("fmu", sorted(TABLE))
def test_a_facade_imports_only_fmi_code_the_kit_and_its_own_physics(fmu):
    spec = TABLE[fmu]
    bundled = {Path(package).name for package in spec["packages"]}
    allowed = FMI_LIBRARIES | (bundled - {"spacecosim_fmukit"}) | set(sys.stdlib_module_names)
    for key in ("script", "fmi3"):
        script = FMUS / spec[key]
        assert imported(script) <= allowed, f"{spec[key]} imports {sorted(imported(script) - allowed)}"


def test_the_check_sees_a_stray_import(tmp_path):
    script = tmp_path / "x_fmu.py"
    script.write_text("import pythonfmu\n\ndef f():\n    from orchestrator.model import Value\n    import fmpy.fmi2\n")
    assert imported(script) == {"pythonfmu", "orchestrator", "fmpy"}
