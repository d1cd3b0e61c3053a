"""Benchmark: the cheap pair — two trivial FMUs in the master's process, against bare FMI calls and ecospy.

Run by hand (not a test): ``.venv/bin/python bench/bench_pair.py [--rounds N] [--cpu C]``. The pair is the
oscillator of the tests: two instances of the linear test FMU (tests/fixtures/fmus/sc_test_linear.py, pythonfmu),
each one's output the other's input, Jacobi, 1 ms steps, no log. Three variants, in this one process, pinned to
one core (``--cpu``; ecospy steps its FMUs on a thread pool, which on two shared cores costs it more than it
gains), interleaved round by round:

- *bare FMI calls*: a hand-written loop making the calls the master makes (fmi2SetReal, fmi2DoStep, fmi2GetReal
  per FMU and step) through prototypes taking plain addresses, with preallocated arrays (as bench_orchestrator.py);
- *master*: the execution's loop (``Execution.loop``, as ``run_scenario`` runs it) with ``isolation = "none"``;
- *ecospy* (``pip install ecospy``; its library needs TBB: ``pip install tbb`` and ``LD_LIBRARY_PATH`` at the
  venv's ``lib``): the same FMUs and connections in ecospy's C++ engine.

Each variant is set up once; then chunks of ``--chunk`` steps of each are timed in turn, ``--rounds`` times, the
order rotated every round: the least, the 10th percentile (what a chunk takes when nothing else ran on the core)
and the median per FMU-step are reported, and each against the bare calls. The outputs of the master and ecospy
after the same steps are printed (the same Jacobi recurrence: they agree to the last digit). Figures go into
docs/benchmarks.md ("The cheap pair").
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave, fmi2True  # noqa: E402

from orchestrator.build import FmuSource, build_fmu  # noqa: E402
from orchestrator.execution import Execution, _StopRequests  # noqa: E402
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


class Bare:
    """The pair driven by bare FMI calls: ``chunk(n)`` takes n steps."""

    def __init__(self, fmu: Path):
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.instances = []
        for name, b in (("a", 1.0), ("b", -1.0)):
            slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.setReal([vr["b_per_s"], vr["x0"]], [b, 1.0 if name == "a" else 0.0])
            slave.exitInitializationMode()
            self.instances.append(slave)

        def address(function, *argtypes):
            return ctypes.CFUNCTYPE(ctypes.c_int, *argtypes)(ctypes.cast(function, ctypes.c_void_p).value)

        values_call = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)
        self.comps = [s.component for s in self.instances]
        self.do_step = [address(s._functions["fmi2DoStep"], ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                ctypes.c_int) for s in self.instances]
        self.get = [address(s._functions["fmi2GetReal"], *values_call) for s in self.instances]
        self.put = [address(s._functions["fmi2SetReal"], *values_call) for s in self.instances]
        self.u_ref, self.y_ref = (ctypes.c_uint * 1)(vr["u"]), (ctypes.c_uint * 1)(vr["y"])
        self.ys = [(ctypes.c_double * 1)() for _ in self.instances]
        self.us = [(ctypes.c_double * 1)() for _ in self.instances]
        self.u_at, self.y_at = ctypes.addressof(self.u_ref), ctypes.addressof(self.y_ref)
        self.us_at, self.ys_at = [ctypes.addressof(u) for u in self.us], [ctypes.addressof(y) for y in self.ys]
        for i in range(2):
            self.get[i](self.comps[i], self.y_at, 1, self.ys_at[i])
        self.k = 0

    def chunk(self, steps: int) -> None:
        comps, us, ys, put, do_step, get = self.comps, self.us, self.ys, self.put, self.do_step, self.get
        u_at, y_at, us_at, ys_at = self.u_at, self.y_at, self.us_at, self.ys_at
        for k in range(self.k, self.k + steps):
            t = k * STEP_S
            for i in range(2):
                us[i][0] = ys[1 - i][0]
                put[i](comps[i], u_at, 1, us_at[i])
            for i in range(2):
                do_step[i](comps[i], t, STEP_S, fmi2True)
            for i in range(2):
                get[i](comps[i], y_at, 1, ys_at[i])
        self.k += steps

    def close(self) -> None:
        for s in self.instances:
            s.fmi2FreeInstance(s.component)


class Master:
    """The pair in the master (``Execution``, the FMUs in this process): ``chunk(n)`` runs its loop for n steps."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.run = Execution(scenario, None)
        self.resources = contextlib.ExitStack()
        self.run.set_up(self.resources, None, False)
        self.stop_requests = _StopRequests()

    def chunk(self, steps: int) -> None:
        sim = self.scenario.simulation
        end = replace(sim, stop_ns=self.run.t_ns + steps * sim.step_ns)
        self.run.scenario = replace(self.scenario, simulation=end)  # the loop runs to the stop time it reads
        self.run.loop(self.stop_requests)

    def outputs(self) -> tuple[float, float]:
        values = {n: s.get_values(["y"])["y"] for n, s in self.run.slaves.items()}
        return values["a"], values["b"]

    def close(self) -> None:
        self.resources.close()


class Ecospy:
    """The pair in ecospy's C++ engine: ``chunk(n)`` is ``step(n)``."""

    def __init__(self, fmu: Path):
        from ecospy import EcosSimulation, EcosSimulationStructure

        self.structure = EcosSimulationStructure()
        self.structure.add_model("a", str(fmu))
        self.structure.add_model("b", str(fmu))
        self.structure.make_real_connection("b::y", "a::u")
        self.structure.make_real_connection("a::y", "b::u")
        self.structure.add_parameter_set("init", {"a::b_per_s": 1.0, "a::x0": 1.0, "b::b_per_s": -1.0})
        self.simulation = EcosSimulation(structure=self.structure, step_size=STEP_S)
        self.simulation.init(parameter_set="init")

    def chunk(self, steps: int) -> None:
        self.simulation.step(steps)

    def outputs(self) -> tuple[float, float]:
        return self.simulation.get_real("a::y"), self.simulation.get_real("b::y")

    def close(self) -> None:
        self.simulation.terminate()
        self.simulation.free()
        self.structure.free()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunk", type=int, default=500, help="steps per timed chunk (default 500)")
    parser.add_argument("--rounds", type=int, default=200, help="chunks per variant (default 200)")
    parser.add_argument("--cpu", type=int, default=None, help="pin this process to one core (default: the last)")
    args = parser.parse_args()
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    work = Path(tempfile.mkdtemp(prefix="bench-pair-"))
    fmu = build_fmu(FmuSource("lin", REPO / "tests" / "fixtures" / "fmus" / "sc_test_linear.py", ()),
                    target=work / "lin.fmu").path
    path = work / "pair.toml"
    path.write_text(PAIR.format(stop=1e9, fmu=fmu))
    variants = {"bare FMI calls": Bare(fmu), "master": Master(load_scenario(path))}
    try:
        variants["ecospy"] = Ecospy(fmu)
    except (ImportError, OSError) as exc:
        print(f"ecospy not available ({exc}): its row is left out (see docs/benchmarks.md for its figures)")
    times: dict[str, list[float]] = {name: [] for name in variants}
    names = list(variants)
    loads = [os.getloadavg()[0]]
    for i in range(args.rounds):
        for name in names[i % len(names):] + names[:i % len(names)]:  # order rotated: no variant always first
            started = time.perf_counter()
            variants[name].chunk(args.chunk)
            times[name].append((time.perf_counter() - started) / args.chunk / 2 * 1e6)
    loads.append(os.getloadavg()[0])
    steps = args.chunk * args.rounds
    print(f"the cheap pair: 2 linear FMUs, Jacobi, µs per FMU-step; {args.rounds} chunks of {args.chunk} steps per "
          f"variant, interleaved, pinned to core {cpu}; load average {min(loads):.1f}–{max(loads):.1f}\n")
    print("| variant | least | 10th percentile | median | × bare (10th pct) |\n|---|---|---|---|---|")
    tenth = {name: sorted(values)[len(values) // 10] for name, values in times.items()}
    for name, values in times.items():
        ordered = sorted(values)
        print(f"| {name} | {ordered[0]:.2f} | {tenth[name]:.2f} | {statistics.median(ordered):.2f} | "
              f"{tenth[name] / tenth['bare FMI calls']:.2f} |")
    if "ecospy" in variants:
        print(f"\nafter {steps} steps each: master (a.y, b.y) = {variants['master'].outputs()}, "
              f"ecospy {variants['ecospy'].outputs()}")
    for variant in variants.values():
        variant.close()


if __name__ == "__main__":
    main()
