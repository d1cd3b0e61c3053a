"""Slave state (FMI 2.0 §2.1.8): save → step on → restore → redo is bit-identical; a serialized state restored
into a fresh instance continues identically. Through the FMU slave (the linear test FMU, built with pythonfmu's
handle-state and serialize-state options) and the mock slave."""

from __future__ import annotations

import pytest
from mock_systems import linear

from orchestrator.errors import FmuError
from orchestrator.model import FmuInstance
from orchestrator.modeldescription import read_fmu_model
from orchestrator.slaves import FmuSlave


def fmu_slave(path, name: str) -> FmuSlave:
    model = read_fmu_model(path)
    slave = FmuSlave(FmuInstance(name, str(path), model, 1, {}))
    slave.instantiate()
    slave.initialize({"a_per_s": -0.5, "b_per_s": 2.0, "x0": 1.0}, 0.0, None)
    return slave


def run(slave, inputs, t0: float, h: float) -> list[float]:
    """Steps with the input u set before each; the outputs after each."""
    out = []
    u = slave.port(["u"])["Real"]
    y = slave.port(["y", "steps", "t_end_s"])["Real"]
    for i, value in enumerate(inputs):
        u.values[0] = value
        slave.set(u)
        assert slave.do_step(t0 + i * h, h)
        slave.get(y)
        out.append(tuple(y.values))
    return out


INPUTS = [0.3, -1.1, 2.5, 0.0, 0.7]


def test_the_linear_fmu_declares_state_support(linear_fmu):
    model = read_fmu_model(linear_fmu)
    assert model.can_get_and_set_state and model.can_serialize_state


def test_fmu_rollback_redoes_the_same_steps_to_the_bit(linear_fmu):
    slave = fmu_slave(linear_fmu, "roll")
    try:
        run(slave, INPUTS[:2], 0.0, 0.1)
        saved = slave.save_state()
        first = run(slave, INPUTS, 0.2, 0.1)
        slave.restore_state(saved)
        assert slave.time_s == pytest.approx(0.2)
        again = run(slave, INPUTS, 0.2, 0.1)
        assert again == first  # exact: the integrator's own state came back too
        slave.save_state(into=saved)  # reuse the handle at the new point
        later = run(slave, [1.0], 0.7, 0.1)
        slave.restore_state(saved)
        assert run(slave, [1.0], 0.7, 0.1) == later
        slave.release_state(saved)
    finally:
        slave.shutdown()


def test_a_serialized_fmu_state_continues_identically_in_a_fresh_instance(linear_fmu):
    source, fresh = fmu_slave(linear_fmu, "source"), fmu_slave(linear_fmu, "fresh")
    try:
        run(source, INPUTS[:3], 0.0, 0.1)
        data = source.serialize_state(source.save_state())
        assert isinstance(data, bytes) and data
        continued = run(source, INPUTS, 0.3, 0.1)
        fresh.restore_state(fresh.deserialize_state(data))
        assert fresh.time_s == pytest.approx(0.3)
        assert run(fresh, INPUTS, 0.3, 0.1) == continued
    finally:
        source.shutdown()
        fresh.shutdown()


def test_the_mock_slave_rolls_back_and_serializes_too():
    slave = linear("m", 1.0, 1.0)
    slave.instantiate()
    slave.initialize({}, 0.0, None)
    saved = slave.save_state()
    first = run(slave, INPUTS, 0.0, 0.1)
    slave.restore_state(slave.deserialize_state(slave.serialize_state(saved)))
    assert run(slave, INPUTS, 0.0, 0.1) == first


def test_a_slave_without_state_says_so_by_name(native_fmu):
    """The native test FMU declares no state support: asking for it is an FmuError naming the slave."""
    model = read_fmu_model(native_fmu)
    assert not model.can_get_and_set_state
    slave = FmuSlave(FmuInstance("plain", str(native_fmu), model, 1, {}))
    assert not slave.can_save_state
    with pytest.raises(FmuError, match="FMU 'plain' failed in fmi2GetFMUstate .*cannot save"):
        slave.save_state()
    slave.close()
