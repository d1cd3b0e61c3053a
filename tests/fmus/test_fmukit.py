"""spacecosim_fmukit: the declaration table registers what hand-written register_variable calls would, model
errors become errors naming the FMU parameter, and the getters return exactly what pythonfmu's own would
(checked against them, no build)."""

from __future__ import annotations

import importlib.util
import re

import pytest
import spacecosim_fmukit
from helpers import REPO_ROOT
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from spacecosim_fmukit import ParameterError, Var, Variables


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


TABLE = Variables(
    Var.input(Real, "altitude_km", 1000, "Geometric altitude", "km"),
    Var.parameter(Real, "nose_radius_m", 0.6, "Nose radius", "m", attribute="radius_m"),
    Var.parameter(Real, "onset_day", -1.0, "Onset", "d", tunable=True),
    Var.parameter(Integer, "flights", 100, "Flights", "1"),
    Var.parameter(String, "scheme", "EA", "Scheme"),
    Var.output(Real, "heat_flux_W_per_m2", 0.0, "Heat flux", "W/m2"),
    Var.output(Boolean, "released", False, "Cut"),
)


class _Declared(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        TABLE.declare(self)

    def do_step(self, current_time, step_size):
        return True


class _Handwritten(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.altitude_km, self.nose_radius_m, self.onset_day, self.flights = 1000.0, 0.6, -1.0, 100
        self.scheme, self.heat_flux_W_per_m2, self.released = "EA", 0.0, False
        fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        exact = dict(causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
        self.register_variable(Real("altitude_km", causality=Fmi2Causality.input,
                                    description="Geometric altitude [km]"))
        self.register_variable(Real("nose_radius_m", description="Nose radius [m]", **fixed))
        self.register_variable(Real("onset_day", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable, description="Onset [d]"))
        self.register_variable(Integer("flights", description="Flights [1]", **fixed))
        self.register_variable(String("scheme", description="Scheme", **fixed))
        self.register_variable(Real("heat_flux_W_per_m2", description="Heat flux [W/m2]", **exact))
        self.register_variable(Boolean("released", description="Cut", variability=Fmi2Variability.discrete,
                                       **exact))

    def do_step(self, current_time, step_size):
        return True


def _xml(slave: Fmi2Slave) -> list:
    root = slave.to_xml()
    return [(e.tag, e.attrib) for e in root.find("ModelVariables").iter()]


def test_the_table_registers_what_handwritten_calls_would():
    declared, handwritten = _Declared(instance_name="d"), _Handwritten(instance_name="h")
    assert _xml(declared) == _xml(handwritten)  # names, value references, FMI attributes, start values
    assert [v.name for v in declared.vars.values()] == list(TABLE.names())
    assert type(declared.altitude_km) is float  # a Real's start is a float, whatever the table wrote
    assert TABLE.names(Fmi2Causality.parameter) == ("nose_radius_m", "onset_day", "flights", "scheme")


def test_a_name_declared_twice_is_refused():
    with pytest.raises(ValueError, match="declared twice: a"):
        Variables(Var.output(Real, "a", 0.0, "A"), Var.parameter(Real, "a", 0.0, "A again"))


class _ModelError(ValueError):
    def __init__(self, parameter, value, reason):
        super().__init__(f"{parameter} = {value!r}: {reason}")
        self.parameter, self.value, self.reason = parameter, value, reason


def test_a_model_error_names_the_fmu_parameter_that_fed_the_argument():
    slave = _Declared(instance_name="d")
    slave.nose_radius_m = -0.6
    with pytest.raises(ParameterError) as caught, TABLE.model_parameters(slave):
        raise _ModelError("radius_m", -0.6, "must be > 0")  # the model's name for nose_radius_m
    assert str(caught.value) == "parameter nose_radius_m = -0.6: must be > 0"
    assert (caught.value.parameter, caught.value.value, caught.value.reason) == ("nose_radius_m", -0.6, "must be > 0")
    with pytest.raises(ParameterError, match="parameter flights = 100: too many"), TABLE.model_parameters(slave):
        raise _ModelError("flights", 100, "too many")  # a parameter fed under its own name


@pytest.mark.parametrize("error", [_ModelError("radius_km", 1.0, "unknown to the table"),  # no parameter feeds it
                                   _ModelError("heat_flux_W_per_m2", 1.0, "an output"),
                                   ValueError("no parameter named"), RuntimeError("not a value error")])
def test_other_errors_pass_unchanged(error):
    with pytest.raises(type(error)) as caught, TABLE.model_parameters(_Declared(instance_name="d")):
        raise error
    assert caught.value is error


FACADES = sorted((REPO_ROOT / "fmus").glob("*/*_fmu.py"))


@pytest.mark.parametrize("script", FACADES, ids=lambda path: path.stem)
def test_every_facade_declares_its_table_has_the_fast_getters_and_pythonfmu_still_finds_its_class(script):
    """The decorator must not hide the class from pythonfmu's C++ side, which looks for this very line; the
    registered variables are the table's, in its order (value reference = position)."""
    found = re.findall(r"^class (\w+)\(\s*Fmi2Slave\s*\)\s*:", script.read_text(), flags=re.M)
    assert len(found) == 1
    spec = importlib.util.spec_from_file_location(f"_facade_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    slave = getattr(module, found[0])
    assert (slave.get_real, slave.get_integer, slave.get_boolean, slave.get_string) == (
        spacecosim_fmukit.get_real, spacecosim_fmukit.get_integer, spacecosim_fmukit.get_boolean,
        spacecosim_fmukit.get_string)
    instance = slave(instance_name="facade")
    assert [v.name for v in instance.vars.values()] == list(module.VARIABLES.names())
    assert "register_variable" not in script.read_text()


@spacecosim_fmukit.full_fmu_state
class _Stateful(_Declared):
    pass


@spacecosim_fmukit.full_fmu_state
class _OtherStateful(_Declared):
    pass


def test_the_state_is_the_whole_slave_and_belongs_to_its_fmu():
    slave = _Stateful(instance_name="s")
    slave.heat_flux_W_per_m2, slave._history = 2.5, [1.0, 2.0]
    state = slave._get_fmu_state()
    assert _Stateful._fmu_state_from_bytes(_Stateful._fmu_state_to_bytes(state)) == state
    slave.heat_flux_W_per_m2, slave._made_later = 9.0, "gone after set"
    slave._history.append(3.0)
    slave._set_fmu_state(state)
    assert slave.heat_flux_W_per_m2 == 2.5 and slave._history == [1.0, 2.0] and not hasattr(slave, "_made_later")
    slave._history.append(4.0)
    slave._set_fmu_state(state)  # unpickled afresh: the change above is not in the state
    assert slave._history == [1.0, 2.0]
    fresh = _Stateful(instance_name="fresh")
    fresh._set_fmu_state(state)
    assert (fresh.heat_flux_W_per_m2, fresh._history, fresh.instance_name) == (2.5, [1.0, 2.0], "fresh")
    assert [v.name for v in fresh.vars.values()] == list(TABLE.names())  # pythonfmu's own attributes kept
    with pytest.raises(ValueError, match="an FMU state of _Stateful, not of _OtherStateful"):
        _OtherStateful(instance_name="o")._set_fmu_state(state)


def test_bundled_file_is_read_from_the_instance_s_own_resource_folder(tmp_path):
    """Each instance finds its data where the host put *its* resources, whatever folder the module came from."""
    (tmp_path / "spacecosim_tps").mkdir()
    (tmp_path / "spacecosim_tps" / "materials.csv").write_text("x\n")
    slave = _Plain(instance_name="p", resources=str(tmp_path))
    assert spacecosim_fmukit.bundled_file(slave, "spacecosim_tps", "materials.csv") == (
        tmp_path / "spacecosim_tps" / "materials.csv")
    with pytest.raises(FileNotFoundError, match=r"other.csv of spacecosim_tps is not in .*spacecosim_tps"):
        spacecosim_fmukit.bundled_file(slave, "spacecosim_tps", "other.csv")


def test_bundled_file_without_a_resource_folder_is_the_installed_package_s():
    import spacecosim_tps

    slave = _Plain(instance_name="p")  # a façade used as a plain Python class: no resources
    assert spacecosim_fmukit.bundled_file(slave, "spacecosim_tps", "materials.csv") == spacecosim_tps.MATERIALS_PATH
    with pytest.raises(FileNotFoundError, match="not_a_package_here is not installed"):
        spacecosim_fmukit.bundled_file(slave, "not_a_package_here", "x.csv")
