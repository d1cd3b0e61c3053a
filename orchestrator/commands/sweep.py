"""``spacecosim sweep``: run many cases of a scenario in parallel, locally or on a Dask cluster.

It stands on the Python API (docs/api.md, "The CLI on the API"): the cases are planned by
``sweep.plan.make_plan`` and run by ``orchestrator.api.sweeps.run_plan``, the two functions
``orchestrator.sweep`` calls; the command line's own are the CSV/grid/random options, the dry run, SIGTERM as
Ctrl-C, the printed report and the exit codes.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the engine and the scenario loader are imported by the handlers (a light --help)
    from ..sweep.engine import Runner, SweepPlan, SweepReport


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every sweep-based command shares: where and how to run, and resume."""
    parser.add_argument("--workers", type=_workers, default=None, metavar="N",
                        help=f"cases run at once on this machine (default: the number of cores, {os.cpu_count()})")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run the cases on this Dask distributed cluster instead of locally")
    parser.add_argument("--force", action="store_true", help="run every case again, even those already done")
    parser.add_argument("--case-timeout", type=_seconds, default=None, metavar="SECONDS",
                        help="wall time a case may take: a case still running then is stopped (its log finished) "
                             "and recorded as 'timed out'; the sweep goes on")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def register(subparsers: argparse._SubParsersAction) -> None:
    sweep = subparsers.add_parser("sweep", help="run many cases of a scenario (CSV, grid or random) in parallel",
                                  description="Run the cases of a scenario in case processes (never this one); write "
                                              "one MCAP log per case and a results table (CSV).")
    sweep.add_argument("scenario", type=Path, help="the base scenario (TOML)")
    sweep.add_argument("--cases", type=Path, default=None, metavar="FILE.csv",
                       help="one case per row, one column per <fmu>.<parameter> (optional 'case' id column)")
    sweep.add_argument("--grid", action="append", default=[], metavar="FMU.PARAM=V1,V2,...",
                       help="values of one parameter; repeatable: the cases are the Cartesian product")
    sweep.add_argument("--random", type=int, default=None, metavar="N",
                       help="N cases drawn from the ranges in the scenario's [sweep.random] table")
    sweep.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    sweep.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a parameter for every case (fmu.parameter=value); repeatable")
    sweep.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                       help="folder for the cases' logs and records (default: logs/<sweep name>/)")
    sweep.add_argument("--results", type=Path, default=None, metavar="FILE.csv",
                       help="the results table (default: DIR/results.csv)")
    sweep.add_argument("--no-record", action="store_true", help="write no MCAP logs (records and table only)")
    sweep.add_argument("--dry-run", action="store_true", help="validate and list the cases, run nothing")
    sweep.add_argument("--checkpoint-every", type=_seconds, default=None, metavar="SECONDS",
                       help="every case stores a checkpoint in its log every SECONDS of simulated time; on resume "
                            "(the same command) a case that did not finish continues from its last checkpoint "
                            "into <case>.resumed-<n>.mcap instead of restarting (needs FMUs that can serialize "
                            "their state)")
    add_engine_arguments(sweep)
    sweep.set_defaults(handler=sweep_command)


def _workers(text: str) -> int:
    """``--workers``: a whole number of processes, at least 1 (as the Python API's ``workers``)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive whole number of processes, got {text!r}")
    return value


def _seconds(text: str) -> float:
    value = float(text)
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _terminate_as_interrupt(signum, frame):  # noqa: ARG001 (signal handler signature)
    raise KeyboardInterrupt


def make_runner(args: argparse.Namespace) -> Runner:
    from ..sweep.engine import make_runner

    return make_runner(args.workers, args.scheduler)


def execute(plan: SweepPlan, args: argparse.Namespace, checkpoint_every_ns: int | None = None) -> SweepReport:
    """Run a plan with the engine options of ``args`` through the Python API's ``run_plan``
    (orchestrator/api/sweeps.py, what ``orchestrator.sweep`` runs through); SIGTERM is handled like Ctrl-C."""
    from ..api.sweeps import run_plan

    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    return run_plan(plan, workers=args.workers, scheduler=args.scheduler, force=args.force,
                    progress=not args.quiet, case_timeout_s=args.case_timeout,
                    checkpoint_every_ns=checkpoint_every_ns)


def print_report(report: SweepReport, stream=None) -> None:
    stream = sys.stdout if stream is None else stream  # the stdout of the call, not of the import
    failed = report.failures
    print(f"sweep {report.name}: {len(report.results)} case(s): {report.ok} ok, {len(failed)} failed, "
          f"{report.skipped} already done, {report.ran} run in {report.wall_time_s:.1f} s ({report.runner})"
          + (f"; {report.resumed} resumed from a checkpoint" if report.resumed else ""), file=stream)
    for case, how in report.retried:
        print(f"  {case}: {how}; retried once", file=stream)
    for r in failed[:20]:
        print(f"  {r.status} {r.case}: {r.error}", file=stream)
    if len(failed) > 20:
        print(f"  … and {len(failed) - 20} more (see the table)", file=stream)
    print(f"  results: {report.results_path}", file=stream)


def resume_hint(report: SweepReport) -> str:
    from ..outcome import Status

    command = shlex.join(["spacecosim", *sys.argv[1:]])
    left = report.count(Status.PENDING, Status.INTERRUPTED)
    return (f"interrupted: {len(report.results) - left} of {len(report.results)} case(s) done, {left} left; "
            f"results so far: {report.results_path}\nresume with: {command}")


def sweep_command(args: argparse.Namespace) -> int:
    from ..compose import parse_override
    from ..resolver import BuildingResolver
    from ..sweep.plan import checkpoint_interval, make_plan

    overrides = dict(parse_override(text) for text in args.overrides)
    plan = make_plan(args.scenario, cases_file=args.cases, grid=args.grid, random_count=args.random, seed=args.seed,
                     overrides=overrides, output_dir=args.output_dir, results_path=args.results,
                     record=not args.no_record, resolve=BuildingResolver())
    every_ns = checkpoint_interval(plan, args.checkpoint_every) if args.checkpoint_every is not None else None
    if args.dry_run:
        print(f"sweep {plan.spec.name}: {len(plan.cases)} valid case(s); logs in {plan.output_dir}")
        for validated in plan.cases:
            values = ", ".join(f"{k}={v!r}" for k, v in validated.case.overrides.items())
            print(f"  {validated.case.id}: {values}")
        return 0
    report = execute(plan, args, every_ns)
    print_report(report)
    if report.interrupted:
        print(resume_hint(report), file=sys.stderr)
        return 130
    return 0 if report.failed == 0 else 1
