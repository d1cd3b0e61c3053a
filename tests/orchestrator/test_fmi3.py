"""FMI 3.0 co-simulation FMUs in scenarios, beside FMI 2.0 ones: the native FMI 3.0 test FMU
(tests/fixtures/native_linear3, C, compiled in the session) coupled to the linear pythonfmu FMI 2.0 FMU.

The oscillator x1' = x2, x2' = −x1 of tests/conftest.py, x1 in the FMI 3.0 FMU and x2 in the FMI 2.0 one: each
integrates its held input exactly (a = 0, so y + h·b·u in the same floating-point operations as the closed
forms of tests/mock_systems.py), so Jacobi and Gauss–Seidel give their discrete recurrences to the bit.
"""

from __future__ import annotations

import csv
import json
import math
import struct

import pytest
from helpers import read_log_messages, run_cli
from mcap.reader import make_reader
from mock_systems import jacobi_closed_form, seidel_closed_form

from orchestrator.errors import RunFailed, ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.model import FmuInstance
from orchestrator.modeldescription import read_fmu_model
from orchestrator.replay.drive import drive
from orchestrator.replay.reader import open_log
from orchestrator.scenario import load_scenario
from orchestrator.slaves import Fmu3Slave, FmuSlave, IsolatedSlave, fmu_slave_class


@pytest.fixture
def scenario(oscillator, native_fmu3):
    """The oscillator with the FMI 3.0 FMU as x1 (``a``) and the FMI 2.0 linear FMU as x2 (``b``)."""

    def write(stop=1.0, step=0.05, algorithm="jacobi", extra="", **kwargs):
        return oscillator(stop=stop, step=step, algorithm=algorithm, fmu_a=native_fmu3,
                          extra_a=f'prefix = "tick"\n{extra}', **kwargs)

    return write


def test_the_fixture_is_an_fmi3_co_simulation_fmu_that_fmpy_validates(native_fmu3):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native_fmu3)) == []
    model = read_fmu_model(native_fmu3)
    assert model.fmi_version == "3.0" and model.can_get_and_set_state and model.can_serialize_state
    types = {name: (v.type, v.fmi_type) for name, v in model.variables.items()}
    assert types["y"] == ("Real", "Float64") and types["y32"] == ("Real", "Float32")
    assert types["steps"] == ("Integer", "Int32") and types["big_steps"] == ("Integer", "UInt64")
    assert types["sign"] == ("Integer", "Int8") and types["offset"] == ("Integer", "Int16")
    assert types["negative"] == ("Boolean", "Boolean") and types["label"] == ("String", "String")
    assert model.variables["a_per_s"].unit == "1/s" and model.variables["prefix"].start == "step"


def test_the_slave_class_follows_the_fmi_version(linear_fmu, native_fmu3):
    assert fmu_slave_class(read_fmu_model(linear_fmu)) is FmuSlave
    assert fmu_slave_class(read_fmu_model(native_fmu3)) is Fmu3Slave


@pytest.mark.parametrize(("algorithm", "closed_form"), [("jacobi", jacobi_closed_form),
                                                         ("gauss-seidel", seidel_closed_form)])
def test_fmi3_and_fmi2_fmus_reach_the_exact_recurrences(scenario, algorithm, closed_form):
    """Jacobi: x1' = x1 + h·x2, x2' = x2 − h·x1; Gauss–Seidel: x1 first, x2 from the new x1 (a before b in
    the scenario); 20 steps of 0.05 s, equal to the bit."""
    summary = run_scenario(load_scenario(scenario(algorithm=algorithm)), record=False)
    assert summary.status == "completed" and summary.steps == 20
    assert (summary.outputs["a.y"], summary.outputs["b.y"]) == closed_form(0.05, 20)
    assert summary.outputs["a.steps"] == 20 and summary.outputs["a.label"] == "tick 20"


def test_every_fmi3_type_is_recorded_at_its_own_width(scenario, tmp_path):
    """Float32, Int32, UInt64 (beyond 32 bits), Int8, Boolean and String outputs in the log, each step's label
    the one of its own step although the FMU rewrote its buffer since; the schema declares each field's ROS 1
    type and the channel metadata its FMI type, unit and description. A scheduled event sets the Int16 input."""
    path = scenario(stop=4.0, step=0.1)
    path.write_text(path.read_text() + '\n[[events]]\nat = 2.0\nset = { "a.offset" = 1000 }\n')
    log = tmp_path / "fmi3.mcap"
    run_scenario(load_scenario(path), log_path=log)
    rows = [values for topic, _, values in read_log_messages(log) if topic == "/a"]
    assert len(rows) == 41  # t0 and every step
    assert [row["steps"] for row in rows] == list(range(41))
    assert [row["big_steps"] for row in rows] == [2**40 + n for n in range(41)]
    assert [row["label"] for row in rows] == [f"tick {n + (1000 if n > 20 else 0)}" for n in range(41)]
    assert [row["negative"] for row in rows] == [row["y"] < 0 for row in rows]
    assert [row["sign"] for row in rows] == [(row["y"] > 0) - (row["y"] < 0) for row in rows]
    assert any(row["negative"] for row in rows) and not rows[0]["negative"]  # x1 ≈ cos t crosses zero at t ≈ π/2
    assert all(row["y32"] == struct.unpack("<f", struct.pack("<f", row["y"]))[0] for row in rows)
    assert any(row["y32"] != row["y"] for row in rows)  # really a Float32
    with open(log, "rb") as stream:
        summary = make_reader(stream).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/a")
    schema = summary.schemas[channel.schema_id].data.decode()
    for line in ("float32 y32", "int32 steps", "uint64 big_steps", "int8 sign", "bool negative", "string label",
                 "int16 offset"):
        assert line in schema
    fields = {f["variable"]: f for f in json.loads(channel.metadata["signals"])}
    assert fields["y32"]["type"] == "Real" and fields["y32"]["fmi_type"] == "Float32"
    assert fields["big_steps"]["fmi_type"] == "UInt64" and fields["offset"]["causality"] == "input"
    assert fields["u"]["description"] == "Input u [1]"
    b_fields = {f["variable"]: f for f in json.loads(next(c for c in summary.channels.values()
                                                            if c.topic == "/b").metadata["signals"])}
    assert b_fields["y"]["fmi_type"] == "Real"  # the FMI 2.0 FMU: its own types


def test_an_error_of_an_fmi3_fmu_names_the_fmu_the_call_the_time_and_its_log(scenario, tmp_path):
    log = tmp_path / "failed.mcap"
    with pytest.raises(RunFailed) as caught:
        run_scenario(load_scenario(scenario(stop=1.0, step=0.1, extra="fail_error_at_s = 0.5")), log_path=log)
    error = caught.value.error
    assert (error.fmu, error.call, error.status) == ("a", "fmi3DoStep", "Error")
    assert error.time_s == pytest.approx(0.4)  # the step from 0.4 s reaches 0.5 s
    assert "[Error] deliberate error at t = 0.4 s" in str(error)  # through its logMessage callback
    assert caught.value.summary.status == "failed"
    with open(log, "rb") as stream:  # finished: the summary section is there
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 0


def test_terminate_simulation_ends_the_run(scenario):
    """terminateSimulation from fmi3DoStep is the FMU ending the run by itself (status terminated)."""
    summary = run_scenario(load_scenario(scenario(stop=1.0, step=0.1, extra="terminate_at_s = 0.5")), record=False)
    assert summary.status == "terminated" and "ended by FMU a" in summary.message
    assert summary.steps == 5 and summary.sim_end_s == pytest.approx(0.5)


def test_validation_checks_fmi3_types_and_widths(scenario, native_fmu3):
    """Start values within the declared width, outputs not settable, and a connection only where every value of
    the output fits the input (UInt64 into Int16 does not)."""
    path = scenario()
    text = path.read_text().replace('prefix = "tick"', 'prefix = "tick"\noffset = 40000\nsteps = 1')
    path.write_text(text + f'\n[fmus.c]\nfmu = "{native_fmu3}"\n\n[[connections]]\nfrom = "a.big_steps"\n'
                    'to = "c.offset"\n')
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert "'offset' is an Int16: 40000 is out of range" in message
    assert "'steps' is discrete output: only parameters and inputs can be given values" in message
    assert "'a.big_steps' is UInt64, 'c.offset' is Int16: not every value of the output fits the input" in message


@pytest.mark.parametrize("hosting", [Fmu3Slave, IsolatedSlave], ids=["in-process", "isolated"])
def test_fmi3_state_rollback_and_serialization_are_bit_identical(native_fmu3, hosting):
    """Save, step on, restore, step again: the same values to the bit; a serialized state restored in another
    instance steps on the same. Isolated, the states live in the worker (its Fmu3Slave's)."""
    model = read_fmu_model(native_fmu3)

    def started(name):
        slave = hosting(FmuInstance(name, str(native_fmu3), model, 1, {}))
        slave.instantiate()
        slave.initialize({"a_per_s": -0.5, "b_per_s": 2.0, "x0": 1.0}, 0.0, None)
        return slave

    def run(slave, inputs, t0):
        u, out = slave.port(["u"])["Float64"], slave.port(["y", "steps", "label"])
        values = []
        for i, value in enumerate(inputs):
            u.values[0] = value
            slave.set(u)
            assert slave.do_step(t0 + i * 0.1, 0.1)
            for port in out.values():
                slave.get(port)
            values.append(tuple(v for port in out.values() for v in port.values))
        return values

    first, fresh = started("one"), started("two")
    try:
        run(first, [0.3, -1.1], 0.0)
        saved = first.save_state()
        ahead = run(first, [2.5, 0.0, 0.7], 0.2)
        first.restore_state(saved)
        assert first.time_s == pytest.approx(0.2) and run(first, [2.5, 0.0, 0.7], 0.2) == ahead
        data = first.serialize_state(saved)
        restored = fresh.deserialize_state(data)
        fresh.restore_state(restored)
        assert fresh.time_s == pytest.approx(0.2) and run(fresh, [2.5, 0.0, 0.7], 0.2) == ahead
        first.release_state(saved)
        fresh.release_state(restored)
    finally:
        first.shutdown()
        fresh.shutdown()


def test_step_control_rolls_an_fmi3_fmu_back(scenario, tmp_path):
    """Adaptive steps need every FMU's state: the FMI 3.0 FMU declares it (canGetAndSetFMUState), so a run with
    step control validates and ends at the stop time, closer to cos t than the fixed step."""
    text = scenario(stop=2.0, step=0.1).read_text().replace(
        'algorithm = "jacobi"', 'algorithm = "jacobi"\n[simulation.step_control]\ntolerance = 1e-4')
    path = tmp_path / "adaptive.toml"
    path.write_text(text)
    adaptive = run_scenario(load_scenario(path), record=False)
    fixed = run_scenario(load_scenario(scenario(stop=2.0, step=0.1)), record=False)
    assert adaptive.status == "completed" and adaptive.sim_end_s == pytest.approx(2.0)
    assert abs(adaptive.outputs["a.y"] - math.cos(2.0)) < abs(fixed.outputs["a.y"] - math.cos(2.0)) / 5


def test_replay_drive_reproduces_an_fmi3_fmu_exactly(scenario, tmp_path):
    log = tmp_path / "replay.mcap"
    run_scenario(load_scenario(scenario(stop=1.0, step=0.05)), log_path=log)
    with open_log(log) as recorded:
        result = drive(recorded, "a", atol=0.0, rtol=0.0)
    assert result.ok and result.exact and result.steps == 20 and result.records == 21
    assert {d.signal for d in result.deviations} >= {"a.y", "a.y32", "a.big_steps", "a.label", "a.negative"}
    assert all(d.max_abs == 0.0 and d.compared == 21 for d in result.deviations)


@pytest.mark.slow  # a local sweep and a Dask LocalCluster
def test_a_sweep_with_an_fmi3_fmu_gives_each_case_the_numbers_of_its_single_run(scenario, tmp_path, dask_cluster):
    """A sweep on a real Dask cluster (each case in a process of its own, its FMUs in their workers): every
    output of every case equals, to the bit, that of the same case run alone."""
    from orchestrator.sweep.results import cell

    path = scenario(stop=1.0, step=0.05)
    outputs = ["a.y", "a.y32", "a.big_steps", "a.label", "a.negative", "b.y"]
    path.write_text(path.read_text() + f'\n[sweep]\nname = "fmi3"\noutputs = {json.dumps(outputs)}\n')
    cases = {"slow": {"a.a_per_s": -0.5, "b.b_per_s": -1.0}, "fast": {"a.a_per_s": -3.0, "b.b_per_s": -2.0},
             "flat": {"a.a_per_s": 0.0, "b.b_per_s": -0.25}}
    table = tmp_path / "cases.csv"
    table.write_text("case,a.a_per_s,b.b_per_s\n" + "".join(f"{name},{v['a.a_per_s']},{v['b.b_per_s']}\n"
                                                           for name, v in cases.items()))
    done = run_cli("sweep", path, "--cases", table, "--scheduler", dask_cluster, "-o", tmp_path / "out", "-q",
                   timeout_s=120)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "out" / "results.csv", newline="") as handle:
        rows = {row["case"]: row for row in csv.DictReader(handle)}
    assert sorted(rows) == sorted(cases)
    for name, overrides in cases.items():
        single = run_scenario(load_scenario(path, overrides), record=False)
        assert rows[name]["status"] == "completed"
        assert {o: rows[name][o] for o in outputs} == {o: cell(single.outputs[o]) for o in outputs}, name
    assert len({rows[name]["a.y"] for name in cases}) == 3  # the cases differ
