"""Scenario loading: every problem reported at once with file and key; composition; overrides."""

from __future__ import annotations

import pytest

from orchestrator.compose import parse_override
from orchestrator.errors import ScenarioError
from orchestrator.scenario import load_scenario


def problems_of(path, overrides=None) -> list[str]:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, overrides)
    return [str(p) for p in caught.value.problems]


def test_every_problem_is_reported_at_once_with_file_and_key(tmp_path, linear_fmu):
    path = tmp_path / "bad.toml"
    path.write_text(f"""
[simulation]
name = "bad"
epoch = "2010-13-45T00:00:00Z"
stop = 10.0
step = 1.0
algorithm = "runge-kutta"
[fmus.a]
fmu = "{linear_fmu}"
step_multiple = 3
[fmus.a.parameters]
b_per_s = "fast"
no_such_parameter = 1.0
[fmus.b]
fmu = "{linear_fmu}"
[fmus.c]
fmu = "missing.fmu"
[[connections]]
from = "a.y"
to = "b.y"
[[connections]]
from = "a.y"
to = "b.u"
[[connections]]
from = "a.steps"
to = "b.u"
[[connections]]
from = "a.nope"
to = "b.u"
[[events]]
at = 3.5
set = {{ "a.y" = 1.0 }}
""")
    found = problems_of(path)
    text = "\n".join(found)
    expected = [
        "simulation.epoch: not an ISO 8601 date",                  # malformed date
        "simulation.algorithm: unknown algorithm 'runge-kutta'",
        "fmus.a.step_multiple: 3 steps of 1 s do not divide the run of 10 s",
        "fmus.a.parameters.b_per_s: 'b_per_s' is Real, got str",    # wrong type
        "fmus.a.parameters.no_such_parameter: ScTestLinear has no variable",  # unknown variable
        "fmus.c.fmu: unknown FMU 'missing.fmu'",                   # unknown FMU file
        "connections[0].to: 'b.y' is a output, not an input",     # wrong causality
        "connections[2].to: 'b.u' is already connected by connections[1]",  # an input connected twice
        "connections[3].from: FMU 'a' (ScTestLinear) has no variable 'nope'",
        "events[0].at: must lie on the communication grid",
        "events[0].set.a.y: 'y' is continuous output: only inputs and tunable parameters can change",
    ]
    for piece in expected:
        assert piece in text, f"missing problem {piece!r} in:\n{text}"
    assert all(line.startswith(str(path)) for line in found)


def test_connection_type_mismatch_and_stop_when_type(tmp_path, linear_fmu):
    path = tmp_path / "types.toml"
    path.write_text(f"""
[simulation]
name = "types"
step = 1.0
stop_when = "a.y"
[fmus.a]
fmu = "{linear_fmu}"
""")
    assert any("stop_when: 'a.y' must be a Boolean output" in p for p in problems_of(path))


def test_missing_simulation_table_and_unknown_keys(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("[simulaton]\nname = 'x'\n")
    found = "\n".join(problems_of(path))
    assert "simulation: missing [simulation] table" in found
    assert "simulaton: unknown key" in found
    assert "fmus: no FMUs" in found


def test_toml_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[simulation\nname = 1\n")
    assert "not valid TOML" in problems_of(path)[0]


def test_base_and_include_compose_and_overrides_apply(tmp_path, oscillator):
    base = oscillator(stop=1.0, step=0.1, name="base.toml")
    (tmp_path / "params.toml").write_text("[fmus.b.parameters]\nx0 = 0.5\n")
    child = tmp_path / "child.toml"
    child.write_text(f"""
base = "{base.name}"
include = ["params.toml"]
[simulation]
name = "child"
stop = 2.0
[[events]]
at = 1.0
set = {{ "a.b_per_s" = 2.0 }}
""")
    scenario = load_scenario(child, {"a.x0": 0.25, "simulation.step": 0.05})
    assert scenario.simulation.name == "child"
    assert scenario.simulation.stop_ns == 2_000_000_000
    assert scenario.simulation.step_ns == 50_000_000
    assert scenario.fmus["b"].parameters == {"b_per_s": -1.0, "x0": 0.5}
    assert scenario.fmus["a"].parameters["x0"] == 0.25
    assert len(scenario.connections) == 2 and len(scenario.events) == 1
    assert [p.name for p in scenario.sources] == ["child.toml", "base.toml", "params.toml"]


def test_inheritance_cycle_is_a_problem(tmp_path):
    (tmp_path / "x.toml").write_text('base = "y.toml"\n')
    (tmp_path / "y.toml").write_text('base = "x.toml"\n')
    assert any("inheritance cycle" in p for p in problems_of(tmp_path / "x.toml"))


def test_override_of_an_unknown_fmu_is_reported(oscillator):
    found = problems_of(oscillator(), {"nope.x0": 1.0})
    assert any("(command line): --set nope.x0: no FMU named 'nope'" in p for p in found)


@pytest.mark.parametrize("text, value", [("a.x=1.5", 1.5), ("a.n=3", 3), ("a.s=EA", "EA"), ('a.s="EA"', "EA"),
                                         ("a.flag=true", True)])
def test_parse_override_reads_toml_values(text, value):
    assert parse_override(text)[1] == value


def test_the_cli_loads_no_physics_package_unless_a_physics_tool_is_run():
    """A physics package imported by the CLI would shadow the copy bundled in an FMU loaded later.

    In a fresh interpreter: the pytest process has imported the physics packages for their own tests.
    """
    from helpers import run_python

    done = run_python("""
        import sys
        from orchestrator.cli import make_parser
        make_parser("run"); make_parser(None)
        print(sorted(m for m in sys.modules if m.startswith("spacecosim_")))
        make_parser("tps-costs")
        print("spacecosim_tps" in sys.modules)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[]", "True"]


def test_an_event_on_a_connected_input_is_a_problem(oscillator):
    """The connection would overwrite the value at the same step: the event would silently do nothing."""
    path = oscillator()
    path.write_text(path.read_text() + '\n[[events]]\nat = 0.5\nset = { "a.u" = 2.0 }\n')
    assert any("events[0].set.a.u: 'a.u' is connected by connections[0]" in p for p in problems_of(path))


@pytest.mark.parametrize("text, key", [("record = 1", "record: must be a table"),
                                       ("connections = 3", "connections: must be an array of tables"),
                                       ("events = 3", "events: must be an array of tables"),
                                       ("report = 3", "report: must be an array of tables"),
                                       ("sweep = 3", "sweep: must be a table")])
def test_top_level_values_of_the_wrong_kind_are_problems_not_tracebacks(tmp_path, linear_fmu, text, key):
    path = tmp_path / "kinds.toml"
    path.write_text(f'{text}\n[simulation]\nname = "k"\nstop = 1.0\nstep = 0.5\n[fmus.a]\nfmu = "{linear_fmu}"\n')
    assert any(key in p for p in problems_of(path))


@pytest.mark.parametrize("line, expected", [
    ('epoch = "1969-07-20T20:17:00Z"', "simulation.epoch: '1969-07-20T20:17:00Z' is before 1970-01-01"),
])
def test_an_epoch_before_unix_time_is_a_problem(oscillator, line, expected):
    path = oscillator()
    path.write_text(path.read_text().replace('epoch = "2010-03-01T00:00:00Z"', line))
    assert any(expected in p for p in problems_of(path))


def test_the_epoch_is_exact_to_the_microsecond():
    from datetime import UTC, datetime

    from orchestrator.model import Simulation

    sim = Simulation("x", datetime(2010, 3, 1, 0, 0, 0, 123456, tzinfo=UTC), 0, None, None, 1, "jacobi")
    assert sim.epoch_ns == 1267401600_123456000  # date -u -d 2010-03-01 +%s = 1267401600


def test_non_finite_reals_are_problems(oscillator):
    found = "\n".join(problems_of(oscillator(extra_a="a_per_s = nan")))
    assert "fmus.a.parameters.a_per_s: 'a_per_s' must be a finite number, got nan" in found


def test_an_integer_beyond_32_bits_is_a_problem(tmp_path):
    """FMI 2.0 Integers are 32-bit: 99 999 999 999 would wrap to 1 215 752 191 in the FMU."""
    path = tmp_path / "tps.toml"
    path.write_text('[simulation]\nname = "t"\nstop = 1.0\nstep = 1.0\n[fmus.tps]\nfmu = "tps"\n'
                    "[fmus.tps.parameters]\nflights = 99999999999\n")
    assert any("fmus.tps.parameters.flights: 'flights' is a 32-bit FMI Integer" in p for p in problems_of(path))


def test_stop_when_without_stop_is_bounded_by_the_last_log_time(tmp_path, linear_fmu):
    """Without ``stop`` the run ends at the last step of the grid whose log time fits 64 bits
    (``Simulation.end_ns``); an epoch and step whose first step would already end beyond it are a problem of
    ``stop_when``, found by validation."""
    from datetime import UTC, datetime

    from orchestrator.model import MAX_LOG_TIME_NS, SignalRef, Simulation

    path = tmp_path / "s.toml"
    path.write_text(f"""
[simulation]
name = "s"
epoch = "2554-07-21T23:34:30Z"
step = 4.0
stop_when = "a.y"
[fmus.a]
fmu = "{linear_fmu.as_posix()}"
""")
    assert any("simulation.stop_when: without a stop the run ends at the last step whose log time MCAP can hold "
               "(2554-07-21T23:34:33Z), and its first step would already end after it" in p for p in problems_of(path))
    for epoch, start_ns, step_ns in ((datetime(2010, 3, 1, tzinfo=UTC), 0, 100_000_000),
                                     (datetime(2554, 7, 21, 23, 34, 30, tzinfo=UTC), 250_000_000, 1_000_000_000),
                                     (datetime(1970, 1, 1, tzinfo=UTC), -0, 3)):
        sim = Simulation("s", epoch, start_ns, None, SignalRef("a", "flag"), step_ns, "jacobi")
        assert (sim.end_ns - start_ns) % step_ns == 0
        assert sim.epoch_ns + sim.end_ns <= MAX_LOG_TIME_NS < sim.epoch_ns + sim.end_ns + step_ns
    assert Simulation("s", epoch, 0, 5_000_000_000, None, step_ns, "jacobi").end_ns == 5_000_000_000
