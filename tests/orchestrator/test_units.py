"""Units: SI definitions (orchestrator/units.py), the BaseUnits of the built-in FMUs, conversions on connections.

Reference values: the SI brochure (9th ed.) and NIST SP 811 (ft = 0.3048 m, lbm = 0.45359237 kg, °F:
T/K = (T/°F + 459.67)·5/9), IAU 2012 Resolution B2 (au = 149 597 870 700 m), the rem = 0.01 Sv.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import read_model_description
from mock_systems import linear, seidel_closed_form

from orchestrator.algorithms import link_slaves, make_algorithm
from orchestrator.errors import ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.model import Connection, SignalRef
from orchestrator.scenario import load_scenario
from orchestrator.units import conversion, si_unit


@pytest.mark.parametrize(("unit", "factor", "offset", "exponents"), [
    ("km", 1e3, 0.0, {"m": 1}),
    ("km/s", 1e3, 0.0, {"m": 1, "s": -1}),
    ("AU", 149_597_870_700.0, 0.0, {"m": 1}),
    ("rem/d", 0.01 / 86_400, 0.0, {"m": 2, "s": -3}),
    ("degF", 5 / 9, 459.67 * 5 / 9, {"K": 1}),
    ("USD", 1.0, 0.0, {}),
    ("ft2", 0.3048**2, 0.0, {"m": 2}),
])
def test_si_definitions(unit, factor, offset, exponents):
    got = si_unit(unit)
    assert got is not None
    assert got[0] == pytest.approx(factor, rel=1e-15) and got[1] == pytest.approx(offset, rel=1e-15)
    assert got[2] == exponents


def test_conversions_between_compatible_units_and_none_between_others():
    factor, offset = conversion(si_unit("km"), si_unit("m"))
    assert (factor, offset) == (1000.0, 0.0)
    factor, offset = conversion(si_unit("degF"), si_unit("K"))
    assert 212 * factor + offset == pytest.approx(373.15, abs=1e-12)  # water boils at 212 °F = 373.15 K
    assert conversion(si_unit("m/s"), si_unit("km")) is None
    assert si_unit("furlong") is None


@pytest.mark.parametrize("name", ["tether", "tps", "radiation", "helio"])
def test_every_unit_of_a_built_in_fmu_has_its_si_base_unit(built_fmu, name):
    """Read from the model description only (no FMU code is loaded)."""
    description = read_model_description(str(built_fmu(name)))
    assert description.unitDefinitions
    for unit in description.unitDefinitions:
        assert unit.baseUnit is not None, unit.name
        exponents = {b: getattr(unit.baseUnit, b) for b in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                     if getattr(unit.baseUnit, b)}
        assert (unit.baseUnit.factor, unit.baseUnit.offset or 0.0, exponents) == si_unit(unit.name), unit.name


SCENARIO = """
[simulation]
name = "units"
stop = 10.0
step = 1.0
[fmus.tether]
fmu = "tether"
[fmus.tps]
fmu = "tps"
[fmus.helio]
fmu = "helio"
[[connections]]
from = "{source}"
to = "{target}"
"""


def scenario(tmp_path: Path, source: str, target: str) -> Path:
    path = tmp_path / "units.toml"
    path.write_text(SCENARIO.format(source=source, target=target))
    return path


def test_a_connection_between_compatible_units_is_converted(tmp_path, built_fmu, run_cli):
    for name in ("tether", "tps", "helio"):
        built_fmu(name)
    loaded = load_scenario(scenario(tmp_path, "helio.vx_km_per_s", "tps.speed_m_per_s"))
    (connection,) = loaded.connections
    assert (connection.factor, connection.offset) == (1000.0, 0.0)
    done = run_cli("validate", tmp_path / "units.toml")
    assert done.returncode == 0, done.stderr
    assert "helio.vx_km_per_s → tps.speed_m_per_s: converted km/s → m/s (× 1000)" in done.stdout


def test_a_connection_between_incompatible_units_is_refused(tmp_path, built_fmu):
    for name in ("tether", "tps", "helio"):
        built_fmu(name)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario(tmp_path, "tether.R_dot_m_per_s", "tps.altitude_km"))
    (problem,) = caught.value.problems
    assert problem.key == "connections[0]"
    assert "incompatible units: 'tether.R_dot_m_per_s' is in m/s (m·s-1), 'tps.altitude_km' in km (m)" in (
        problem.message)


def test_scaled_transfers_apply_factor_and_offset():
    """target = factor·source + offset on the way from output to input (mock slaves, by hand)."""
    source = linear("a", 0.0, 3.0)
    sink = linear("b", 0.0, 0.0)
    for slave in (source, sink):
        slave.instantiate()
        slave.initialize({}, 0.0, None)
    connections = [Connection(SignalRef("a", "y"), SignalRef("b", "u"), 1000.0, -5.0)]
    master = make_algorithm("jacobi", link_slaves({"a": source, "b": sink}, connections), ["a", "b"], connections,
                            1_000_000_000)
    master.initialize()
    assert sink.values["u"] == 3.0 * 1000.0 - 5.0


def test_a_linear_transformation_in_the_scenario_changes_the_coupling(oscillator):
    """factor = 2 on b.y → a.u: x1' = 2·x2. Gauss–Seidel's closed form with the doubled gain, through FMUs."""
    path = oscillator(stop=1.0, step=0.05, algorithm="gauss-seidel")
    path.write_text(path.read_text().replace('from = "b.y"\nto = "a.u"', 'from = "b.y"\nto = "a.u"\nfactor = 2.0'))
    summary = run_scenario(load_scenario(path), record=False)
    x1, x2, h = 1.0, 0.0, 0.05
    for _ in range(20):
        x1 = x1 + h * 2.0 * x2
        x2 = x2 - h * x1
    assert summary.outputs["a.y"] == pytest.approx(x1, rel=1e-12) and summary.outputs["b.y"] == pytest.approx(
        x2, rel=1e-12)
    assert not math.isclose(summary.outputs["a.y"], seidel_closed_form(0.05, 20)[0], rel_tol=1e-3)
