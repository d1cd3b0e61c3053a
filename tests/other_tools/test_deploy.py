"""Deployable FMUs: each built-in FMU carries ``resources/requirements.txt`` (the distributions its code imports,
with pyproject.toml's version ranges), and ``pythonfmu deploy`` installs them into a fresh virtual environment,
where ``fmpy simulate`` then gives exactly what it gives in the project's environment.

The hosts tried are one Python 3 interpreter of each minor version on the machine (3.10 to 3.13 where
present; for the suite's own minor version another build than its own where there is one); the versions
absent are skipped with the places looked in. docs/other-tools.md records what was tried.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from helpers import REPO_ROOT, make_venv
from test_fmpy import STANDALONE

from orchestrator.build import REQUIREMENTS_ENTRY, builtin_sources, project_dependencies
from orchestrator.packaging import requirements

VERSIONS = ("3.10", "3.11", "3.12", "3.13")
# A user's environment: none of this venv's Python variables, Python's default of writing bytecode caches on
# import; pip installs without compiling every module of numpy, scipy and numba up front (PIP_NO_COMPILE=0 is
# pip's spelling of compile = false; a third of its CPU time, and modules are compiled on import instead).
CLEAN_ENV = {k: v for k, v in os.environ.items()
             if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONDONTWRITEBYTECODE")}
CLEAN_ENV["PIP_NO_COMPILE"] = "0"
REQUIRES_PYTHON = (3, 11)  # pyproject.toml's requires-python (the FMUs' code uses datetime.UTC, new in 3.11)


def python_hosts(version: str) -> list[str]:
    """Every distinct interpreter of ``version`` on the machine: /usr/bin, /usr/local/bin, pyenv's versions, uv's."""
    candidates = [f"/usr/bin/python{version}", f"/usr/local/bin/python{version}"]
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    candidates += sorted(str(p) for p in pyenv.glob(f"{version}.*/bin/python{version}"))
    if shutil.which("uv"):
        found = subprocess.run(["uv", "python", "find", "--no-python-downloads", version], capture_output=True,
                               text=True)
        candidates += [found.stdout.strip()] if found.returncode == 0 and found.stdout.strip() else []
    hosts, seen = [], set()
    for candidate in candidates:
        real = Path(candidate).resolve()
        if real.is_file() and real not in seen:
            seen.add(real)
            hosts.append(candidate)
    return hosts


def one_host(version: str) -> list[str]:
    """One interpreter of ``version``: another build than the one running the suite where there is one (the
    suite's own build hosts the FMUs in every other test; a fresh venv of it shows nothing another build of the
    same minor version does not), else the suite's own."""
    found = python_hosts(version)
    own = Path(sys._base_executable).resolve()  # the interpreter the project's venv was made from
    others = [h for h in found if Path(h).resolve() != own]
    return (others or found)[:1]


HOSTS = [pytest.param(v, h, id=h) for v in VERSIONS for h in one_host(v)]
HOSTS += [pytest.param(v, None, id=f"python{v}-absent") for v in VERSIONS if not python_hosts(v)]


def test_every_builtin_fmu_lists_the_distributions_it_imports_with_the_project_pins(built_fmu):
    pins = {r.split(">")[0].split("<")[0].split("=")[0].strip(): r for r in project_dependencies()}
    expected = {  # what each FMU's physics imports (fmus/*/spacecosim_*): numpy always, scipy, erfa, lamberthub
        "tether": ["numpy", "pyerfa", "scipy"], "radiation": ["numpy"], "tps": ["numpy", "scipy"],
        "helio": ["lamberthub", "numpy", "pyerfa", "scipy"],
    }
    modules = {"pyerfa": "erfa"}  # the module each distribution provides, where the names differ
    for name, distributions in expected.items():
        with zipfile.ZipFile(built_fmu(name)) as archive:
            lines = [line for line in archive.read(REQUIREMENTS_ENTRY).decode().splitlines()
                     if line and not line.startswith("#")]
        # each line: the pin, then pip's inline comment naming the module it provides (what the FMU names when
        # a host lacks it: spacecosim_fmukit.host)
        assert lines == [f"{pins[d]}  # import {modules.get(d, d)}" for d in distributions], name
        assert lines == requirements(builtin_sources()[name])


def simulate(fmpy: Path, fmu: Path, name: str, out: Path, *options: str) -> subprocess.CompletedProcess:
    stop, interval, starts, _, _ = STANDALONE[name]
    command = [str(fmpy), "simulate", str(fmu), "--stop-time", str(stop), "--output-interval", str(interval),
               "--output-file", str(out), *options]
    if starts:
        command += ["--start-values", *(str(x) for item in starts.items() for x in item)]
    return subprocess.run(command, capture_output=True, text=True, timeout=300, env=CLEAN_ENV, cwd=out.parent)


def ran(done: subprocess.CompletedProcess, output: Path) -> bool:
    """``fmpy simulate`` ran: exit 0, or — after it wrote its whole result file — the abort at interpreter exit
    that a pythonfmu FMU's C++ statics can cause in a host that does not end with os._exit ("corrupted
    double-linked list", SIGABRT; docs/orchestrator.md, "What pythonfmu FMUs do to their host"). The numbers
    are compared by the caller either way."""
    if done.returncode == 0:
        return True
    return (done.returncode == -6 and "corrupted double-linked list" in done.stderr and output.exists()
            and output.stat().st_size > 0)


@pytest.fixture(scope="session")
def results_here(tmp_path_factory, built_fmu, shared_result) -> dict[str, str]:
    """Each standalone FMU's ``fmpy simulate`` result in this project's venv (the same for every host), computed
    once for the whole test run (``shared_result``: the hosts' tests run on several pytest-xdist workers)."""
    def compute() -> dict[str, str]:
        folder = tmp_path_factory.mktemp("here")
        results = {}
        for name in sorted(STANDALONE):
            here = folder / f"{name}-here.csv"
            done = simulate(REPO_ROOT / ".venv" / "bin" / "fmpy", built_fmu(name), name, here)
            assert ran(done, here), done.stderr[-3000:]
            results[name] = here.read_text()
        return results

    return shared_result("test_deploy.results_here", compute)


@pytest.mark.slow
@pytest.mark.parametrize(("version", "python"), HOSTS)
def test_fmus_deploy_into_a_fresh_environment_and_run_there_as_here(version, python, tmp_path, built_fmu,
                                                                    results_here):
    if python is None:
        pytest.skip(f"no Python {version} here (looked in /usr/bin, /usr/local/bin, pyenv's versions and uv's)")
    if tuple(map(int, version.split("."))) < REQUIRES_PYTHON:
        pytest.skip(f"Python {version} is below spacecosim's requires-python >= 3.11 (docs/other-tools.md: what "
                    "happens there)")
    venv = tmp_path / "venv"
    host = venv / "bin" / "python"
    # the host tools only: pythonfmu (for `pythonfmu deploy`) and fmpy (the host), at the project's versions
    tools = [f"pythonfmu=={metadata.version('pythonfmu')}", f"fmpy=={metadata.version('fmpy')}"]
    made = make_venv(python, venv, tools, env=CLEAN_ENV)
    if not host.exists():
        pytest.skip(f"{python} cannot make a virtual environment: {(made.stdout + made.stderr).strip()[-300:]}")
    assert made.returncode == 0, made.stderr[-3000:]
    # fmpy brings numpy; helio also needs pyerfa and lamberthub: before deploying, it cannot start
    before = simulate(venv / "bin" / "fmpy", built_fmu("helio"), "helio", tmp_path / "before.csv", "--debug-logging")
    said = before.stdout + before.stderr  # the FMU names what is missing and how to install it (spacecosim_fmukit.host)
    assert before.returncode != 0 and "(module 'erfa')" in said and "pythonfmu deploy" in said, said[-3000:]
    for name in sorted(STANDALONE):
        done = subprocess.run([str(host), "-m", "pythonfmu", "deploy", "-f", str(built_fmu(name))],
                              capture_output=True, text=True, env=CLEAN_ENV, timeout=900)
        assert done.returncode == 0, f"{name}: {done.stderr[-3000:]}"
    for name in sorted(STANDALONE):
        there = tmp_path / f"{name}-there.csv"
        done = simulate(venv / "bin" / "fmpy", built_fmu(name), name, there)
        assert ran(done, there), f"{name} in the deployed environment: {done.stderr[-3000:]}"
        assert there.read_text() == results_here[name], f"{name}: the deployed FMU gives other numbers"
    print(python, subprocess.run([str(host), "--version"], capture_output=True, text=True).stdout.strip())
