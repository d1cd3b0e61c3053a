"""Benchmark: the cheap pair — two trivial FMUs in the master's process, against bare FMI calls and ecospy.

Run by hand (not a test): ``.venv/bin/python bench/bench_pair.py [--rounds N] [--cpu C]``. The pair is the
oscillator of the tests: two instances of the linear test FMU (tests/fixtures/fmus/sc_test_linear.py, pythonfmu),
each one's output the other's input, Jacobi, 1 ms steps, no log. Three variants, in this one process, pinned to
one core (``--cpu``; ecospy steps its FMUs on a thread pool, which on two shared cores costs it more than it
gains), interleaved round by round:

- *bare FMI calls*: a hand-written loop making the calls the master makes (fmi2SetReal, fmi2DoStep, fmi2GetReal
  per FMU and step) through prototypes taking plain addresses, with preallocated arrays (as bench_orchestrator.py);
- *master*: ``run_scenario`` with ``isolation = "none"``;
- *ecospy* (``pip install ecospy``; its library needs TBB: ``pip install tbb`` and ``LD_LIBRARY_PATH`` at the
  venv's ``lib``): the same FMUs and connections in ecospy's C++ engine.

Each variant runs N and 3N steps; the difference over 2N is its cost per step without set-up, divided by 2 per
FMU-step; the least of the rounds is reported, and the median beside it. The outputs of the master and ecospy
after the same steps are printed (the same Jacobi recurrence: they agree to the last digits). Figures go into
docs/benchmarks.md ("The cheap pair").
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave, fmi2True  # noqa: E402

from orchestrator.build import FmuSource, build_fmu  # noqa: E402
from orchestrator.execution import run_scenario  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402

STEP_S = 0.001
PAIR = """
[simulation]
name = "pair"
stop = {stop}
step = 0.001
algorithm = "jacobi"
isolation = "none"
[fmus.a]
fmu = "{fmu}"
[fmus.a.parameters]
b_per_s = 1.0
x0 = 1.0
[fmus.b]
fmu = "{fmu}"
[fmus.b.parameters]
b_per_s = -1.0
[[connections]]
from = "b.y"
to = "a.u"
[[connections]]
from = "a.y"
to = "b.u"
"""


def bare(fmu: Path, steps: int) -> float:
    """Seconds of ``steps`` steps of the pair driven by bare FMI calls (set-up excluded)."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    instances = []
    for name, b in (("a", 1.0), ("b", -1.0)):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr["b_per_s"], vr["x0"]], [b, 1.0 if name == "a" else 0.0])
        slave.exitInitializationMode()
        instances.append(slave)

    def address(function, *argtypes):
        return ctypes.CFUNCTYPE(ctypes.c_int, *argtypes)(ctypes.cast(function, ctypes.c_void_p).value)

    values_call = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)
    comps = [s.component for s in instances]
    do_step = [address(s._functions["fmi2DoStep"], ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
               for s in instances]
    get = [address(s._functions["fmi2GetReal"], *values_call) for s in instances]
    put = [address(s._functions["fmi2SetReal"], *values_call) for s in instances]
    u_ref, y_ref = (ctypes.c_uint * 1)(vr["u"]), (ctypes.c_uint * 1)(vr["y"])
    ys = [(ctypes.c_double * 1)() for _ in instances]
    us = [(ctypes.c_double * 1)() for _ in instances]
    u_at, y_at = ctypes.addressof(u_ref), ctypes.addressof(y_ref)
    us_at, ys_at = [ctypes.addressof(u) for u in us], [ctypes.addressof(y) for y in ys]
    for i in range(2):
        get[i](comps[i], y_at, 1, ys_at[i])
    started = time.perf_counter()
    for k in range(steps):
        t = k * STEP_S
        for i in range(2):
            us[i][0] = ys[1 - i][0]
            put[i](comps[i], u_at, 1, us_at[i])
        for i in range(2):
            do_step[i](comps[i], t, STEP_S, fmi2True)
        for i in range(2):
            get[i](comps[i], y_at, 1, ys_at[i])
    elapsed = time.perf_counter() - started
    for s in instances:
        s.fmi2FreeInstance(s.component)
    return elapsed


def master(scenario) -> tuple[float, dict]:
    summary = run_scenario(scenario, record=False)
    return summary.wall_time_s - summary.setup_time_s, summary.outputs


def ecospy_run(fmu: Path, steps: int) -> tuple[float, tuple[float, float]]:
    from ecospy import EcosSimulation, EcosSimulationStructure

    with EcosSimulationStructure() as structure:
        structure.add_model("a", str(fmu))
        structure.add_model("b", str(fmu))
        structure.make_real_connection("b::y", "a::u")
        structure.make_real_connection("a::y", "b::u")
        structure.add_parameter_set("init", {"a::b_per_s": 1.0, "a::x0": 1.0, "b::b_per_s": -1.0})
        with EcosSimulation(structure=structure, step_size=STEP_S) as simulation:
            simulation.init(parameter_set="init")
            started = time.perf_counter()
            simulation.step(steps)
            elapsed = time.perf_counter() - started
            return elapsed, (simulation.get_real("a::y"), simulation.get_real("b::y"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="N (default 10 000): runs of N and 3N steps")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--cpu", type=int, default=None, help="pin this process to one core (default: the last)")
    args = parser.parse_args()
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    try:
        import ecospy  # noqa: F401
        have_ecospy = True
    except (ImportError, OSError) as exc:
        print(f"ecospy not available ({exc}): its row is left out")
        have_ecospy = False
    work = Path(tempfile.mkdtemp(prefix="bench-pair-"))
    fmu = build_fmu(FmuSource("lin", REPO / "tests" / "fixtures" / "fmus" / "sc_test_linear.py", ()),
                    target=work / "lin.fmu").path
    scenarios = {}
    for n in (args.steps, 3 * args.steps):
        path = work / f"pair-{n}.toml"
        path.write_text(PAIR.format(stop=n * STEP_S, fmu=fmu))
        scenarios[n] = load_scenario(path)
    per: dict[str, list[float]] = {"bare FMI calls": [], "master": [], **({"ecospy": []} if have_ecospy else {})}
    loads = []
    last = {}
    for _ in range(args.rounds):
        loads.append(os.getloadavg()[0])
        short, long = args.steps, 3 * args.steps
        per["bare FMI calls"].append(bare(fmu, long) - bare(fmu, short))
        (t_short, _), (t_long, last["master"]) = master(scenarios[short]), master(scenarios[long])
        per["master"].append(t_long - t_short)
        if have_ecospy:
            (e_short, _), (e_long, last["ecospy"]) = ecospy_run(fmu, short), ecospy_run(fmu, long)
            per["ecospy"].append(e_long - e_short)
    print(f"the cheap pair: 2 linear FMUs, Jacobi, µs per FMU-step (runs of {args.steps} and {3 * args.steps} steps, "
          f"{args.rounds} rounds, pinned to core {cpu}; load average {min(loads):.1f}–{max(loads):.1f})\n")
    print("| variant | least µs per FMU-step | median |\n|---|---|---|")
    for name, values in per.items():
        us = [v / (2 * args.steps) / 2 * 1e6 for v in values]
        print(f"| {name} | {min(us):.2f} | {statistics.median(us):.2f} |")
    if have_ecospy:
        outputs = last["master"]
        print(f"\nafter {3 * args.steps} steps: master a.y = {outputs['a.y']!r}, b.y = {outputs['b.y']!r}; "
              f"ecospy {last['ecospy'][0]!r}, {last['ecospy'][1]!r}")


if __name__ == "__main__":
    main()
