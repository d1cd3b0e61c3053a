"""Benchmark: the tether model's own DOP853 (spacecosim_tether.dop853) against scipy's, side by side in one run.

Run by hand (not a test): ``.venv/bin/python bench/bench_integrator.py [--orbits N] [--repeats R]``; the figures
go into docs/benchmarks.md ("Integrator").

Both integrate Eq. (1) of the tether note (spacecosim_tether.dynamics.eq1_rhs, the same right-hand side) for
Table 1 row 8 with the tether at its final length (no deployment law), at the model's tolerances
(simulation.RTOL, ATOL), taking every accepted step and building its dense output as TetherSimulation does.
Reported per variant: accepted steps, right-hand-side evaluations, wall time (best of the repeats) and µs per
step. A second problem of ten decoupled harmonic oscillators (a right-hand side that costs almost nothing)
shows the integrator's own cost per step. The variants alternate within each repeat, so load on the machine
touches both alike.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import DOP853
from spacecosim_tether.dop853 import Dop853
from spacecosim_tether.dynamics import eq1_rhs
from spacecosim_tether.parameters import TetherParameters
from spacecosim_tether.simulation import ATOL, RTOL


def problem(orbits: float):
    p = TetherParameters()
    r0 = p.perigee_radius_m
    thd0 = math.sqrt(p.mu_m3_per_s2 * (1.0 + p.start_eccentricity) / r0) / r0
    y0 = [r0, 0.0, 0.0, thd0, 0.01, 0.0, 0.0, 0.0, p.tether_length_m * 1.0001, 0.0]
    args = (p.tether_length_m, 0.0, p.rlv_mass_kg, p.payload_mass_kg, p.tether_density_kg_per_m,
            p.tether_stiffness_EA_N, p.damping_ratio, p.mu_m3_per_s2)
    return (lambda t, y: eq1_rhs(y, *args)), y0, orbits * p.orbit_period_s


def run(make, fun, y0, t_end) -> tuple[int, int, float]:
    start = time.perf_counter()
    solver = make(fun, y0, t_end)
    steps = 0
    while solver.status == "running":
        solver.step()
        solver.dense_output()
        steps += 1
    return steps, solver.nfev, time.perf_counter() - start


VARIANTS = {
    "scipy DOP853": lambda f, y0, t: DOP853(f, 0.0, np.array(y0), t, rtol=RTOL, atol=ATOL),
    "own Dop853": lambda f, y0, t: Dop853(f, 0.0, y0, t, rtol=RTOL, atol=ATOL),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orbits", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    oscillators = (lambda t, y: [y[i + 1] if i % 2 == 0 else -y[i - 1] for i in range(10)],
                   [1.0, 0.0] * 5, 200.0 * math.pi)
    for title, (fun, y0, t_end) in ((f"Eq. (1), row 8, {args.orbits:g} orbits", problem(args.orbits)),
                                    ("ten harmonic oscillators, 100 periods", oscillators)):
        best: dict[str, tuple[int, int, float]] = {}
        for _ in range(args.repeats):
            for name, make in VARIANTS.items():
                result = run(make, fun, y0, t_end)
                if name not in best or result[2] < best[name][2]:
                    best[name] = result
        print(f"{title}, rtol {RTOL:g}, best of {args.repeats}:")
        for name, (steps, nfev, wall) in best.items():
            print(f"  {name:13s} {steps:6d} steps {nfev:7d} evaluations {wall:7.3f} s "
                  f"{wall / steps * 1e6:7.1f} µs/step")
        print(f"  own / scipy wall time: {best['own Dop853'][2] / best['scipy DOP853'][2]:.2f}")


if __name__ == "__main__":
    main()
