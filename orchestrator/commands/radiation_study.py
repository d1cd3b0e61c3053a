"""``spacecosim radiation-study``: total mission dose against SPE onset day, EVE 2010 vs EME 2006 (the note's study).

Sweeps ``radiation.spe_onset_day`` over every mission day of each mission through the sweep engine (cases in
case processes, resume by hash), plus one GCR-only run per mission; prints the table, optionally as JSON, and
writes the plot and a per-onset CSV. See docs/radiation-study.md and ``orchestrator.studies.radiation``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from .sweep import add_engine_arguments, execute, print_report, resume_hint

if TYPE_CHECKING:  # the study and the sweep engine are imported by the handler (a light --help)
    from ..sweep.engine import SweepPlan, SweepReport

MISSIONS = ("eve2010", "eme2006")  # orchestrator/studies/radiation.py: MISSIONS
PARAMETER_SETS = ("public", "note-calibrated")  # ... PARAMETER_SETS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "radiation-study", help="SPE onset sweep of the EVE 2010 and EME 2006 missions: plot and table",
        description="Sweep the onset of an August-1972-size SPE over every mission day of each mission (one "
                    "co-simulation per onset, plus a GCR-only run) and report the total mission dose against "
                    "the onset day, the worst onset, the SPE scale factors and the limits exceeded.")
    parser.add_argument("--missions", default="eve2010,eme2006", metavar="LIST",
                        help=f"comma-separated missions (default: eve2010,eme2006; known: {', '.join(MISSIONS)})")
    parser.add_argument("--every-days", type=int, default=1, metavar="N",
                        help="an onset every N mission days (default 1: every day)")
    parser.add_argument("--parameter-set", choices=PARAMETER_SETS, default="public",
                        help="radiation parameters: the public defaults or the set calibrated to the note")
    parser.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                        help="folder for the cases' records and logs (default: logs/radiation-study/)")
    parser.add_argument("--plot", type=Path, default=None, metavar="FILE.png", help="write the plot (PNG)")
    parser.add_argument("--csv", type=Path, default=None, metavar="FILE", help="write one row per onset (CSV)")
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument("--record", action="store_true",
                        help="write an MCAP log per onset case too (0.3 MB (EVE) to 0.5 MB (EME) each, 0.4 GB "
                             "for the whole study; the GCR-only run is always recorded)")
    add_engine_arguments(parser)
    parser.set_defaults(handler=radiation_study_command)


def write_csv(path: Path, rows: list[dict]) -> None:
    from ..studies import radiation as study
    from ..sweep.results import cell

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=study.CSV_COLUMNS)
        writer.writeheader()
        writer.writerows({k: cell(v) for k, v in row.items()} for row in rows)


def radiation_study_command(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..resolver import BuildingResolver
    from ..studies import radiation as study
    from ..sweep.cases import sweep_error

    started = time.perf_counter()
    # written at the end: refused now, before any case runs, when they cannot be
    check_outputs({option: path for option, path in (("--plot", args.plot), ("--csv", args.csv)) if path is not None})
    missions = study.parse_missions(args.missions)
    output_dir = (args.output_dir or Path.cwd() / "logs" / "radiation-study").resolve()
    resolve = BuildingResolver()  # each FMU built (if stale) once for every mission and case
    plans = [study.plan_mission(m, output_dir, args.parameter_set, args.every_days, args.record, resolve)
             for m in missions]
    if args.json:
        args.quiet = True
    log = sys.stderr if args.json else sys.stdout
    reports: list[SweepReport] = []

    def run(plan: SweepPlan) -> SweepReport:
        report = execute(plan, args)
        reports.append(report)
        print_report(report, stream=log)
        if report.interrupted:
            raise KeyboardInterrupt
        return report

    try:
        studies = [study.run_mission(p, run)[0] for p in plans]
    except KeyboardInterrupt:
        if reports:
            print(resume_hint(reports[-1]), file=sys.stderr)
        return 130
    summaries = {s.mission.key: study.summarize(s) for s in studies}
    if not any("worst" in s for s in summaries.values()):
        raise sweep_error(study.problems_of(reports), "radiation study")
    if args.plot is not None:
        study.plot_study(studies, args.plot, args.parameter_set)
    if args.csv is not None:
        write_csv(args.csv, study.csv_rows(studies))
    result = {"parameter_set": args.parameter_set, "every_days": args.every_days, "missions": summaries,
              "comparison": study.compare(summaries), "wall_time_s": time.perf_counter() - started,
              "plot": str(args.plot) if args.plot else None, "csv": str(args.csv) if args.csv else None}
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(study.format_table(summaries, args.parameter_set, args.every_days))
        comparison = result["comparison"]
        if comparison:
            worse, better = (("yes" if comparison[k] else "no") for k in ("eme_worse_for_an_spe", "eve_better_overall"))
            print(f"EME worse for an SPE (larger worst-onset SPE dose): {worse}; "
                  f"EVE better overall (smaller total at the worst onset): {better}")
        for what, path in (("plot", args.plot), ("per-onset table", args.csv)):
            if path is not None:
                print(f"{what}: {path}")
        print(f"radiation study: {result['wall_time_s']:.1f} s")
    failed = study.problems_of(reports)
    if failed:
        print(f"radiation study: {len(failed)} case(s) did not complete; the figures leave them out", file=sys.stderr)
        return 1
    return 0
