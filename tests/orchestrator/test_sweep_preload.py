"""What a sweep's fork server preloads (orchestrator/sweep/preload.py) and what a built FMU carries so that a
case process starts fast: the modules of the FMUs' declared requirements that are project dependencies (never
an FMU's own modules), numba's compiled functions from its cache (orchestrator/sweep/warmup.py), which
``spacecosim build`` fills once per environment (``packaging.warm_numba_cache``), and the FMUs' own modules
compiled for this interpreter (orchestrator/packaging.py, ``write_bytecode``).

The numba test runs in fresh interpreters (the pytest process never imports the physics' libraries).
"""

from __future__ import annotations

import importlib.util
import marshal
import sys
import zipfile

import pytest
from helpers import REPO_ROOT, run_python

from orchestrator import packaging
from orchestrator.build import REQUIREMENTS_ENTRY, FmuSource, build_fmu
from orchestrator.packaging import numba_cache_is_missing, warm_numba_cache, write_requirements
from orchestrator.scenario import load_scenario
from orchestrator.sweep.preload import BASE, WARM_UP, preload

LINEAR = REPO_ROOT / "tests" / "fixtures" / "fmus" / "sc_test_linear.py"


def test_the_preload_adds_the_fmus_requirements_that_are_project_dependencies(built_fmu):
    for name in ("helio", "radiation"):
        built_fmu(name)
    modules = preload(load_scenario(REPO_ROOT / "scenarios" / "eve2010.toml"))
    assert modules[:len(BASE)] == list(BASE) and modules[-1] == WARM_UP
    # helio declares lamberthub, pyerfa, numpy, scipy (tests/other_tools/test_deploy.py): the ones not yet preloaded,
    # scipy with its root finders (packaging.HEAVY_SUBMODULES)
    assert set(modules[len(BASE):-1]) == {"lamberthub", "erfa", "scipy", "scipy.optimize"}
    assert modules.index("scipy.optimize") == modules.index("scipy") + 1
    assert not any(m.startswith("spacecosim") or m.endswith("_fmu") for m in modules)  # never an FMU's own code


def test_a_foreign_requirement_is_not_preloaded(tmp_path, linear_fmu):
    fmu = tmp_path / "foreign.fmu"
    with zipfile.ZipFile(linear_fmu) as source, zipfile.ZipFile(fmu, "w") as target:
        for info in source.infolist():
            if info.filename != REQUIREMENTS_ENTRY:
                target.writestr(info, source.read(info))
    write_requirements(fmu, ["requests>=2", "numpy>=1.26"])  # not a project dependency; one preloaded anyway
    path = tmp_path / "foreign.toml"
    path.write_text(f'[simulation]\nname = "f"\nstop = 1.0\nstep = 0.5\n[fmus.a]\nfmu = "{fmu}"\n')
    assert preload(load_scenario(path)) == [*BASE, WARM_UP]
    assert preload(None) == [*BASE, WARM_UP]


@pytest.mark.slow  # two fresh interpreters importing lamberthub and numba: 3–4 s
def test_the_fork_servers_warm_up_loads_numbas_cached_functions_without_compiling():
    """A first interpreter calls lamberthub's Izzo solver with caching on (numba compiles it the first time on a
    machine and writes its cache); a second one, after ``initialize_numba``, has it compiled before any call."""
    call = ("import numpy as np, lamberthub\nf = lamberthub.izzo2015\nf.enable_caching()\n"
            "f(1.32712440018e11, np.array([1.5e8, 0.0, 0.0]), np.array([0.0, 1.1e8, 1e6]), 1.0e7, 0, True, True, "
            "35, 1e-12, 1e-12)\n")
    done = run_python(call, timeout_s=300)
    assert done.returncode == 0, done.stderr
    done = run_python("""
        import lamberthub
        from orchestrator import internals
        print(len(lamberthub.izzo2015.overloads), internals.initialize_numba(), len(lamberthub.izzo2015.overloads))
    """, timeout_s=300)
    assert done.returncode == 0, done.stderr
    before, loaded, after = map(int, done.stdout.split()[-3:])
    assert before == 0 and loaded >= 1 and after >= 1
    nothing = run_python("from orchestrator import internals\nprint(internals.initialize_numba())")
    assert nothing.stdout.split()[-1] == "0"  # numba not imported: nothing to do, and it is not imported


def test_a_built_fmu_carries_its_modules_compiled_for_this_interpreter(tmp_path):
    """PEP 552 checked-hash bytecode beside every bundled module (pythonfmu's own copy aside): the source's hash,
    the same code object as compiling the source."""
    fmu = build_fmu(FmuSource("lin", LINEAR, ()), target=tmp_path / "lin.fmu").path
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        source = archive.read("resources/sc_test_linear.py")
        pyc = archive.read(f"resources/__pycache__/sc_test_linear.{sys.implementation.cache_tag}.pyc")
    assert pyc[:4] == importlib.util.MAGIC_NUMBER and int.from_bytes(pyc[4:8], "little") == 0b11
    assert pyc[8:16] == importlib.util.source_hash(source)
    assert marshal.loads(pyc[16:]).co_code == compile(source, "sc_test_linear.py", "exec").co_code
    assert not any(n.startswith("resources/pythonfmu/") and n.endswith(".pyc") for n in names)


def test_numbas_cache_counts_as_missing_until_an_index_is_beside_the_package_or_in_numba_cache_dir(tmp_path,
                                                                                                   monkeypatch):
    package = tmp_path / "site" / "sc_fake_compiled"
    (package / "inner").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert numba_cache_is_missing("sc_fake_compiled")
    elsewhere = tmp_path / "numba-cache"
    (elsewhere / "x").mkdir(parents=True)
    (elsewhere / "x" / "f-1.py311.nbi").write_bytes(b"")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(elsewhere))
    assert not numba_cache_is_missing("sc_fake_compiled")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    (package / "inner" / "__pycache__").mkdir()
    (package / "inner" / "__pycache__" / "g-3.py311.nbi").write_bytes(b"")
    assert not numba_cache_is_missing("sc_fake_compiled")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty"))  # numba then looks there only
    assert numba_cache_is_missing("sc_fake_compiled")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert not numba_cache_is_missing("sc_no_such_package")  # nothing installed: nothing to warm


def test_the_build_warms_numbas_cache_only_for_an_fmu_that_needs_it(built_fmu, linear_fmu, monkeypatch):
    """An FMU that requires no package numba compiles is never run; the helio FMU (lamberthub) is run once, in a
    fresh interpreter, when the cache is missing (made to look missing here: this environment's is filled, so
    the run loads it instead of compiling for seconds), and not when it is there."""
    helio = built_fmu("helio")
    assert warm_numba_cache(linear_fmu) == [] and warm_numba_cache(built_fmu("radiation")) == []
    assert warm_numba_cache(helio) == []  # filled by the suite's earlier helio runs, or by `spacecosim build`
    monkeypatch.setattr(packaging, "numba_cache_is_missing", lambda module: module == "lamberthub")
    assert warm_numba_cache(helio) == ["lamberthub"]
    broken = helio.parent / "not-an-fmu.fmu"
    assert warm_numba_cache(broken) == []  # unreadable: no requirements, nothing to warm
