"""Benchmark of the sweep engine (run by hand: ``.venv/bin/python bench/bench_sweep.py``; not a test).

1. Table 1's 18 cases (scenarios/table1_case.toml + table1.csv) with 1 and with 2 local workers, side by side in
   one run (fresh output folders, so nothing is skipped); speed-up = wall(1) / wall(2). Aim: ≥ 1.8×.
2. Scheduling overhead per case: N trivial cases (the linear test FMU, one step, no log) run with 1 worker;
   overhead = (sweep wall time − Σ run time of the cases) / N, locally and on a Dask LocalCluster (1 worker
   process, 1 thread). Aim: < 0.5 s.
3. ``--eve2010 N`` (only this part): a sweep of N cases of scenarios/eve2010.toml (one SPE onset day each, with
   their logs) with 2 local workers, in a fresh process each time (its fork server starts with it, as in
   ``spacecosim sweep``), beside standalone ``spacecosim run`` of the scenario: the sweep's wall time against
   N × the run's stepping time ÷ workers (aim ≤ 1.2×), and the cases' own set-up time (aim < 0.1 s after the
   first case of each worker), medians of ``--repeat`` interleaved rounds.

The fork server is warmed up first (its one-off start, about 0.5 s with its preloads, is not a per-case cost).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from orchestrator.build import FmuSource, build_fmu  # noqa: E402
from orchestrator.commands.table1 import BASE, DATA, QUANTITIES, cases_of, read_rows  # noqa: E402
from orchestrator.sweep.engine import DaskRunner, LocalRunner, SweepReport, run_sweep  # noqa: E402
from orchestrator.sweep.plan import make_plan  # noqa: E402

TRIVIAL = """\
[simulation]
name = "trivial"
stop = 0.01
step = 0.01
[fmus.lin]
fmu = "{fmu}"
"""


def sweep(plan_args: dict, runner) -> SweepReport:
    plan = make_plan(**plan_args)
    report = run_sweep(plan, runner, force=True, progress=False)
    bad = [r for r in report.results if not r.ok]
    if bad:
        raise SystemExit(f"{len(bad)} case(s) failed, e.g. {bad[0].case}: {bad[0].error}")
    return report


def table1(folder: Path, workers: int) -> SweepReport:
    rows = read_rows(DATA, ("EA", "EAED"))
    return sweep({"scenario_path": BASE, "cases": cases_of(rows, DATA), "output_dir": folder / f"t1-{workers}w",
                  "outputs": [q.output for q in QUANTITIES]}, LocalRunner(workers))


def overhead(folder: Path, scenario: Path, count: int, runner, tag: str) -> tuple[float, float, float]:
    report = sweep({"scenario_path": scenario, "grid": [f"lin.x0={','.join(str(i) for i in range(count))}"],
                    "output_dir": folder / f"trivial-{tag}", "record": False}, runner)
    run = sum(r.run_time_s for r in report.results)
    per_case_wall = sum(r.wall_time_s - r.run_time_s for r in report.results) / count
    return report.wall_time_s, (report.wall_time_s - run) / count, per_case_wall


EVE2010 = REPO / "scenarios" / "eve2010.toml"
SWEEP_ONE = """
import json, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, {repo!r})
from orchestrator.sweep.engine import LocalRunner, run_sweep
from orchestrator.sweep.plan import make_plan
with tempfile.TemporaryDirectory() as folder:
    started = time.perf_counter()
    plan = make_plan(Path({scenario!r}), grid=["radiation.spe_onset_day=" + ",".join(str(60 + d) for d in range({n}))],
                     output_dir=Path(folder))
    report = run_sweep(plan, LocalRunner({workers}), force=True, progress=False)
    wall = time.perf_counter() - started
    assert all(r.ok for r in report.results), [r.error for r in report.results if not r.ok]
    print(json.dumps({{"wall_s": wall, "sweep_s": report.wall_time_s,
                       "setup_s": [getattr(r, "setup_time_s", None) for r in report.results],
                       "run_s": [r.run_time_s for r in report.results]}}))
"""


def eve2010(count: int, repeat: int, workers: int = 2) -> None:
    """Part 3: the sweep of ``count`` eve2010 cases against the scenario's own stepping time (module docstring)."""
    import json
    import statistics
    import subprocess

    sweeps, stepping, loads = [], [], []
    for _ in range(repeat):
        loads.append(os.getloadavg()[0])
        with tempfile.TemporaryDirectory() as folder:
            summary = Path(folder) / "summary.json"
            done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(EVE2010), "-o", folder, "-q",
                                   "--summary-json", str(summary)], cwd=REPO, capture_output=True, text=True)
            if done.returncode:
                raise SystemExit(done.stderr)
            stepping.append(json.loads(summary.read_text())["statistics"]["stepping_time_s"])
        loads.append(os.getloadavg()[0])
        code = SWEEP_ONE.format(repo=str(REPO), scenario=str(EVE2010), n=count, workers=workers)
        done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
        if done.returncode:
            raise SystemExit(done.stderr)
        sweeps.append(json.loads(done.stdout.splitlines()[-1]))
    step = statistics.median(stepping)
    walls = [s["wall_s"] for s in sweeps]
    ideal = count * step / workers
    print(f"eve2010: {count} cases, {workers} workers, {repeat} rounds, load average {min(loads):.1f}–{max(loads):.1f}")
    print(f"  standalone run: stepping {step:.3f} s (median; {min(stepping):.3f}–{max(stepping):.3f})")
    print(f"  sweep wall {statistics.median(walls):.2f} s (median; {min(walls):.2f}–{max(walls):.2f}); "
          f"{count} × stepping ÷ {workers} = {ideal:.2f} s: **{statistics.median(walls) / ideal:.2f}×**")
    for s in sweeps:
        later = [x for x in s["setup_s"][workers:] if x is not None]  # the first case of each worker slot aside
        in_case = [r - (x or 0.0) for r, x in zip(s["run_s"], s["setup_s"], strict=True)]
        if later:
            # against the cases' own stepping in the sweep (the runs side by side on the workers, warm): what is
            # left is the sweep's own cost (the fork server's start, set-ups, hand-overs)
            own = sum(in_case) / workers
            print(f"  a round: cases' set-up median {statistics.median(later):.3f} s (after the first), "
                  f"stepping in the sweep median {statistics.median(in_case):.3f} s, mean "
                  f"{statistics.fmean(in_case):.3f} s; wall {s['wall_s']:.2f} s against its cases' stepping ÷ "
                  f"{workers}, {own:.2f} s: {s['wall_s'] / own:.2f}×")
        else:
            print(f"  a round: cases' run median {statistics.median(s['run_s']):.3f} s (set-up not reported)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trivial", type=int, default=40, help="trivial cases for the overhead (default 40)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask overhead measurement")
    parser.add_argument("--eve2010", type=int, default=None, metavar="N", help="only part 3, with N cases")
    parser.add_argument("--repeat", type=int, default=3, help="rounds of part 3 (default 3)")
    args = parser.parse_args()
    if args.eve2010:
        eve2010(args.eve2010, args.repeat)
        return
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        folder = Path(tmp)
        lin = build_fmu(FmuSource("sc_test_linear", REPO / "tests/fixtures/fmus/sc_test_linear.py", ()),
                        target=folder / "lin.fmu").path
        scenario = folder / "trivial.toml"
        scenario.write_text(TRIVIAL.format(fmu=lin))
        overhead(folder, scenario, 2, LocalRunner(1), "warm")  # start the fork server

        one = table1(folder, 1)
        two = table1(folder, 2)
        sum_one, sum_two = (sum(r.run_time_s for r in rep.results) for rep in (one, two))
        longest = max(r.run_time_s for r in two.results)
        longest_one = max(r.run_time_s for r in one.results)
        per_case_one = (one.wall_time_s - sum_one) / len(one.results)
        print(f"Table 1, 18 cases: 1 worker {one.wall_time_s:.2f} s, 2 workers {two.wall_time_s:.2f} s, "
              f"speed-up {one.wall_time_s / two.wall_time_s:.2f}x")
        print(f"  Σ run time of the cases: {sum_one:.2f} s with 1 worker, {sum_two:.2f} s with 2 (the same work: "
              f"a rise is CPU contention); ideal 2-worker wall max(Σ/2, longest case) = "
              f"{max(sum_two / 2, longest):.2f} s")
        print(f"  predicted on an idle machine from the 1-worker case times: wall(1) / (max(Σ/2, longest) + "
              f"overhead) = {one.wall_time_s / (max(sum_one / 2, longest_one) + per_case_one * 9):.2f}x")

        print(f"  load average now {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        wall, per_case, per_case_process = overhead(folder, scenario, args.trivial, LocalRunner(1), "local")
        print(f"overhead, local: {args.trivial} trivial cases in {wall:.2f} s with 1 worker: "
              f"{per_case * 1e3:.1f} ms per case beyond its run "
              f"({per_case_process * 1e3:.1f} ms of it from process start to result)")
        if not args.no_dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
                overhead(folder, scenario, 2, DaskRunner(cluster.scheduler_address), "dask-warm")
                started = time.perf_counter()
                wall, per_case, per_case_process = overhead(folder, scenario, args.trivial,
                                                            DaskRunner(cluster.scheduler_address), "dask")
                print(f"overhead, Dask LocalCluster (1 worker, 1 thread): {args.trivial} trivial cases in "
                      f"{wall:.2f} s: {per_case * 1e3:.1f} ms per case beyond its run "
                      f"({per_case_process * 1e3:.1f} ms of it in the worker's case process; "
                      f"connect and all {time.perf_counter() - started:.2f} s)")


if __name__ == "__main__":
    main()
