"""Benchmark: how long ``spacecosim --help`` and ``spacecosim validate`` take to answer.

Run by hand (not a test): ``.venv/bin/python bench/bench_startup.py [--rounds N] [--other CHECKOUT ...]``. Each
command is ``python -m orchestrator …`` in a fresh process, started in a checkout's folder (so that it imports that
checkout's ``orchestrator``: this one, and any ``--other`` for a before/after comparison), beside ``python -c
pass`` (the interpreter's own start); the variants are interleaved, and the least and the median wall time of
``--rounds`` rounds are printed. ``validate`` runs on scenarios/rlv_release_entry.toml (3 built-in FMUs), once
beforehand so that its FMUs are built and their model descriptions kept. With ``--no-bytecode`` Python writes no
``__pycache__`` (``PYTHONDONTWRITEBYTECODE=1``, as on machines that set it): every module is compiled at every
start. Figures go into docs/benchmarks.md ("Start-up").
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO = "scenarios/rlv_release_entry.toml"


def timed(command: list[str], cwd: Path, env: dict[str, str]) -> float:
    started = time.perf_counter()
    done = subprocess.run(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - started
    if done.returncode not in (0,):
        raise SystemExit(f"{' '.join(command)} in {cwd}: exit {done.returncode}\n{done.stderr}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--other", type=Path, action="append", default=[], help="another checkout to compare")
    parser.add_argument("--no-bytecode", action="store_true", help="PYTHONDONTWRITEBYTECODE=1 (no __pycache__)")
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if args.no_bytecode:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    checkouts = [REPO, *(p.resolve() for p in args.other)]
    variants = {"python -c pass": ([sys.executable, "-c", "pass"], REPO)}
    for checkout in checkouts:
        for what, argv in (("--help", ["--help"]), ("validate", ["validate", DEMO])):
            variants[f"spacecosim {what} ({checkout.name})"] = ([sys.executable, "-m", "orchestrator", *argv], checkout)
    for command, cwd in variants.values():  # builds, keeps models, writes bytecode (unless --no-bytecode)
        timed(command, cwd, env)
    times: dict[str, list[float]] = {name: [] for name in variants}
    loads = [os.getloadavg()[0]]
    names = list(variants)
    for i in range(args.rounds):
        for name in names[i % len(names):] + names[:i % len(names)]:
            times[name].append(timed(*variants[name], env))
    loads.append(os.getloadavg()[0])
    print(f"start-up, {args.rounds} rounds interleaved, {'no bytecode written' if args.no_bytecode else 'bytecode'}"
          f"; load average {min(loads):.1f}–{max(loads):.1f}\n")
    print("| command | least s | median s |\n|---|---|---|")
    for name, values in times.items():
        print(f"| {name} | {min(values):.3f} | {statistics.median(values):.3f} |")


if __name__ == "__main__":
    main()
