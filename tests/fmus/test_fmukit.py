"""spacecosim_fmukit's getters return exactly what pythonfmu's own would (checked against them, no build)."""

from __future__ import annotations

import importlib.util
import re

import pytest
import spacecosim_fmukit
from helpers import REPO_ROOT
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Integer, Real, String


class _Plain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.b, self.n, self.flag, self.label, self.other = 1.5, -2.25, 7, True, 'LI-900', 'ünï'
        for name in ("a", "b"):
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("n", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        for name in ("label", "other"):
            self.register_variable(String(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        return True


@spacecosim_fmukit.fast_getters
class _Fast(_Plain):
    pass


@pytest.mark.parametrize("vrs", [[0], [1, 0], [0, 1, 0]])
def test_real_getter_matches_pythonfmu(vrs):
    plain, fast = _Plain(instance_name="p"), _Fast(instance_name="f")
    assert fast.get_real(vrs) == plain.get_real(vrs)
    fast.a = plain.a = 3  # an int attribute is converted as pythonfmu converts it
    assert fast.get_real(vrs) == plain.get_real(vrs) and all(type(v) is float for v in fast.get_real(vrs))


def test_integer_and_boolean_getters_match_pythonfmu_and_follow_changes():
    plain, fast = _Plain(instance_name="p"), _Fast(instance_name="f")
    assert fast.get_integer([2]) == plain.get_integer([2]) == [7]
    assert fast.get_boolean([3]) == plain.get_boolean([3]) == [True]
    fast.n, fast.flag = 8, 0
    assert fast.get_integer([2]) == [8] and fast.get_boolean([3]) == [False]  # read live, not cached


def test_a_value_reference_of_another_type_is_refused_as_pythonfmu_does():
    fast = _Fast(instance_name="f")
    with pytest.raises(TypeError, match="valueReference=2 is not of type Real"):
        fast.get_real([0, 2])


def test_the_cache_keeps_the_types_apart():
    fast = _Fast(instance_name="f")
    assert fast.get_integer([2]) == [7]
    with pytest.raises(TypeError, match="valueReference=2 is not of type Real"):
        fast.get_real([2])  # a cached integer read must not answer for a real one


def test_string_getter_matches_pythonfmu_and_follows_changes():
    plain, fast = _Plain(instance_name="p"), _Fast(instance_name="f")
    assert fast.get_string([4, 5, 4]) == plain.get_string([4, 5, 4]) == ["LI-900", "ünï", "LI-900"]
    fast.label = "RCC"
    assert fast.get_string([4]) == ["RCC"]
    with pytest.raises(TypeError, match="valueReference=0 is not of type String"):
        fast.get_string([0])


FACADES = sorted((REPO_ROOT / "fmus").glob("*/*_fmu.py"))


@pytest.mark.parametrize("script", FACADES, ids=lambda path: path.stem)
def test_every_facade_has_the_fast_getters_and_pythonfmu_still_finds_its_class(script):
    """The decorator must not hide the class from pythonfmu's C++ side, which looks for this very line."""
    found = re.findall(r"^class (\w+)\(\s*Fmi2Slave\s*\)\s*:", script.read_text(), flags=re.M)
    assert len(found) == 1
    spec = importlib.util.spec_from_file_location(f"_facade_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    slave = getattr(module, found[0])
    assert (slave.get_real, slave.get_integer, slave.get_boolean, slave.get_string) == (
        spacecosim_fmukit.get_real, spacecosim_fmukit.get_integer, spacecosim_fmukit.get_boolean,
        spacecosim_fmukit.get_string)
