"""``spacecosim sensitivity``: a scenario's noise floor, from an ensemble of runs with perturbed Real parameters.

The ensemble is ``orchestrator.studies.sensitivity`` (which parameters, how they are drawn, the spreads); this
module reads the options, prints the spreads as a table and writes them as JSON. Bad input (an option, a
``--vary`` name, the scenario) is one error listing every problem, exit code 2; a member that failed: 1.
See docs/sensitivity.md.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .sweep import _terminate_as_interrupt, add_engine_arguments, make_runner, resume_hint

if TYPE_CHECKING:  # the study, the sweep engine, the scenario are imported by the handler (a light --help)
    from ..errors import Problem
    from ..model import Value
    from ..studies import sensitivity as study

DEFAULT_MEMBERS = 16  # orchestrator/studies/sensitivity.py: DEFAULT_MEMBERS
DEFAULT_RELATIVE = 1e-12  # ... DEFAULT_RELATIVE

STDOUT = "-"
SHOWN_PARAMETERS = 6  # perturbed parameters named on the terminal (all of them in --json)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sensitivity", help="the noise floor of a scenario: spread of its outputs under tiny parameter perturbations",
        description="Run an ensemble of a scenario through the sweep engine: member 0 as given, every other member "
                    "with each Real parameter p set to p·(1 + SIZE·u), u uniform on [-1, 1] from a seeded "
                    "generator; report each summary output's nominal value, min, max, std, max |Δ| and relative "
                    "spread (docs/sensitivity.md).")
    parser.add_argument("scenario", type=Path, help="the scenario (TOML)")
    parser.add_argument("-n", "--members", default=str(DEFAULT_MEMBERS), metavar="N",
                        help=f"runs in the ensemble, member 0 (unperturbed) included (default {DEFAULT_MEMBERS})")
    parser.add_argument("--relative", default=repr(DEFAULT_RELATIVE), metavar="SIZE",
                        help=f"relative size of the perturbation (default {DEFAULT_RELATIVE:g})")
    parser.add_argument("--seed", default="0", metavar="S", help="seed of the perturbations (default 0)")
    parser.add_argument("--vary", action="append", default=[], metavar="FMU.PARAM",
                        help="perturb only this parameter (a name or a pattern such as 'tether.*'); repeatable "
                             "(default: every Real parameter with a finite, non-zero value)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter (fmu.parameter=value) or simulation.key=value for every member "
                             "(the nominal is the overridden value); repeatable")
    parser.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                        help="folder of the members' records, table and logs (default: logs/sensitivity/<name>/)")
    parser.add_argument("--record", action="store_true", help="write an MCAP log per member (default: none)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="write the spreads (and settings, parameters, members' status) as JSON; '-': stdout")
    parser.add_argument("--summary-json", type=Path, default=None, metavar="FILE",
                        help="write every member's summary (values set, status, end time, every output) as JSON")
    add_engine_arguments(parser)
    parser.set_defaults(handler=sensitivity_command)


# ----------------------------------------------------------------------------------------------- the table


def _number(value: float | None, spec: str = ".3g", sign: bool = False) -> str:
    if value is None:
        return "—"
    return format(value, ("+" if sign else "") + spec)


def _nominal(value: Value | None) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.12g}"
    from ..errors import show

    return show(value) if isinstance(value, str) else str(value)


def spread_line(item: study.Spread, members: int) -> str:
    """The columns of one output after its name and unit: nominal, then the spread (or how the values agree)."""
    nominal = _nominal(item.nominal)
    if item.members == 0:
        return f"{nominal:>18}  no member gave a value"
    if item.identical:
        return f"{nominal:>18}  identical in all {item.members}" + (
            f" (of {members})" if item.members != members else "")
    if item.kind == "value":
        values = ", ".join(f"{_nominal(v)} ×{n}" for v, n in item.values)
        return f"{nominal:>18}  differs: {values}"
    if item.nonfinite:
        return f"{nominal:>18}  {item.nonfinite} non-finite value(s): no spread"
    low = item.min - item.nominal if item.max_abs_delta is not None else None
    high = item.max - item.nominal if item.max_abs_delta is not None else None
    return (f"{nominal:>18}  {_number(low, sign=True):>10} {_number(high, sign=True):>10} {_number(item.std):>10} "
            f"{_number(item.relative_spread):>10} {_number(item.amplification):>10}")


def format_table(result: study.SensitivityResult) -> str:
    """The spreads as text: one line per output, the run's end time, steps and status last."""
    width = max([len(s.key) for s in result.spreads] + [6])
    unit_width = max([len(s.unit) for s in result.spreads] + [4])
    members = len(result.members)
    header = (f"{'output':<{width}}  {'unit':<{unit_width}}  {'nominal':>18}  {'min−nom':>10} {'max−nom':>10} "
              f"{'std':>10} {'rel.spread':>10} {'÷SIZE':>10}")
    lines = [header, "-" * len(header)]
    lines += [f"{s.key:<{width}}  {s.unit:<{unit_width}}  {spread_line(s, members)}" for s in result.spreads]
    return "\n".join(lines)


def heading(result: study.SensitivityResult) -> str:
    names = [p.key for p in result.parameters]
    shown = ", ".join(names[:SHOWN_PARAMETERS]) + (f", … ({len(names) - SHOWN_PARAMETERS} more: see --json)"
                                                    if len(names) > SHOWN_PARAMETERS else "")
    return (f"sensitivity {result.scenario}: {len(result.members)} members (member 0 nominal), relative size "
            f"{result.relative:g}, seed {result.seed}; {len(names)} parameter(s) perturbed: {shown}")


def report_line(result: study.SensitivityResult) -> str:
    report = result.report
    return (f"sensitivity {result.scenario}: {len(report.results)} member(s): {report.ok} ok, {report.failed} failed, "
            f"{report.skipped} already done, {report.ran} run in {report.wall_time_s:.1f} s ({report.runner})")


# ----------------------------------------------------------------------------------------------- options


def parse_overrides(texts: Sequence[str], problems: list[Problem]) -> dict[str, Value]:
    from ..compose import parse_override
    from ..errors import ScenarioError

    overrides: dict[str, Value] = {}
    for text in texts:
        try:
            key, value = parse_override(text)
        except ScenarioError as exc:
            problems.extend(exc.problems)
            continue
        overrides[key] = value
    return overrides


def check_output_file(path: Path | None, option: str, problems: list[Problem]) -> None:
    """A file the command writes at the end: refused now if it cannot be written (a folder, under a file, …:
    ``outputs.file_problem``), as nothing would be written then."""
    from ..compose import COMMAND_LINE
    from ..errors import Problem
    from ..outputs import file_problem

    if path is None or str(path) == STDOUT:
        return
    why = file_problem(path)
    if why is not None:
        problems.append(Problem(COMMAND_LINE, option, why))


def write_json(path: Path, data: object) -> None:
    text = json.dumps(data, indent=2, default=str) + "\n"
    if str(path) == STDOUT:
        sys.stdout.write(text)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.with_name(path.name + ".tmp")
    staged.write_text(text)
    os.replace(staged, path)


def sensitivity_command(args: argparse.Namespace) -> int:
    from ..compose import COMMAND_LINE
    from ..errors import Problem, SweepError
    from ..resolver import BuildingResolver
    from ..studies import sensitivity as study

    problems: list[Problem] = []
    overrides = parse_overrides(args.overrides, problems)
    check_output_file(args.json, "--json", problems)
    check_output_file(args.summary_json, "--summary-json", problems)
    if args.summary_json is not None and str(args.summary_json) == STDOUT:
        problems.append(Problem(COMMAND_LINE, "--summary-json", "takes a file name ('-' is for --json only)"))
    try:
        plan = study.plan_sensitivity(args.scenario, members=args.members, relative=args.relative, seed=args.seed,
                                      vary=args.vary, overrides=overrides, output_dir=args.output_dir,
                                      record=args.record, resolve=BuildingResolver(), problems=problems)
    except SweepError as exc:  # bad input: every problem at once, nothing ran
        print(f"spacecosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    to_stdout = args.json is not None and str(args.json) == STDOUT
    result = study.run_sensitivity(plan, make_runner(args), force=args.force, progress=not args.quiet,
                                   case_timeout_s=args.case_timeout)
    log = sys.stderr if to_stdout else sys.stdout
    print(report_line(result), file=log)
    for r in result.failures[:20]:
        print(f"  {r.status} {r.case}: {r.error}", file=log)
    if result.interrupted:
        print(resume_hint(result.report), file=sys.stderr)
        return 130
    try:
        if args.json is not None:
            write_json(args.json, result.to_dict())
        if args.summary_json is not None:
            write_json(args.summary_json, {"scenario": result.scenario, "relative": result.relative,
                                           "seed": result.seed, "members": result.member_summaries()})
    except OSError as exc:
        print(f"spacecosim {args.command}: error: cannot write the JSON: {exc}", file=sys.stderr)
        return 1
    if not to_stdout:
        print(heading(result))
        print(format_table(result))
        print(f"  records: {plan.sweep.output_dir} (members: {plan.sweep.results_path.name})")
    return 0 if not result.failures else 1
