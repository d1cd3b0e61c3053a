"""Benchmark: one Table 1 case through the tether FMU and `spacecosim run`, against the physics called directly.

Run by hand (not a test): ``.venv/bin/python bench/bench_tether.py [--repeats N] [--step S]``.
Case: Table 1 row 8, EA (4 000 kg payload, 62.2 km tether, release near 2.5 orbits), to the cut. The FMU runs
the same physics with the same tolerances (rtol 1e-10, the per-component atol of spacecosim_tether), so the
difference is the cost of co-simulation: the FMI layer, the master loop and (optionally) the MCAP recording.

Every variant runs in a fresh interpreter (pythonfmu FMUs share the host's interpreter, so a direct import of
the physics and the FMU's bundled copy must not meet in one process), interleaved, best of N; the times are
measured inside each process around the work itself: imports are excluded from the direct call, and FMU
instantiation (where the FMU imports numpy, scipy and its physics) from the FMU runs — reported apart as set-up;
the whole command is timed separately.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SCENARIO = """
[simulation]
name = "table1-row8-ea"
epoch = "2010-03-01T00:00:00Z"
stop = 30000.0
stop_when = "tether.released"
step = {step}
[fmus.tether]
fmu = "tether"
[fmus.tether.parameters]
payload_mass_kg = 4000.0
tether_length_km = 62.2
start_eccentricity = 0.0356
predeployment_true_anomaly_deg = 145.1
scheme = "EA"
release_orbits = 2.5
[record]
every = 1
"""

DIRECT = """
import json, time
from spacecosim_tether.parameters import TetherParameters
from spacecosim_tether.simulation import simulate_case
start = time.perf_counter()
result = simulate_case(TetherParameters())
elapsed = time.perf_counter() - start
print(json.dumps({"wall_s": elapsed, "rlv_perigee_km": result.release.rlv_perigee_altitude_m / 1e3}))
"""

THROUGH_FMU = """
import json, sys
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
summary = run_scenario(load_scenario(sys.argv[1]), record=sys.argv[2] == "record", log_path=sys.argv[3],
                       overwrite=True)  # a scratch log, written again on every run of the benchmark
print(json.dumps({"wall_s": summary.wall_time_s - summary.setup_time_s, "setup_s": summary.setup_time_s,
                  "rlv_perigee_km": summary.outputs["tether.rlv_perigee_altitude_km"]}))
"""


def run_python(code: str, *args: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=REPO, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--step", type=float, default=10.0, help="communication step [s]")
    args = parser.parse_args()
    subprocess.run([sys.executable, "-m", "orchestrator", "build", "tether"], cwd=REPO, check=True,
                   capture_output=True)
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / "case.toml"
        scenario.write_text(SCENARIO.format(step=args.step))
        log = str(Path(tmp) / "case.mcap")
        rows: dict[str, list[float]] = {"physics called directly": [], "FMU via run_scenario, no log": [],
                                         "FMU via run_scenario, MCAP": [], "`spacecosim run` command (whole)": []}
        perigee = {}
        setup: list[float] = []
        for _ in range(args.repeats):
            for name, code, extra in (("physics called directly", DIRECT, ()),
                                      ("FMU via run_scenario, no log", THROUGH_FMU, (str(scenario), "none", log)),
                                      ("FMU via run_scenario, MCAP", THROUGH_FMU, (str(scenario), "record", log))):
                result = run_python(code, *extra)
                rows[name].append(result["wall_s"])
                perigee[name] = result["rlv_perigee_km"]
                if "setup_s" in result:
                    setup.append(result["setup_s"])
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "orchestrator", "run", str(scenario), "--log", log, "-q"],
                           cwd=REPO, check=True)
            rows["`spacecosim run` command (whole)"].append(time.perf_counter() - start)
    base = min(rows["physics called directly"])
    print(f"Table 1 row 8 (EA) to the cut, communication step {args.step:g} s, best of {args.repeats}")
    print(f"{'variant':36s} {'wall s':>8s} {'× direct':>9s}  RLV perigee km")
    for name, times in rows.items():
        print(f"{name:36s} {min(times):8.3f} {min(times) / base:9.2f}  {perigee.get(name, float('nan')):.3f}")
    print(f"FMU set-up (instantiate + initialize, not in the rows above): best {min(setup):.3f} s")


if __name__ == "__main__":
    main()
