"""Master algorithms against coupled systems with known answers, with pure-Python slaves (``MockSlave``): no FMU
is built or loaded here (tests/orchestrator/test_execution.py runs the same oscillator through real FMUs).

The coupled oscillator x1' = x2, x2' = −x1 from two linear slaves (each exact over a step with its input held,
as the linear test FMU is) has closed-form discrete answers for each algorithm:

- Jacobi: both read the outputs at t_k: x1' = x1 + h·x2, x2' = x2 − h·x1 (explicit Euler);
- Gauss–Seidel, a before b: x1' = x1 + h·x2, x2' = x2 − h·x1' (symplectic Euler);

(Kübler & Schiehlen 2000; Gomes et al. 2018, §4). The tests compare with those recurrences, computed here
independently, to the last bit where the operations are the same.
"""

from __future__ import annotations

import math

import pytest
from mock_systems import RING, jacobi_closed_form, linear, ring, seidel_closed_form

from orchestrator.algorithms import gauss_seidel_order, gauss_seidel_stages, link_slaves, make_algorithm
from orchestrator.model import NS_PER_S, Connection, SignalRef
from orchestrator.slaves import MockSlave


def step_by_hand(slaves, connections, algorithm: str, step_s: float, steps: int):
    """Link and step slaves with the algorithm alone (no execution, no observers)."""
    for slave in slaves.values():
        slave.instantiate()
        slave.initialize({}, 0.0, None)
    links = link_slaves(slaves, connections)
    master = make_algorithm(algorithm, links, list(slaves), connections, round(step_s * NS_PER_S))
    master.initialize()
    for k in range(steps):
        master.step(k, k * step_s)
    return {name: slave.get_values(["y", "steps", "t_end_s"]) for name, slave in slaves.items()}


@pytest.mark.parametrize("concurrent", [False, True])
def test_jacobi_is_explicit_euler_to_the_bit(concurrent):
    values = step_by_hand(ring(a={"concurrent": concurrent}, b={"concurrent": concurrent}), RING, "jacobi", 0.05, 20)
    assert (values["a"]["y"], values["b"]["y"]) == jacobi_closed_form(0.05, 20)


@pytest.mark.parametrize("concurrent", [False, True])
def test_gauss_seidel_is_symplectic_euler_to_the_bit(concurrent):
    values = step_by_hand(ring(a={"concurrent": concurrent}, b={"concurrent": concurrent}), RING, "gauss-seidel",
                          0.05, 20)
    assert (values["a"]["y"], values["b"]["y"]) == seidel_closed_form(0.05, 20)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_step_multiples_step_each_slave_on_its_own_grid(algorithm):
    """b steps every 4th macro step by 4·h; both end on the same grid point, exactly (integer ns)."""
    values = step_by_hand(ring(b={"multiple": 4}), RING, algorithm, 0.01, 120)
    assert (values["a"]["steps"], values["b"]["steps"]) == (120, 30)
    assert values["a"]["t_end_s"] == pytest.approx(1.2, abs=1e-12)
    assert values["b"]["t_end_s"] == pytest.approx(1.2, abs=1e-12)


def test_step_multiples_hold_the_slow_slaves_output_between_its_steps():
    """Jacobi with b every 2nd step: a reads b's output of b's last step end (zero-order hold), by hand."""
    h, n = 0.1, 6
    x1, x2 = 1.0, 0.0
    for k in range(n):
        held_x2 = x2  # a's input: b's output as published at t_k
        if k % 2 == 0:  # b due: steps 2h with u = x1(t_k)
            x2 = x2 - 2 * h * x1
        x1 = x1 + h * held_x2
    values = step_by_hand(ring(b={"multiple": 2}), RING, "jacobi", h, n)
    assert (values["a"]["y"], values["b"]["y"]) == (x1, x2)


def test_gauss_seidel_stages_group_independent_slaves_and_keep_readers_after_their_sources():
    slaves = {name: linear(name, 1.0, 0.0, concurrent=True) for name in "abcd"}
    links = link_slaves(slaves, [])

    def c(source, target):
        return Connection(SignalRef(source, "y"), SignalRef(target, "u"))

    # a -> c, b independent, d reads c: stages [a, b], [c], [d]
    stages = gauss_seidel_stages([links[n] for n in "abcd"], [c("a", "c"), c("c", "d")])
    assert [[link.slave.name for link in stage] for stage, _ in stages] == [["a", "b"], ["c"], ["d"]]
    # a cycle a <-> b in order [a, b]: a reads b's previous value, b reads a's new one: [a], [b]
    stages = gauss_seidel_stages([links["a"], links["b"]], [c("a", "b"), c("b", "a")])
    assert [[link.slave.name for link in stage] for stage, _ in stages] == [["a"], ["b"]]
    # d (earlier) reads c (later) from the previous step: c may step with d, never before it
    stages = gauss_seidel_stages([links["a"], links["d"], links["c"]], [c("a", "d"), c("c", "d")])
    assert [[link.slave.name for link in stage] for stage, _ in stages] == [["a"], ["d", "c"]]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_both_algorithms_converge_to_the_exact_solution_with_order_one(algorithm):
    """x1 = cos t: halving the step halves the error (first order: zero-order-hold coupling)."""
    stop = 2.0
    errors = []
    for step in (0.02, 0.01, 0.005):
        values = step_by_hand(ring(), RING, algorithm, step, round(stop / step))
        errors.append(abs(values["a"]["y"] - math.cos(stop)))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert errors[-1] < 0.01
    assert all(0.85 < order < 1.15 for order in orders), (errors, orders)


def test_gauss_seidel_order_follows_the_connection_graph_and_keeps_cycles_in_scenario_order():
    def c(a, b):
        return Connection(SignalRef(a, "y"), SignalRef(b, "u"))

    # chain d -> b -> c, a independent, declared a, b, c, d
    assert gauss_seidel_order(["a", "b", "c", "d"], [c("d", "b"), c("b", "c")]) == ["a", "d", "b", "c"]
    # a cycle b <-> c fed by a: a first, then the cycle in scenario order
    order = gauss_seidel_order(["c", "b", "a"], [c("a", "b"), c("b", "c"), c("c", "b")])
    assert order == ["a", "c", "b"]


def test_an_output_named_for_two_reasons_is_read_once():
    """A stop flag that is also recorded (or connected) is one value reference in one port, read once a step."""
    flags = MockSlave("a", outputs={"entry_complete": lambda t, v: False, "released": lambda t, v: False},
                      output_types={"entry_complete": "Boolean", "released": "Boolean"})
    links = link_slaves({"a": flags}, [], {"a": ["entry_complete", "released", "entry_complete"]})
    assert [port.names for port in links["a"].outputs] == [("entry_complete", "released")]
