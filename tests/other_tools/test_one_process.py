"""The built-in FMUs in hosts that load several FMUs, and one FMU several times, into one interpreter.

A pythonfmu FMU runs its Python in the host's interpreter and imports its modules by name, so an FMU
instantiated again, its FMI 3.0 twin or another FMU bundling the same package runs the modules the first
instance imported, from that instance's folder (which fmpy's ``simulate_fmu`` deletes after each run). The FMUs
find their data through each instance's own resource folder (``spacecosim_fmukit.bundled_file``) and keep no
state in modules, so (docs/other-tools.md, "fmpy in one process (a notebook)"):

- in one fmpy process (tests/other_tools/one_process.py, one subprocess), each FMU simulates twice, all four in a
  row, and its FMI 3.0 build after its FMI 2.0 twin, with identical numbers (a run of the same code compared
  with itself: the first run, in a fresh process, is the reference); two instances of one FMU with different
  parameters stepped side by side give what each gives alone;
- in libcosim (libcosimpy: one embedded interpreter), two instances of each of two FMUs in one system: test_libcosim.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import run_python

HERE = Path(__file__).parent
ORDER = ("tether", "radiation", "tps", "helio")


@pytest.fixture(scope="module")
def one_process(built_fmu, tmp_path_factory) -> dict:
    """What tests/other_tools/one_process.py records, in one fresh interpreter."""
    from orchestrator.build import ensure_built

    for name in ORDER:
        built_fmu(name)
        ensure_built(name, fmi=3)
    out = tmp_path_factory.mktemp("one_process") / "runs.json"
    build_dir = built_fmu("tps").parent
    done = run_python(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from pathlib import Path
        from one_process import main
        main(Path({str(build_dir)!r}), Path({str(out)!r}))
    """, timeout_s=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    return json.loads(out.read_text())


def test_each_fmu_simulates_twice_after_the_others_and_as_its_fmi3_twin_with_identical_numbers(one_process):
    runs = one_process["sequence"]
    assert [(name, fmi) for name, fmi, _ in runs] == [(n, v) for v in (2, 2, 3, 3) for n in ORDER]
    for name in ORDER:
        first, *others = [(fmi, result) for n, fmi, result in runs if n == name]
        assert len(first[1]["time"]) > 10
        for fmi, result in others:
            common = set(first[1]) & set(result)
            assert common == set(first[1]), f"{name} FMI {fmi}: outputs {set(first[1]) - common} missing"
            differ = [field for field in sorted(common) if result[field] != first[1][field]]
            assert not differ, f"{name} (FMI {fmi}) differs from its first run in {differ}"


def test_two_instances_of_one_fmu_with_different_parameters_give_what_each_gives_alone(one_process):
    runs = {name: result for name, fmi, result in reversed(one_process["sequence"]) if fmi == 2}  # first runs
    for name, found in one_process["side_by_side"].items():
        alone, together = found["alone"], found["together"]
        for k, (single, paired) in enumerate(zip(alone, together, strict=True)):
            differ = [field for field in single if paired[field] != single[field]]
            assert not differ, f"{name}: instance {k} beside the other differs from it alone in {differ}"
        assert alone[0] != alone[1], f"{name}: the two parameter sets give the same outputs"
        # the first parameter set is the defaults of the sequence's first run, in a fresh process: the same rows
        reals = [field for field in runs[name] if field != "time"]
        assert {f: alone[0][f] for f in reals} == {f: runs[name][f][1:] for f in reals}, name
