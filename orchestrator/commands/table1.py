"""``spacecosim table1``: the 18 cases of Table 1 of the tether note, run through the sweep engine.

The cases are data (``scenarios/table1.csv``: the paper's inputs and results per row and scheme), the base
scenario is ``scenarios/table1_case.toml`` (the tether FMU alone, stopped at the cut). Every case runs in a
case process like any sweep's (``logs/table1/``: one MCAP and record per case, ``results.csv``), so a second run
with nothing changed reuses the results. Printed and written: per row, for each scheme, the paper's value, the
simulated value and the difference for the payload altitude at release, the RLV perigee altitude and the
maximum tension.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from ..errors import SweepError
from ..paths import REPO_ROOT
from .sweep import add_engine_arguments, execute, print_report, resume_hint

if TYPE_CHECKING:  # the sweep engine is imported by the handler (a light --help)
    from ..sweep.cases import Case
    from ..sweep.results import CaseResult

DATA = REPO_ROOT / "scenarios" / "table1.csv"
BASE = REPO_ROOT / "scenarios" / "table1_case.toml"
SCHEMES = ("EA", "EAED")
INPUTS = ("payload_mass_kg", "scheme", "tether_length_km", "start_eccentricity", "predeployment_true_anomaly_deg",
          "release_orbits")


class Quantity(NamedTuple):
    """One compared quantity: the paper's column in table1.csv, the FMU output, how to show it."""

    column: str
    output: str
    label: str
    digits: int


QUANTITIES = (
    Quantity("payload_altitude_km", "tether.payload_release_altitude_km", "payload altitude km", 1),
    Quantity("rlv_altitude_km", "tether.rlv_perigee_altitude_km", "RLV altitude km", 1),
    Quantity("max_tension_N", "tether.max_tension_N", "max tension N", 0),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    table1 = subparsers.add_parser("table1", help="run the 18 cases of Table 1 (tether note) and compare",
                                   description="Run Table 1's cases through the sweep engine and print, row by "
                                               "row, the paper's value, the simulated value and the difference.")
    table1.add_argument("--scheme", choices=("EA", "EAED", "both"), default="both", help="which columns to run")
    table1.add_argument("--csv", type=Path, default=None, metavar="FILE", help="also write the comparison as CSV")
    table1.add_argument("--data", type=Path, default=DATA, help=f"the cases (default: {DATA.relative_to(REPO_ROOT)})")
    table1.add_argument("--scenario", type=Path, default=BASE,
                        help=f"the base scenario (default: {BASE.relative_to(REPO_ROOT)})")
    table1.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                        help="folder for the cases' logs (default: logs/table1/)")
    add_engine_arguments(table1)
    table1.set_defaults(handler=table1_command)


def read_rows(path: Path, schemes: Sequence[str]) -> list[dict[str, str]]:
    """The rows of table1.csv for ``schemes``, as text."""
    try:
        with open(path, newline="") as handle:
            rows = [row for row in csv.DictReader(handle) if row.get("scheme") in schemes]
    except FileNotFoundError:
        raise SweepError(f"{path}: file not found (the Table 1 cases)") from None
    missing = sorted({"row", *INPUTS, *(q.column for q in QUANTITIES)} - set(rows[0] if rows else {}))
    if not rows or missing:
        raise SweepError(f"{path}: expected columns row, {', '.join(INPUTS)} and the paper's results"
                         + (f"; missing: {', '.join(missing)}" if missing else "; no rows"))
    return rows


def case_id(row: Mapping[str, str]) -> str:
    return f"row{row['row']}-{row['scheme']}"


def cases_of(rows: Sequence[Mapping[str, str]], path: Path) -> list[Case]:
    from ..sweep.cases import Case

    cases = []
    for number, row in enumerate(rows, start=1):
        overrides = {f"tether.{k}": (row[k].strip() if k == "scheme" else float(row[k])) for k in INPUTS}
        cases.append(Case(case_id(row), overrides, str(path), f"row {number}"))
    return cases


def _number(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except ValueError:
        return None


def comparison(rows: Sequence[Mapping[str, str]], results: Mapping[str, CaseResult],
               schemes: Sequence[str]) -> list[dict[str, object]]:
    """One dict per Table 1 row: row, payload mass and, per scheme and quantity, paper, sim and diff."""
    table: dict[str, dict[str, object]] = {}
    for row in rows:
        line = table.setdefault(row["row"], {"row": int(row["row"]),
                                             "payload_mass_kg": _number(row["payload_mass_kg"])})
        scheme = row["scheme"]
        result = results.get(case_id(row))
        line[f"{scheme}_status"] = result.status if result is not None else "missing"
        line[f"{scheme}_uncertain"] = row.get("uncertain", "")
        for q in QUANTITIES:
            paper = _number(row[q.column])
            sim = result.outputs.get(q.output) if result is not None and result.ok else None
            sim = float(sim) if isinstance(sim, int | float) else None
            line[f"{scheme}_{q.column}_paper"] = paper
            line[f"{scheme}_{q.column}_sim"] = sim
            line[f"{scheme}_{q.column}_diff"] = sim - paper if sim is not None and paper is not None else None
    for line in table.values():
        for scheme in schemes:
            line.setdefault(f"{scheme}_status", "missing")
    return list(table.values())


def csv_columns(schemes: Sequence[str]) -> list[str]:
    return ["row", "payload_mass_kg", *(f"{s}_{q.column}_{part}" for s in schemes for q in QUANTITIES
                                        for part in ("paper", "sim", "diff"))]


def write_csv(path: Path, lines: Sequence[Mapping[str, object]], schemes: Sequence[str]) -> None:
    from ..sweep.results import cell

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=csv_columns(schemes), extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: cell(v) for k, v in line.items()} for line in lines)


def _fmt(value: object, digits: int, sign: bool = False) -> str:
    if value is None:
        return "—"
    value = round(float(value), digits) + 0.0  # no "-0.0"
    return f"{value:+.{digits}f}" if sign else f"{value:.{digits}f}"


def format_table(lines: Sequence[Mapping[str, object]], schemes: Sequence[str]) -> str:
    """The comparison as text: per scheme and quantity, paper / sim / diff; * marks values uncertain in print."""
    from ..outcome import OK_STATUSES

    width = 7
    group = 3 * width
    out = []
    out.append(" " * 12 + "".join(f" | {s:^{len(QUANTITIES) * (group + 1) - 1}}" for s in schemes))
    out.append(" " * 12 + "".join(" | " + " ".join(f"{q.label:^{group}}" for q in QUANTITIES) for _ in schemes))
    out.append(f"{'row':>3} {'m2 kg':>8}" + "".join(
        " | " + " ".join(f"{'paper':>{width}}{'sim':>{width}}{'diff':>{width}}" for _ in QUANTITIES) for _ in schemes))
    notes = []
    for line in lines:
        text = f"{line['row']:>3} {_fmt(line['payload_mass_kg'], 0):>8}"
        for s in schemes:
            status = line.get(f"{s}_status")
            uncertain = str(line.get(f"{s}_uncertain") or "")
            cells = []
            for q in QUANTITIES:
                mark = "*" if q.column in uncertain else ""
                cells.append(f"{_fmt(line[f'{s}_{q.column}_paper'], q.digits) + mark:>{width}}"
                             f"{_fmt(line[f'{s}_{q.column}_sim'], q.digits):>{width}}"
                             f"{_fmt(line[f'{s}_{q.column}_diff'], q.digits, sign=True):>{width}}")
            text += " | " + " ".join(cells)
            if status not in OK_STATUSES:
                notes.append(f"row {line['row']} {s}: {status}")
        out.append(text)
    out.append("* uncertain in print (see the 'uncertain' column of the data); — no value")
    out += notes
    return "\n".join(out)


def table1_command(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..resolver import BuildingResolver
    from ..sweep.plan import make_plan

    if args.csv is not None:  # written at the end: refused now, before any case runs, when it cannot be
        check_outputs({"--csv": args.csv})
    schemes = SCHEMES if args.scheme == "both" else (args.scheme,)
    rows = read_rows(args.data, schemes)
    output_dir = args.output_dir or Path.cwd() / "logs" / "table1"
    plan = make_plan(args.scenario, cases=cases_of(rows, args.data), output_dir=output_dir,
                     outputs=[q.output for q in QUANTITIES], resolve=BuildingResolver())
    report = execute(plan, args)
    lines = comparison(rows, {r.case: r for r in report.results}, schemes)
    print(format_table(lines, schemes))
    if args.csv is not None:
        write_csv(args.csv, lines, schemes)
        print(f"comparison: {args.csv}")
    print_report(report)
    if report.interrupted:
        print(resume_hint(report), file=sys.stderr)
        return 130
    return 0 if report.failed == 0 else 1
