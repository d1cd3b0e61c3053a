"""A quick start: ``spacecosim --help`` and ``spacecosim validate`` import neither fmpy nor numpy nor the MCAP
writer (orchestrator/cli.py imports only the named command's module; the commands import their work's modules
in their handlers), and a built FMU's model description is read once (orchestrator/modeldescription.py,
``read_fmu_model``: kept beside the FMU in the build folder).

The import checks run in fresh interpreters (the pytest process has imported everything).
"""

from __future__ import annotations

import json
import os
import shutil

import pytest
from helpers import run_python
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator import modeldescription
from orchestrator.modeldescription import MODEL_CACHE_SUFFIX, read_fmu_model


@pytest.mark.parametrize("argv", [["--help"], ["validate", "scenarios/rlv_release_entry.toml"]],
                         ids=["help", "validate"])
def test_help_and_validate_import_nothing_heavy(argv, built_fmu):
    for name in ("tether", "tps", "radiation"):
        read_fmu_model(built_fmu(name))  # their models kept beside them, as after any earlier validate or run
    done = run_python(f"""
        import sys
        from orchestrator.cli import main
        try:
            code = main({argv!r})
        except SystemExit as exit:  # --help
            code = exit.code
        heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("fmpy", "numpy", "foxglove", "mcap")
                       or m in ("orchestrator.execution", "orchestrator.slaves"))
        print("HEAVY", code, heavy)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "HEAVY 0 []"


def test_a_named_command_imports_only_its_module():
    done = run_python("""
        import sys
        from orchestrator.cli import make_parser
        make_parser("validate")
        print(sorted(m for m in sys.modules if m.startswith("orchestrator.commands.")))
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "['orchestrator.commands.run']"


@pytest.fixture
def built_copy(built_fmu, tmp_path, monkeypatch):
    """A copy of the built TPS FMU in a build folder of its own (``SPACECOSIM_BUILD_DIR``)."""
    built = built_fmu("tps")  # before the build folder moves: built_fmu builds where SPACECOSIM_BUILD_DIR says
    folder = tmp_path / "build"
    folder.mkdir()
    monkeypatch.setenv("SPACECOSIM_BUILD_DIR", str(folder))
    return shutil.copy(built, folder / "tps.fmu")


def test_a_built_fmus_model_is_kept_beside_it_and_read_back_equal(built_copy):
    """The kept model equals what fmpy's reader gives (an independent reading of the same file)."""
    direct = modeldescription._read_model_description(built_copy)
    first = read_fmu_model(built_copy)
    cache = built_copy.with_name(built_copy.name + MODEL_CACHE_SUFFIX)
    assert first == direct and cache.is_file()
    assert read_fmu_model(built_copy) == direct  # now from the kept model
    assert json.loads(cache.read_text())["stamp"][0] == built_copy.stat().st_size


def test_a_kept_model_of_another_file_or_damaged_is_read_again(built_copy, linear_fmu):
    read_fmu_model(built_copy)
    cache = built_copy.with_name(built_copy.name + MODEL_CACHE_SUFFIX)
    shutil.copy(linear_fmu, built_copy)  # another FMU under the same name: its size and time differ
    direct = modeldescription._read_model_description(built_copy)
    assert read_fmu_model(built_copy) == direct and direct.model_name != "SpacecosimTps"
    cache.write_text('{"format": 1, "stamp": [1, 2], "variables": [["broken"]]')  # not even JSON
    assert read_fmu_model(built_copy) == direct
    data = json.loads(cache.read_text())  # rewritten whole
    assert data["stamp"] == [built_copy.stat().st_size, built_copy.stat().st_mtime_ns]


def test_an_fmu_outside_the_build_folder_keeps_no_model(linear_fmu):
    read_fmu_model(linear_fmu)
    assert not os.path.exists(str(linear_fmu) + MODEL_CACHE_SUFFIX)


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                    max_leaves=20)


def test_a_kept_model_of_any_content_is_read_as_the_fmus_own_or_not_at_all(built_copy):
    """Hostile content under the right stamp (a damaged or edited file): never an exception, never a model with a
    value of the wrong type — the FMU is read again instead; junk (bytes, JSON that is not a whole model) gives
    exactly the FMU's own model (property-based, fixed seed)."""
    direct = read_fmu_model(built_copy)
    cache = built_copy.with_name(built_copy.name + MODEL_CACHE_SUFFIX)
    kept = json.loads(cache.read_text())
    stamp = kept["stamp"]

    @settings(max_examples=300, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def check(data):
        how = data.draw(st.sampled_from(["bytes", "json", "field", "variable"]))
        if how == "bytes":
            cache.write_bytes(data.draw(st.binary(max_size=200)))
        elif how == "json":
            cache.write_text(json.dumps({"format": 1, "stamp": stamp, **data.draw(st.dictionaries(
                st.sampled_from(sorted(kept)), JSON, max_size=6))}))
        else:
            changed = json.loads(json.dumps(kept))
            if how == "field":
                changed[data.draw(st.sampled_from(sorted(set(kept) - {"stamp", "format"})))] = data.draw(JSON)
            else:
                entry = data.draw(st.sampled_from(changed["variables"]))
                entry[data.draw(st.integers(0, len(entry) - 1))] = data.draw(JSON)
            cache.write_text(json.dumps(changed))
        model = read_fmu_model(built_copy)
        if how in ("bytes", "json"):
            assert model == direct
        assert all(isinstance(x, str) for x in (model.model_name, model.model_identifier, model.guid))
        for variable in model.variables.values():
            assert isinstance(variable.name, str) and type(variable.value_reference) is int
            assert variable.type in ("Real", "Integer", "Enumeration", "Boolean", "String")
            assert variable.start is None or isinstance(variable.start, float | int | bool | str)

    check()


def test_the_commands_copies_of_their_modules_names_are_those_names():
    """The commands name a few of their modules' constants themselves (so that --help imports no study)."""
    from orchestrator import build
    from orchestrator.commands import build as build_command
    from orchestrator.commands import radiation_study, sensitivity, target
    from orchestrator.studies import radiation
    from orchestrator.studies import sensitivity as study
    from orchestrator.targeting import spec

    copies = {"missions": radiation_study.MISSIONS, "parameter sets": radiation_study.PARAMETER_SETS,
              "members": sensitivity.DEFAULT_MEMBERS, "relative": sensitivity.DEFAULT_RELATIVE,
              "fmi": build_command.FMI_CHOICES["both"]}
    originals = {"missions": tuple(radiation.MISSIONS), "parameter sets": tuple(radiation.PARAMETER_SETS),
                 "members": study.DEFAULT_MEMBERS, "relative": study.DEFAULT_RELATIVE, "fmi": build.FMI_VERSIONS}
    assert copies == originals
    names = ("DEFAULT_RELATIVE_TOLERANCE", "DEFAULT_SCAN_POINTS", "DEFAULT_MAX_ITERATIONS", "DEFAULT_DIFF_STEP",
             "METHODS")
    assert [getattr(target, n) for n in names] == [getattr(spec, n) for n in names]
