"""A host whose Python lacks a package an FMU needs: one error naming the package and ``pythonfmu deploy``.

A façade imports its physics inside ``host_packages``::

    with spacecosim_fmukit.host_packages(__file__):
        from spacecosim_helio import FlybyTrajectory

A ``ModuleNotFoundError`` there becomes a :class:`MissingPackageError` (a ``ModuleNotFoundError`` too) whose
one-line message names the missing module, the distribution that provides it (from the FMU's
``resources/requirements.txt``, whose lines say ``pyerfa>=2.0,<3  # import erfa``: orchestrator/build.py), the
Python that lacks it and the command that installs the FMU's requirements into that Python. pythonfmu writes
the message into the FMU's log and fails the instantiation with an FMI error (docs/other-tools.md, "A host
without a requirement").
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["MissingPackageError", "host_packages", "missing_package_message", "read_requirements"]

REQUIREMENTS_FILE = "requirements.txt"  # beside the façade script, in the FMU's resources/ (pythonfmu's convention)


class MissingPackageError(ModuleNotFoundError):
    """A module the FMU imports is not installed in the Python that hosts it (the message says what to do)."""


def read_requirements(resources: Path) -> dict[str, tuple[str, ...]]:
    """The FMU's requirements as ``{requirement: modules it provides}`` (empty without a requirements file)."""
    try:
        text = (resources / REQUIREMENTS_FILE).read_text(encoding="utf-8")
    except OSError:
        return {}
    found = {}
    for line in text.splitlines():
        requirement, _, comment = line.partition("#")
        if requirement.strip():
            comment = comment.strip()
            modules = comment.removeprefix("import ").split(",") if comment.startswith("import ") else ()
            found[requirement.strip()] = tuple(m.strip() for m in modules if m.strip())
    return found


def _host_python() -> str:
    """The command that runs the host's Python: its executable when that is a Python, else ``python3``."""
    executable = Path(sys.executable or "python3")
    return str(executable) if executable.name.startswith("python") else "python3"


def missing_package_message(module: str, resources: Path) -> str:
    """What a user reads when ``module`` cannot be imported by the FMU whose resources are ``resources``."""
    top = module.split(".")[0]
    required = read_requirements(resources)
    providers = [r for r, modules in required.items() if top in modules]
    python = _host_python()
    version = ".".join(map(str, sys.version_info[:3]))
    if providers:
        what = f"the package {' or '.join(providers)} (module {top!r}), which this FMU needs"
    elif required:
        what = f"the module {top!r}; this FMU needs {', '.join(required)}"
    else:
        what = f"the module {top!r}, which this FMU needs"
    return (f"the Python hosting this FMU ({python}, {version}) lacks {what}. Install the FMU's requirements "
            f"(resources/{REQUIREMENTS_FILE}) into that Python: {python} -m pythonfmu deploy -f <the .fmu file> "
            f"(after {python} -m pip install pythonfmu if it has no pythonfmu either)")


@contextmanager
def host_packages(facade_file: str) -> Iterator[None]:
    """Turn a ``ModuleNotFoundError`` raised in the block into a :class:`MissingPackageError` that says which
    package to install and how; ``facade_file`` is the façade's ``__file__`` (in the FMU's resources/)."""
    try:
        yield
    except ModuleNotFoundError as exc:
        if isinstance(exc, MissingPackageError) or not exc.name:
            raise
        raise MissingPackageError(missing_package_message(exc.name, Path(facade_file).parent),
                                  name=exc.name) from exc
