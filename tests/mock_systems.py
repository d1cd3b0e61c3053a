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


def write_ring_log(path: Path, *, step_s: float, steps: int) -> float:
    """The log ``run_mocks(ring(), …, step_s=step_s, stop_s=steps·step_s)`` writes, written by the project's
    recorder without the master (a third of the time): the same channels, schemas and messages, bit for bit
    (tests/orchestrator/test_api.py checks it against a run), the ring's Jacobi scheme computed as the mock
    slaves compute it. Returns x_a at the end (the run's output ``a.y``: ``jacobi_closed_form``)."""
    from orchestrator.logformat import RunRecord, format_epoch
    from orchestrator.model import Variable
    from orchestrator.recorder import McapRecorder, Tap
    from orchestrator.slaves.base import Port

    reals = [Variable(v, k, "Real", causality, "continuous", "", f"{v} (mock)", None)
             for k, (v, causality) in enumerate((("u", "input"), ("y", "output"), ("t_end_s", "output")))]
    integers = [Variable("steps", 3, "Integer", "output", "discrete", "", "steps (mock)", None)]
    sim = scenario_of(ring(), RING, step_s=step_s, stop_s=steps * step_s).simulation
    ports = {name: (Port("Real", reals), Port("Integer", integers)) for name in ("a", "b")}
    with McapRecorder(path, sim.epoch_ns, overwrite=True) as recorder:
        recorder.add_metadata(RunRecord.record_name, RunRecord(
            sim.name, "mock.toml", sim.description, format_epoch(sim.epoch), sim.start_ns, sim.stop_ns, None,
            sim.step_ns, sim.algorithm, 1).to_metadata())
        for name, (real_port, integer_port) in ports.items():
            recorder.add_fmu(name, reals + integers, [Tap.of_port(real_port), Tap.of_port(integer_port)],
                             {"guid": f"{{mock-{name}}}", "model_name": f"mock_{name}"})
        (ra, ia), (rb, ib) = ports["a"], ports["b"]
        write_a, write_b = recorder.writer("a"), recorder.writer("b")
        step_ns, h = sim.step_ns, sim.step_ns / NS_PER_S
        xa, xb = 1.0, 0.0  # ring(): a: x' = 1.0·u, x0 = 1; b: x' = -1.0·u, x0 = 0
        ra.values[:], rb.values[:] = [0.0, xa, 0.0], [1.0, xb, 0.0]
        write_a(0)
        write_b(0)
        for k in range(1, steps + 1):
            ua, ub = xb, xa  # Jacobi: each input is the other's output at the step's start
            xa, xb = xa + h * 1.0 * ua, xb + h * -1.0 * ub
            t_end_s = (k - 1) * step_ns / NS_PER_S + h
            ra.values[:], rb.values[:] = [ua, xa, t_end_s], [ub, xb, t_end_s]
            ia.values[0] = ib.values[0] = k
            write_a(k * step_ns)
            write_b(k * step_ns)
    return xa
