"""Small coupled systems of ``MockSlave``s with closed-form discrete answers, for the algorithm and execution
tests (tests/orchestrator/test_algorithms.py, test_observers.py).

The oscillator x1' = x2, x2' = −x1 from two linear slaves (each exact over a step with its input held, as the
linear test FMU is) has, per algorithm, the discrete answers below (Kübler & Schiehlen 2000; Gomes et al.
2018, §4).
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from orchestrator.execution import run_scenario
from orchestrator.model import NS_PER_S, Connection, Record, Scenario, SignalRef, Simulation
from orchestrator.slaves import MockSlave


def linear(name: str, b: float, x0: float, *, multiple: int = 1, concurrent: bool = False, **kwargs) -> MockSlave:
    """x' = b·u, y = x, exact with u held over the step; ``steps`` counts the steps, ``t_end_s`` their end."""

    def integrate(t_s: float, h_s: float, v: dict) -> None:
        v["x"] = v["x"] + h_s * b * v["u"]
        v["steps"] += 1
        v["t_end_s"] = t_s + h_s

    slave = MockSlave(name, inputs={"u": 0.0}, state={"x": x0, "steps": 0, "t_end_s": 0.0},
                      outputs={"y": lambda t, v: v["x"], "steps": lambda t, v: v["steps"],
                               "t_end_s": lambda t, v: v["t_end_s"]},
                      output_types={"steps": "Integer"}, on_step=integrate, step_multiple=multiple, **kwargs)
    slave.steps_concurrently = concurrent
    return slave


def ring(**kwargs) -> dict[str, MockSlave]:
    return {"a": linear("a", 1.0, 1.0, **kwargs.get("a", {})), "b": linear("b", -1.0, 0.0, **kwargs.get("b", {}))}


RING = (Connection(SignalRef("b", "y"), SignalRef("a", "u")), Connection(SignalRef("a", "y"), SignalRef("b", "u")))


def jacobi_closed_form(h: float, n: int) -> tuple[float, float]:
    x1, x2 = 1.0, 0.0
    for _ in range(n):
        x1, x2 = x1 + h * x2, x2 - h * x1
    return x1, x2


def seidel_closed_form(h: float, n: int) -> tuple[float, float]:
    x1, x2 = 1.0, 0.0
    for _ in range(n):
        x1 = x1 + h * x2
        x2 = x2 - h * x1
    return x1, x2


def scenario_of(slaves, connections=RING, *, step_s=0.05, stop_s=1.0, algorithm="jacobi", stop_when=None,
                events=(), every=1, file=Path("mock.toml")) -> Scenario:
    """A ``Scenario`` of mock slaves built by hand (no file, no FMU), recording every signal."""
    sim = Simulation("mock", datetime(2010, 3, 1, tzinfo=UTC), 0, None if stop_s is None else round(stop_s * 1e9),
                     stop_when, round(step_s * NS_PER_S), algorithm)
    return Scenario(file, (), sim, {name: slave.instance() for name, slave in slaves.items()}, tuple(connections),
                    tuple(events), Record(every, ("*",), 256 * 1024, "zstd"))


def run_mocks(slaves, tmp_path=None, *, connections=RING, **kwargs):
    """``run_scenario`` of mock slaves (a log in ``tmp_path`` when given)."""
    scenario = scenario_of(slaves, connections, **kwargs)
    log = None if tmp_path is None else tmp_path / "mock.mcap"
    return run_scenario(scenario, log_path=log, record=log is not None, make_slave=lambda i: slaves[i.name],
                        overwrite=True)  # a test may run several systems into the same file
