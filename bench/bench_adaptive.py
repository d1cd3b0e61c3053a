"""Benchmark: the demo with adaptive communication steps against the fixed 2 s demo (issue 14).

Run by hand (not a test): ``.venv/bin/python bench/bench_adaptive.py [--repeats N]``. Each repeat runs the
fixed-step demo (scenarios/rlv_release_entry.toml) and the adaptive one (scenarios/rlv_release_entry_adaptive.toml)
one after the other through ``spacecosim run --no-record --summary-json``, in both hostings (the default
``isolation = "process"`` and ``"none"``), so the ratios compare runs made side by side under the same load. It
also runs the fixed 0.5 s reference once and prints the adaptive run's figures against it. The figures go into
docs/benchmarks.md.

*Stepping time* is the run's wall time after set-up (``stepping_time_s`` of the summary: the loop with its
steps, rejected steps, state saving and event location); the median over the repeats is reported.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SPACECOSIM = str(Path(sys.executable).with_name("spacecosim"))
FIXED = REPO / "scenarios" / "rlv_release_entry.toml"
ADAPTIVE = REPO / "scenarios" / "rlv_release_entry_adaptive.toml"

# issue 14's targets against the fixed 0.5 s reference: (summary output, relative or absolute bound, unit)
FIGURES = (("peak stagnation heat flux", "tps.peak_heat_flux_W_per_m2", 1e-3, "relative"),
           ("stagnation heat load", "tps.heat_load_J_per_m2", 5e-3, "relative"),
           ("RLV perigee [km]", "tether.rlv_perigee_altitude_km", 0.01, "absolute"))


def run(scenario: Path, *sets: str) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        summary = Path(folder) / "summary.json"
        command = [SPACECOSIM, "run", str(scenario), "--no-record", "-q", "--summary-json", str(summary)]
        for text in sets:
            command += ["--set", text]
        subprocess.run(command, check=True, cwd=REPO)
        return json.loads(summary.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    for isolation in ("process", "none"):
        sets = (f"simulation.isolation={isolation}",)
        times: dict[str, list[float]] = {"fixed": [], "adaptive": []}
        steps: dict[str, int] = {}
        for _ in range(args.repeats):
            for label, scenario in (("fixed", FIXED), ("adaptive", ADAPTIVE)):
                statistics_ = run(scenario, *sets)["statistics"]
                times[label].append(statistics_["stepping_time_s"])
                steps[label] = statistics_["steps"]
        fixed, adaptive = (statistics.median(times[label]) for label in ("fixed", "adaptive"))
        print(f"isolation = {isolation!r}: fixed 2 s {steps['fixed']} steps, stepping {fixed:.2f} s; adaptive "
              f"{steps['adaptive']} steps ({steps['adaptive'] / steps['fixed']:.1%}), stepping {adaptive:.2f} s: "
              f"{fixed / adaptive:.2f}x less (medians of {args.repeats}: fixed "
              f"{', '.join(f'{t:.2f}' for t in times['fixed'])}; adaptive "
              f"{', '.join(f'{t:.2f}' for t in times['adaptive'])})")

    reference = run(FIXED, "simulation.step=0.5", "simulation.isolation=none")
    adaptive = run(ADAPTIVE, "simulation.isolation=none")
    print(f"against the fixed 0.5 s reference ({reference['statistics']['steps']} steps):")
    for label, key, bound, kind in FIGURES:
        ref, got = reference["outputs"][key], adaptive["outputs"][key]
        error = (got - ref) / ref if kind == "relative" else got - ref
        shown = f"{error:+.4%}" if kind == "relative" else f"{error:+.3g}"
        bound_shown = f"{bound:.1%}" if kind == "relative" else f"{bound:g}"
        print(f"  {label}: {got:.9g} vs {ref:.9g}: {shown} (bound ±{bound_shown})")
    end_ref, end = reference["statistics"]["sim_end_s"], adaptive["statistics"]["sim_end_s"]
    print(f"  end of entry: {end:.4f} s vs {end_ref:.4f} s: {end - end_ref:+.3f} s (bound ±1 s; the reference "
          f"stops at the end of the 0.5 s step in which the flag rose)")
    print(f"  rejected steps: {adaptive['statistics']['steps_rejected']}")


if __name__ == "__main__":
    main()
