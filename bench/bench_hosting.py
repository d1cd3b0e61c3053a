"""Benchmark: the default hosting (``isolation = "auto"``) against ``"none"`` and ``"process"`` on the demo.

Run by hand (not a test): ``.venv/bin/python bench/bench_hosting.py [--repeat N] [--no-record]``. The demo as a
user runs it: ``spacecosim run scenarios/rlv_release_entry.toml`` in a fresh process, with its MCAP log (in a
temporary folder) unless ``--no-record``; beside it the same command with ``--set simulation.isolation=none``
and ``=process``. The variants are interleaved, their order rotated every round so that none always runs first
after a quiet spell; what is compared is the median stepping time (``statistics.stepping_time_s``: the run's wall
time after set-up), and the outputs of all variants are checked equal. The load average is printed before every
run: the machine is shared. Figures go into docs/benchmarks.md ("Hosting").
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "scenarios" / "rlv_release_entry.toml"
VARIANTS = {"default (auto)": (), "none": ("simulation.isolation=none",),
            "process": ("simulation.isolation=process",)}


def run(sets: tuple[str, ...], record: bool, folder: Path) -> dict:
    """The summary of one ``spacecosim run`` of the demo in a fresh process."""
    summary = folder / "summary.json"
    overrides = [arg for text in sets for arg in ("--set", text)]
    where = ["-o", str(folder / "logs")] if record else ["--no-record"]
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(DEMO), *where, "-q", "--summary-json",
                           str(summary), *overrides], cwd=REPO, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    return json.loads(summary.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="rounds (default 5): the median of N per variant")
    parser.add_argument("--no-record", action="store_true", help="without the MCAP log")
    args = parser.parse_args()
    names = list(VARIANTS)
    stepping: dict[str, list[float]] = {name: [] for name in names}
    setup: dict[str, list[float]] = {name: [] for name in names}
    loads: list[float] = []
    outputs: dict[str, dict] = {}
    hosting: dict[str, dict] = {}
    for round_ in range(args.repeat):
        order = names[round_ % len(names):] + names[:round_ % len(names)]
        for name in order:
            load = os.getloadavg()[0]
            loads.append(load)
            with tempfile.TemporaryDirectory() as folder:
                summary = run(VARIANTS[name], not args.no_record, Path(folder))
            stepping[name].append(summary["statistics"]["stepping_time_s"])
            setup[name].append(summary["statistics"]["setup_time_s"])
            outputs[name] = summary["outputs"]
            hosting[name] = {fmu: entry["hosting"] for fmu, entry in summary["fmus"].items()}
            print(f"round {round_ + 1} {name:15s} load {load:4.1f}  stepping {stepping[name][-1]:6.2f} s  "
                  f"set-up {setup[name][-1]:5.2f} s", flush=True)
    assert all(out == outputs["none"] for out in outputs.values()), "the hostings give different outputs"
    base = statistics.median(stepping["none"])
    print(f"\nthe demo, {'no log' if args.no_record else 'MCAP log'}, median of {args.repeat} (min–max); load "
          f"average {min(loads):.1f}–{max(loads):.1f} (median {statistics.median(loads):.1f}), "
          f"{os.cpu_count()} cores\n")
    print("| hosting | FMUs | stepping s | × none | set-up s |\n|---|---|---|---|---|")
    for name in names:
        where = ", ".join(f"{fmu} {'worker' if h == 'process' else 'master'}" for fmu, h in hosting[name].items())
        median = statistics.median(stepping[name])
        print(f"| {name} | {where} | {median:.2f} ({min(stepping[name]):.2f}–{max(stepping[name]):.2f}) | "
              f"**{median / base:.2f}** | {statistics.median(setup[name]):.2f} |")


if __name__ == "__main__":
    main()
