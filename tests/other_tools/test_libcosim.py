"""The same scenarios run by the Open Simulation Platform's libcosim give what ``spacecosim run`` gives.

libcosim's fixed-step algorithm is Jacobi-like (every slave steps from t_k with the inputs of t_k; outputs are
transferred after the step, and once after initialization so that the first step sees the outputs at t0),
which is spacecosim's ``jacobi``. Same algorithm, same step, same FMUs, so the results must agree to round-off:
the tolerance is 1e-12 of the signal's magnitude (the two masters compute the communication time differently,
k·dt in integer nanoseconds then a double, so an FMU that uses the time may differ in the last bits).
Measured: at most one ulp (2.2e-16) on the oscillator (the step size as a double differs in the last bit),
0 (bit-identical) on the tether + TPS + radiation scenario.

An FMU with a step multiple m is compared at its own communication points only: between them spacecosim
records the output the FMU reached at the end of its long step (already advanced to t_k + m·dt), libcosim
the output of its last completed step; both pass the same values to the other FMUs.

Each run happens in a process of its own (pythonfmu FMUs share one interpreter per process), forked from the warm
interpreter of tests/warm_cli.py (no FMU loaded there).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from compare import max_deviation, read_log, scale
from helpers import REPO_ROOT, run_cli, run_python

pytest.importorskip("libcosimpy", reason="libcosimpy (pip install libcosimpy) is not installed")

RUNNER = Path(__file__).with_name("libcosim_run.py")
RTOL = 1e-12
RLV = REPO_ROOT / "scenarios" / "rlv_release_entry.toml"
RLV_SET = ("simulation.stop=1200.0", "simulation.algorithm=jacobi")  # 600 steps of 2 s, before the release
RLV_SIGNALS = ["tether.R_m", "tether.theta_rad", "tether.tension_N", "tether.rlv_altitude_km",
               "tether.rlv_speed_m_per_s", "tps.heat_flux_W_per_m2", "tps.heat_load_J_per_m2",
               "tps.peak_wall_temperature_K", "radiation.cumulative_dose_rem", "radiation.gcr_rate_rem_per_day"]


def libcosim(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "libcosim.json"
    done = run_python(f"""
        import sys
        sys.argv = ["libcosim_run.py", *{[*map(str, args), "-o", str(out)]!r}]
        sys.path.insert(0, {str(RUNNER.parent)!r})
        from libcosim_run import main
        sys.exit(main())
    """, timeout_s=120, warm=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


def spacecosim(tmp_path: Path, scenario: Path, signals: list[str], *overrides: str) -> dict:
    log = tmp_path / "spacecosim.mcap"
    sets = [x for o in overrides for x in ("--set", o)]
    done = run_cli("run", scenario, *sets, "--log", log, "-q", timeout_s=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return read_log(log, signals)


def at_multiples(series: dict, period_s: float) -> dict:
    """The samples at t = j·period_s only."""
    keep = [i for i, t in enumerate(series["time_s"]) if abs(t / period_s - round(t / period_s)) < 1e-9]
    return {name: [values[i] for i in keep] for name, values in series.items()}


def assert_agree(ours: dict, theirs: dict, signals: list[str], period_s: float | None = None) -> dict[str, float]:
    assert ours["time_s"] == pytest.approx(theirs["time_s"], rel=0, abs=1e-9)
    if period_s is not None:
        ours, theirs = at_multiples(ours, period_s), at_multiples(theirs, period_s)
    deviations = max_deviation(ours, theirs, signals)
    for signal, deviation in deviations.items():
        assert deviation <= RTOL * scale(ours, signal), f"{signal}: libcosim differs by {deviation:g}"
    print(json.dumps(deviations))
    return deviations


def test_oscillator_through_libcosim_api_agrees_to_round_off(tmp_path, oscillator):
    scenario = oscillator(stop=1.0, step=0.01)
    signals = ["a.y", "b.y", "a.t_end_s"]
    theirs = libcosim(tmp_path, "--scenario", scenario, "--stop", "1", "--step", "0.01", "--signals", *signals)
    ours = spacecosim(tmp_path, scenario, signals)
    assert_agree(ours, theirs, signals)
    assert len(theirs["a.y"]) == 100


def test_oscillator_ssp_package_in_libcosim_agrees_to_round_off(tmp_path, oscillator):
    """libcosim's SSP loader reads the exported package: components, parameters, connections and the step."""
    scenario = oscillator(stop=1.0, step=0.01)
    package = tmp_path / "oscillator.ssp"
    assert run_cli("export-ssp", scenario, "-o", package).returncode == 0
    signals = ["a.y", "b.y"]
    theirs = libcosim(tmp_path, "--ssp", package, "--stop", "1", "--step", "0.01", "--signals", *signals)
    assert_agree(spacecosim(tmp_path, scenario, signals), theirs, signals)


def test_tether_tps_radiation_ssp_package_in_libcosim_agrees_to_round_off(tmp_path):
    """A real scenario (three built-in FMUs, String parameters, radiation at a step multiple of 30)."""
    package = tmp_path / "rlv.ssp"
    done = run_cli("export-ssp", RLV, *(x for o in RLV_SET for x in ("--set", o)), "-o", package)
    assert done.returncode == 0, done.stderr
    theirs = libcosim(tmp_path, "--ssp", package, "--stop", "1200", "--step", "2", "--signals", *RLV_SIGNALS)
    ours = spacecosim(tmp_path, RLV, RLV_SIGNALS, *RLV_SET)
    every_step = [s for s in RLV_SIGNALS if not s.startswith("radiation.")]
    assert_agree(ours, theirs, every_step)
    assert_agree(ours, theirs, [s for s in RLV_SIGNALS if s not in every_step], period_s=60.0)  # 30 × 2 s
    assert theirs["radiation.cumulative_dose_rem"][28] == 0.0 < theirs["radiation.cumulative_dose_rem"][29]


def test_helio_radiation_through_libcosim_agrees(tmp_path):
    scenario = REPO_ROOT / "scenarios" / "eve2010.toml"
    sets = ("simulation.stop=2592000.0", "simulation.algorithm=jacobi")  # 30 days, 6 h steps
    signals = ["trajectory.solar_distance_au", "radiation.cumulative_dose_rem"]
    theirs = libcosim(tmp_path, "--scenario", scenario, *(x for o in sets for x in ("--set", o)),
                      "--stop", "2592000", "--step", "21600", "--signals", *signals)
    assert_agree(spacecosim(tmp_path, scenario, signals, *sets), theirs, signals)


TWINS = """
[simulation]
name = "twins"
epoch = "2010-03-01T00:00:00Z"
stop = 300.0
step = 2.0
algorithm = "jacobi"

[fmus.heavy]
fmu = "tether"
[fmus.heavy.parameters]
payload_mass_kg = 4000.0

[fmus.light]
fmu = "tether"
[fmus.light.parameters]
payload_mass_kg = 2000.0
tether_length_km = 40.0

[fmus.heavy_tps]
fmu = "tps"
[fmus.heavy_tps.parameters]
nose_radius_m = 0.6

[fmus.light_tps]
fmu = "tps"
[fmus.light_tps.parameters]
nose_radius_m = 1.5

[[connections]]
from = "heavy.rlv_altitude_km"
to = "heavy_tps.altitude_km"
[[connections]]
from = "heavy.rlv_speed_m_per_s"
to = "heavy_tps.speed_m_per_s"
[[connections]]
from = "light.rlv_altitude_km"
to = "light_tps.altitude_km"
[[connections]]
from = "light.rlv_speed_m_per_s"
to = "light_tps.speed_m_per_s"
"""
TWIN_SIGNALS = [f"{fmu}.{variable}" for fmu in ("heavy", "light")
                for variable in ("R_m", "theta_rad", "tension_N", "rlv_altitude_km", "rlv_speed_m_per_s")]
TWIN_SIGNALS += [f"{fmu}.{variable}" for fmu in ("heavy_tps", "light_tps")
                 for variable in ("heat_flux_W_per_m2", "heat_load_J_per_m2", "cheapest_cost_per_flight")]


def test_two_instances_of_each_of_two_fmus_in_one_libcosim_system_give_what_separate_processes_give(tmp_path):
    """libcosim hosts every slave in its one interpreter: two tethers and two TPS FMUs of different parameters
    side by side there give, bit for bit, what spacecosim gives with each instance in a process of its own."""
    scenario = tmp_path / "twins.toml"
    scenario.write_text(TWINS)
    theirs = libcosim(tmp_path, "--scenario", scenario, "--stop", "300", "--step", "2", "--signals", *TWIN_SIGNALS)
    ours = spacecosim(tmp_path, scenario, TWIN_SIGNALS)  # isolation = "process": each instance in a worker
    assert theirs["time_s"] == pytest.approx(ours["time_s"], rel=0, abs=1e-9) and len(ours["time_s"]) == 150
    differ = [signal for signal in TWIN_SIGNALS if theirs[signal] != ours[signal]]
    assert not differ, f"libcosim's twins differ from separate processes in {differ}"
    assert theirs["heavy.tension_N"] != theirs["light.tension_N"]
    assert theirs["heavy_tps.heat_load_J_per_m2"] != theirs["light_tps.heat_load_J_per_m2"]
