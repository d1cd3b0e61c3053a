"""Shared test fixtures (the plain helpers live in tests/helpers.py: ``from helpers import run_cli``).

The purpose-built linear FMU's module (``sc_test_linear``) is unique and holds no state between instances, so
tests may load it in the pytest process; tests of the built-in physics FMUs run in subprocesses instead.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest
from helpers import run_cli, run_python

from orchestrator.build import FmuSource, build_fmu


@pytest.fixture(name="run_python")
def run_python_fixture():
    """``run_python(code)`` as a fixture: run code in a fresh interpreter (for built FMUs)."""
    return run_python


@pytest.fixture(name="run_cli")
def run_cli_fixture():
    """``run_cli(*args)`` as a fixture: run ``spacecosim ARGS`` in a subprocess."""
    return run_cli


@pytest.fixture(scope="session")
def built_fmu():
    """A function ``name -> path`` of a built-in FMU, built (or found up to date) once per test session."""
    from orchestrator.build import ensure_built

    cache: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in cache:
            cache[name] = ensure_built(name)
        return cache[name]

    return get


FIXTURES = Path(__file__).resolve().parent / "fixtures"


# ----------------------------------------------------------------------------------------------- shared results


@pytest.fixture(scope="session")
def shared_result(tmp_path_factory):
    """A function ``(key, compute) -> value``: ``compute()`` (JSON data) runs once for the whole test run, in
    whichever pytest-xdist worker asks first; the others wait for it and read its value (a file in the run's
    shared temporary folder, written under a lock). Without xdist, once per session."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    folder = (tmp_path_factory.getbasetemp().parent if worker else tmp_path_factory.getbasetemp()) / "shared"
    folder.mkdir(exist_ok=True)

    def get(key: str, compute):
        path = folder / f"{hashlib.sha256(key.encode()).hexdigest()[:24]}.json"
        with open(path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if path.exists():
                return json.loads(path.read_text())
            value = compute()
            path.with_suffix(".tmp").write_text(json.dumps(value))
            path.with_suffix(".tmp").replace(path)
            return value

    return get


@pytest.fixture(scope="session")
def run_summary(shared_result, tmp_path_factory):
    """``run_summary(scenario, *overrides)``: ``spacecosim run SCENARIO --no-record -q --summary-json FILE --set
    OVERRIDE...`` (the default hosting, in a subprocess), run once for the whole test run however many tests read
    it (the full-length demo takes 10–20 s); a namespace with ``returncode``, ``stderr`` and ``summary`` (the
    parsed JSON, or None)."""
    folder = tmp_path_factory.mktemp("run-summaries")

    def run(scenario, *overrides: str) -> SimpleNamespace:
        def compute():
            summary_file = folder / f"{hashlib.sha256(key.encode()).hexdigest()[:16]}.json"
            sets = [arg for text in overrides for arg in ("--set", text)]
            done = run_cli("run", scenario, "--no-record", "-q", "--summary-json", summary_file, *sets)
            summary = json.loads(summary_file.read_text()) if done.returncode == 0 else None
            return {"returncode": done.returncode, "stderr": done.stderr, "summary": summary}

        key = json.dumps(["run", str(Path(scenario).resolve()), *overrides])
        return SimpleNamespace(**shared_result(key, compute))

    return run


@pytest.fixture
def dask_cluster():
    """The scheduler address of a real Dask ``LocalCluster`` (2 worker processes, a thread each) for one test,
    closed after it. Not one for the whole session: an idle cluster's scheduler, nannies and workers take 14 % of
    a core (2.8 s of CPU in 20 s measured), 80 s of CPU over a suite that kept two."""
    from distributed import LocalCluster

    # dashboard_address=None is the default port (8787), which two test processes' clusters would both take
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


@pytest.fixture(scope="session")
def linear_fmu(tmp_path_factory) -> Path:
    """The linear test FMU x' = a·x + b·u (tests/fixtures/fmus/sc_test_linear.py), built once per session."""
    target = tmp_path_factory.mktemp("fmus") / "lin.fmu"
    source = FmuSource("lin", FIXTURES / "fmus" / "sc_test_linear.py", (), ("handle-state", "serialize-state"))
    return build_fmu(source, target=target).path


NATIVE = FIXTURES / "native_linear"


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory) -> Path:
    """A native (C) FMI 2.0 CS FMU, the linear test model without Python (tests/fixtures/native_linear),
    compiled with gcc against fmpy's FMI 2.0 headers and zipped once per session."""
    import fmpy

    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed: cannot compile the native test FMU")
    work = tmp_path_factory.mktemp("native")
    library = work / "sc_native_linear.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    done = subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{headers}",
                           "-o", str(library), str(NATIVE / "sc_native_linear.c"), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    fmu = work / "sc_native_linear.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(NATIVE / "modelDescription.xml", "modelDescription.xml")
        archive.write(library, "binaries/linux64/sc_native_linear.so")
        archive.write(NATIVE / "sc_native_linear.c", "sources/sc_native_linear.c")
    return fmu


NATIVE3 = FIXTURES / "native_linear3"


@pytest.fixture(scope="session")
def native_fmu3(tmp_path_factory) -> Path:
    """A native (C) FMI 3.0 CS FMU, the linear test model with outputs of several FMI 3.0 types
    (tests/fixtures/native_linear3), compiled with gcc against fmpy's FMI 3.0 headers and zipped once per
    session."""
    return _compile_native(tmp_path_factory.mktemp("native3"), NATIVE3, "sc_native_linear3")


def _compile_native(work: Path, source: Path, identifier: str) -> Path:
    """Compile ``source``/<identifier>.c into an FMU with ``source``/modelDescription.xml (gcc, fmpy's headers)."""
    import fmpy

    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed: cannot compile the native test FMU")
    library = work / f"{identifier}.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    done = subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{headers}",
                           "-o", str(library), str(source / f"{identifier}.c"), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    fmu = work / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(source / "modelDescription.xml", "modelDescription.xml")
        archive.write(library, f"binaries/{_binaries_folder(source)}/{identifier}.so")
        archive.write(source / f"{identifier}.c", f"sources/{identifier}.c")
    return fmu


def _binaries_folder(source: Path) -> str:
    """FMI 2.0's platform folder (linux64) or FMI 3.0's platform tuple (x86_64-linux)."""
    import fmpy

    return fmpy.platform_tuple if 'fmiVersion="3.0"' in (source / "modelDescription.xml").read_text() else "linux64"


OSCILLATOR = """
[simulation]
name = "oscillator"
epoch = "2010-03-01T00:00:00Z"
stop = {stop}
step = {step}
algorithm = "{algorithm}"

[fmus.a]
fmu = "{fmu_a}"
step_multiple = {multiple_a}
[fmus.a.parameters]
b_per_s = 1.0
x0 = 1.0
{extra_a}

[fmus.b]
fmu = "{fmu}"
step_multiple = {multiple_b}
[fmus.b.parameters]
b_per_s = -1.0

[[connections]]
from = "b.y"
to = "a.u"

[[connections]]
from = "a.y"
to = "b.u"

[record]
every = {every}
"""


@pytest.fixture
def oscillator(tmp_path, linear_fmu):
    """Write the coupled-oscillator scenario (x1' = x2, x2' = −x1 split over two FMUs); returns its path.

    With x1(0) = 1, x2(0) = 0 the exact answer is x1 = cos t, x2 = −sin t. ``fmu_a`` puts another FMU of the
    same model in a's place (the native one); ``extra_a`` adds lines to a's parameters.
    """

    def write(stop=1.0, step=0.01, algorithm="jacobi", multiple_a=1, multiple_b=1, every=1, extra_a="",
              name="oscillator.toml", fmu_a: Path | None = None) -> Path:
        path = tmp_path / name
        path.write_text(OSCILLATOR.format(stop=stop, step=step, algorithm=algorithm, fmu=linear_fmu,
                                          fmu_a=fmu_a or linear_fmu, multiple_a=multiple_a, multiple_b=multiple_b,
                                          every=every, extra_a=extra_a))
        return path

    return write


# ----------------------------------------------------------------------------------------------- pytest-xdist


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Ready the tests for pytest-xdist (``make test``: ``-n 2 --dist loadgroup --no-loadscope-reorder``).

    - The tests of a module with a module-scoped fixture (a sweep, a study, a set of logs made once for the
      module) go to one worker together (``xdist_group``): split, each worker would make it again.
    - Longest first, so that no long test starts last while the other worker has nothing left: the work units
      (a group, or one test) holding a ``slow`` test, then the groups, then the rest, each in collection order.
    """
    units: dict[str, list] = {}
    for item in items:
        group = next((m.args[0] if m.args else m.kwargs.get("name") for m in item.iter_markers("xdist_group")), None)
        if group is None and _uses_module_fixture(item):
            group = item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(group))
        units.setdefault(f"@{group}" if group else item.nodeid, []).append(item)

    def weight(unit: list) -> int:
        return 0 if any(item.get_closest_marker("slow") for item in unit) else 1 if len(unit) > 1 else 2

    items[:] = [item for unit in sorted(units.values(), key=weight) for item in unit]


def _uses_module_fixture(item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    return info is not None and any(defs and defs[-1].scope == "module" for defs in info.name2fixturedefs.values())


_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process with os._exit once pytest has reported, when tests loaded FMUs in it.

    The linear test FMU is loaded in this process by the orchestrator tests; a pythonfmu FMU's library stays
    mapped, and its C++ statics, destroyed after the interpreter is finalized, can abort the process at exit
    ("corrupted double-linked list") after every test passed. See orchestrator.internals.
    """
    from orchestrator.internals import fmus_were_loaded, remove_generated_folders

    if fmus_were_loaded() and _EXIT_STATUS:
        remove_generated_folders()  # genpy's folders, which its atexit call would remove
        import os
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])


@pytest.fixture
def tmpfs(tmp_path):
    """``tmpfs(size_bytes, read_only=False)``: a fresh tmpfs of that size mounted at a folder of ``tmp_path``
    (unmounted after the test); the test is skipped, with the reason, where this machine cannot mount one
    (not root, no CAP_SYS_ADMIN, no tmpfs)."""
    mounted: list[Path] = []

    def mount(size_bytes: int, read_only: bool = False) -> Path:
        if shutil.which("mount") is None:
            pytest.skip("no mount command: cannot make a small file system")
        point = tmp_path / f"fs{len(mounted)}"
        point.mkdir()
        options = f"size={size_bytes}" + (",ro" if read_only else "")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)], capture_output=True,
                              text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode}): needs root")
        mounted.append(point)
        return point

    yield mount
    for point in reversed(mounted):
        subprocess.run(["umount", "-l", str(point)], capture_output=True)
