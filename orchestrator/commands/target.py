"""``spacecosim target``: vary scenario parameters until the run's outputs reach goals (docs/targeting.md)."""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
from pathlib import Path

from .sweep import _terminate_as_interrupt, add_engine_arguments

# orchestrator/targeting/spec.py's defaults, named here so that --help imports no solver nor the sweep engine
DEFAULT_RELATIVE_TOLERANCE = 1e-6
DEFAULT_SCAN_POINTS = 9
DEFAULT_MAX_ITERATIONS = 50
DEFAULT_DIFF_STEP = 1e-4
METHODS = ("auto", "bracket", "dogbox", "trf")


def register(subparsers: argparse._SubParsersAction) -> None:
    target = subparsers.add_parser(
        "target", help="vary parameters until outputs reach goals (bracketing, differential corrector)",
        description="Vary FMU parameters within bounds until the run's outputs (their values at the end of the "
                    "run) reach the goals. One variable and one goal: a scan of the bounds, then Brent's method "
                    "in each sign change; otherwise a bounded differential corrector (scipy least_squares; least "
                    "squares when there are more goals than variables). The runs go through the sweep engine, "
                    "are cached by case hash (a rerun resumes) and the solution's run is recorded.")
    target.add_argument("scenario", type=Path, help="the scenario (TOML)")
    target.add_argument("--vary", action="append", default=[], metavar="NAME=LOW:HIGH[:START]",
                        help="a Real FMU parameter, its bounds and its start (default: the middle); repeatable")
    target.add_argument("--achieve", action="append", default=[], metavar="OUTPUT=VALUE[:TOL]",
                        help="a numeric FMU output, its goal at the end of the run and the tolerance (default "
                             f"{DEFAULT_RELATIVE_TOLERANCE:g}·max(1, |VALUE|), in the output's unit); repeatable")
    target.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter (fmu.parameter=value) or simulation.key=value; repeatable")
    target.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                        help="FMI version of the built-in FMUs the scenario names (as for run)")
    target.add_argument("--method", choices=METHODS, default="auto",
                        help="auto (default): bracket for one variable and one goal, dogbox otherwise; dogbox and "
                             "trf are scipy least_squares' bounded trust-region methods")
    target.add_argument("--scan", dest="scan_points", type=int, default=DEFAULT_SCAN_POINTS, metavar="N",
                        help=f"points of the bracketing scan, bounds included (default {DEFAULT_SCAN_POINTS})")
    target.add_argument("--max-iterations", type=int, default=DEFAULT_MAX_ITERATIONS, metavar="N",
                        help=f"Brent steps per bracket, corrector iterations (default {DEFAULT_MAX_ITERATIONS})")
    target.add_argument("--diff-step", type=float, default=DEFAULT_DIFF_STEP, metavar="FRACTION",
                        help="the corrector's finite-difference step, as a fraction of each variable's bounds "
                             f"(default {DEFAULT_DIFF_STEP:g})")
    target.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                        help="folder for the runs' records and logs (DIR/runs/) and the evaluations table "
                             "(default: logs/target-<scenario name>/)")
    target.add_argument("--evaluations", type=Path, default=None, metavar="FILE.csv",
                        help="the table of every evaluation (default: DIR/evaluations.csv)")
    target.add_argument("--no-record", action="store_true", help="write no MCAP logs (records and tables only)")
    target.add_argument("--summary-json", type=Path, default=None, metavar="FILE",
                        help="write the result (solution, goals, iterations, runs, status) as JSON")
    add_engine_arguments(target)
    target.set_defaults(handler=target_command)


def _number(value: float | None) -> str:
    """Five significant digits: what a user reads (--summary-json and the evaluations table have every digit)."""
    return "no value" if value is None else f"{value:#.5g}"


def print_result(result, stream=None) -> None:
    """The result as a user reads it: status and why, the solution (or the closest point), the runs."""
    stream = sys.stdout if stream is None else stream  # the stdout of the call, not of the import
    print(f"{result.scenario}: {result.status} — {result.message}", file=stream)
    print(f"  method: {result.method}", file=stream)
    solution = result.solution
    if solution is not None:
        print(f"  {'solution' if result.converged else 'closest point'} (evaluation {solution.number}):",
              file=stream)
        bound = result.on_bound()
        for v in result.vary:
            side = f", on its {bound[v.name]} bound" if v.name in bound else ""
            print(f"    {v.name} = {_number(solution.variables[v.name])}   (bounds {v.low:.6g} … {v.high:.6g}"
                  f"{side})", file=stream)
        for a in result.achieve:
            scaled = solution.scaled_residuals.get(a.output)
            residual = solution.residuals.get(a.output)
            met = ("met" if scaled is not None and abs(scaled) <= 1.0 else
                   "no value" if residual is None else f"not met, off by {residual:+.3g}")
            print(f"    {a.output} = {_number(solution.outputs.get(a.output))}   (goal {a.goal:.10g} ± {a.tol:.3g}: "
                  f"{met})", file=stream)
    if len(result.roots) > 1 or any(r.status != "converged" for r in result.roots):
        print(f"  roots ({len(result.roots)} found in the scan):", file=stream)
        name = result.vary[0].name
        for i, root in enumerate(result.roots, start=1):
            mark = "  ← the solution" if root.evaluation is solution and solution is not None else ""
            text = "" if root.status == "converged" else f": {root.message}"
            print(f"    {i}. {name} = {_number(root.value)}  {root.status}{text}{mark}", file=stream)
    print(f"  runs: {result.runs} evaluation(s) of this problem; {result.runs_run} run, {result.runs_cached} from "
          f"the cache, in {result.wall_time_s:.1f} s ({result.runner})", file=stream)
    print(f"  evaluations: {result.evaluations_csv}", file=stream)
    if solution is not None and solution.log:
        print(f"  log of the {'solution' if result.converged else 'closest point'}: {solution.log}", file=stream)


def target_command(args: argparse.Namespace) -> int:
    from ..compose import parse_override
    from ..resolver import BuildingResolver
    from ..targeting import TargetStatus, check_writable, target

    overrides = dict(parse_override(text) for text in args.overrides)
    given = {"-o": args.output_dir / "runs" if args.output_dir else None, "--evaluations": args.evaluations,
             "--summary-json": args.summary_json}
    check_writable({option: path for option, path in given.items() if path is not None})
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    result = target(args.scenario, args.vary, args.achieve, overrides=overrides, method=args.method,
                    scan_points=args.scan_points, max_iterations=args.max_iterations, diff_step=args.diff_step,
                    output_dir=args.output_dir, evaluations_csv=args.evaluations, record=not args.no_record,
                    workers=args.workers, scheduler=args.scheduler, force=args.force,
                    case_timeout_s=args.case_timeout, progress=not args.quiet, resolve=BuildingResolver(args.fmi))
    if args.summary_json is not None:
        args.summary_json.parent.mkdir(parents=True, exist_ok=True)
        args.summary_json.write_text(json.dumps(result.to_dict(), indent=2, default=str) + "\n")
    print_result(result)
    if result.status == TargetStatus.INTERRUPTED:
        print(f"spacecosim target: interrupted; the runs done are kept in {result.output_dir}/runs\nresume with: "
              f"{shlex.join(['spacecosim', *sys.argv[1:]])}", file=sys.stderr)
        return 130
    return 0 if result.status.success else 1
