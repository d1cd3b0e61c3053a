"""Benchmark: what starting isolated FMUs' workers costs a master with threads, with and without its fork server.

Run by hand (not a test): ``.venv/bin/python bench/bench_worker_start.py [--rounds N] [--stop S]``. Each round
runs the shipped demo (scenarios/rlv_release_entry.toml: tether, TPS and radiation) to ``--stop`` seconds with
every FMU in a worker (``isolation = "process"``), no log, in a fresh process per variant, interleaved:

- ``forked``: a master of one thread, which forks its workers itself (the CLI's case);
- ``fork server``: a master with a second thread (a notebook's kernel, a Dask worker), whose workers its fork
  server forks (orchestrator/slaves/forkserver.py);
- ``fresh``: the same master with the fork server disabled, so each worker is a fresh interpreter (what such a
  master did before the fork server).

Each process runs the scenario ``--runs`` times; the first run's wall time (which includes starting the fork
server) and the least of the later runs are printed per variant, with the process's CPU time (its own and its
children's, the fork server's included: it is the master's child). Figures go into docs/benchmarks.md
("Worker start").
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "scenarios" / "rlv_release_entry.toml"

CHILD = """
import json, os, resource, sys, threading, time
variant, stop, runs = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.slaves.forkserver import WorkerForkServer
if variant != "forked":
    threading.Thread(target=threading.Event().wait, daemon=True).start()
if variant == "fresh":
    WorkerForkServer.of_this_process = classmethod(lambda cls: None)
scenario = load_scenario(sys.argv[4], {"simulation.stop": stop, "simulation.isolation": "process"})
walls = []
for _ in range(runs):
    started = time.perf_counter()
    run_scenario(scenario, record=False)
    walls.append(time.perf_counter() - started)
server = WorkerForkServer._current
if server is not None:
    server[1].close()  # its CPU time counts as the master's child's
usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
print(json.dumps({"walls": walls, "cpu": sum(u.ru_utime + u.ru_stime for u in usage)}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=4, help="runs of the scenario in each process")
    parser.add_argument("--stop", type=float, default=600.0, help="simulated seconds of the demo per run")
    args = parser.parse_args()
    variants = ("forked", "fork server", "fresh")
    found: dict[str, list[dict]] = {v: [] for v in variants}
    for _ in range(args.rounds):
        for variant in variants:
            done = subprocess.run([sys.executable, "-c", CHILD, variant.split()[-1], str(args.stop), str(args.runs),
                                   str(DEMO)], cwd=REPO, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise SystemExit(f"{variant}: exit {done.returncode}\n{done.stderr}")
            found[variant].append(json.loads(done.stdout.splitlines()[-1]))
    print(f"demo to {args.stop:g} s, every FMU in a worker, {args.runs} runs per process, {args.rounds} rounds "
          "(medians over the rounds)")
    print(f"{'variant':<13} {'first run s':>12} {'later runs s':>13} {'process CPU s':>14}")
    for variant, rounds in found.items():
        first = statistics.median(r["walls"][0] for r in rounds)
        later = statistics.median(min(r["walls"][1:]) for r in rounds) if args.runs > 1 else float("nan")
        cpu = statistics.median(r["cpu"] for r in rounds)
        print(f"{variant:<13} {first:>12.3f} {later:>13.3f} {cpu:>14.2f}")


if __name__ == "__main__":
    main()
