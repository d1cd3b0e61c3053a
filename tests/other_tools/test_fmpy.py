"""fmpy runs every built-in FMU alone (``fmpy simulate``) and the exported SSP packages (``simulate_ssp``).

fmpy's SSP master differs from spacecosim's Jacobi in one way that matters: its connectors start at 0.0, so
in the first step every input is 0.0 instead of its source's initial output (tests/other_tools/fmpy_ssp.py).
For the oscillator (x1, x2) = (1, 0) that first step changes nothing (x1' = x2 = 0 and u2 = 0), so fmpy's
whole trajectory is spacecosim's delayed by exactly one step: compared with that shift, they agree to
round-off (tolerance 1e-12; fmpy also accumulates time, t += dt, which only the time outputs show).
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import pytest
from compare import max_deviation, read_log
from helpers import REPO_ROOT, run_cli, run_python

HERE = Path(__file__).parent

# FMU -> (stop s, output interval s, start values, an output and the range it must end in)
STANDALONE = {
    "helio": (2_592_000.0, 21_600.0, {}, "solar_distance_au", (0.95, 1.02)),
    "radiation": (2_592_000.0, 21_600.0, {"solar_distance_au": 1.0}, "cumulative_dose_rem", (0.5, 5.0)),
    "tps": (100.0, 1.0, {"altitude_km": 60.0, "speed_m_per_s": 6000.0}, "heat_flux_W_per_m2", (1e4, 1e7)),
    "tether": (600.0, 10.0, {}, "rlv_altitude_km", (200.0, 500.0)),
}


@pytest.mark.parametrize("name", sorted(STANDALONE))
def test_builtin_fmu_runs_alone_in_fmpy_simulate(name, tmp_path, built_fmu):
    stop, interval, starts, output, (low, high) = STANDALONE[name]
    out = tmp_path / f"{name}.csv"
    command = [str(REPO_ROOT / ".venv" / "bin" / "fmpy"), "simulate", str(built_fmu(name)), "--stop-time",
               str(stop), "--output-interval", str(interval), "--output-file", str(out)]
    if starts:
        command += ["--start-values", *(str(x) for item in starts.items() for x in item)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)  # its own process
    assert done.returncode == 0, done.stderr[-3000:]
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == round(stop / interval) + 1
    assert float(rows[-1]["time"]) == pytest.approx(stop)
    values = [float(row[output]) for row in rows]
    assert all(math.isfinite(v) for v in values)
    assert low <= values[-1] <= high, f"{name}.{output} ends at {values[-1]}"


def fmpy_ssp(tmp_path: Path, package: Path, stop: float, step: float):
    out = tmp_path / "fmpy.json"
    done = run_python(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from fmpy_ssp import simulate
        import json
        json.dump(simulate({str(package)!r}, {stop!r}, {step!r}), open({str(out)!r}, "w"))
    """, timeout_s=120, warm=True)
    return done, (json.loads(out.read_text()) if done.returncode == 0 else None)


def test_oscillator_ssp_package_in_fmpy_agrees_one_step_later(tmp_path, oscillator):
    scenario = oscillator(stop=1.0, step=0.01)
    package = tmp_path / "oscillator.ssp"
    assert run_cli("export-ssp", scenario, "-o", package).returncode == 0
    done, theirs = fmpy_ssp(tmp_path, package, 1.0, 0.01)
    assert done.returncode == 0, done.stderr[-3000:]
    log = tmp_path / "run.mcap"
    assert run_cli("run", scenario, "--log", log, "-q").returncode == 0
    ours = read_log(log, ["a.y", "b.y"])
    assert len(theirs["time"]) == 100
    assert (theirs["a.y"][0], theirs["b.y"][0]) == (1.0, 0.0)  # the first step, with inputs 0.0, is a no-op
    assert theirs["b.x0"][0] == 0.0 and theirs["a.b_per_s"][0] == 0.0  # parameter connectors: never read
    deviations = max_deviation(theirs, ours, ["a.y", "b.y"], shift=1)  # fmpy row k+1 ~ spacecosim t_{k+1}
    print(json.dumps(deviations), "time drift", max(abs(t - k * 0.01) for k, t in enumerate(theirs["time"])))
    assert max(deviations.values()) <= 1e-12
    assert max(abs(t - k * 0.01) for k, t in enumerate(theirs["time"])) < 1e-14  # accumulated t += dt


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "fmpy's SSP master feeds 0.0 to every input in the first step (it does not pass outputs on before it); "
    "radiation's first doStep rejects solar_distance_au = 0 (docs/other-tools.md, 'Known limits')"))
def test_helio_radiation_ssp_package_in_fmpy_runs(tmp_path):
    package = tmp_path / "eve30.ssp"
    sets = ("--set", "simulation.stop=2592000.0", "--set", "simulation.algorithm=jacobi")
    assert run_cli("export-ssp", REPO_ROOT / "scenarios" / "eve2010.toml", *sets, "-o", package).returncode == 0
    done, _ = fmpy_ssp(tmp_path, package, 2_592_000.0, 21_600.0)
    assert done.returncode == 0, done.stderr[-2000:]
