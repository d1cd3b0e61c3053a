"""``spacecosim export-fmu``: write a scenario as one co-simulation FMU (a container of its FMUs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .run import add_scenario_arguments, load


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export-fmu", help="write a scenario as one co-simulation FMU (a container of its FMUs)",
        description="Pack SCENARIO's FMUs, connections and parameter values into one co-simulation FMU "
                    "(FMU Manipulation Toolbox's container) that exposes the recorded outputs and the inputs no "
                    "connection feeds as <fmu>.<variable>, for hosts that take a single FMU: FMI 3.0 when every "
                    "FMU is (--fmi 3 for the built-in ones), else FMI 2.0. It steps like `spacecosim run --set "
                    "simulation.algorithm=jacobi`. See docs/other-tools.md.")
    add_scenario_arguments(parser)
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the .fmu file to write (default: <scenario name>.fmu in the current folder)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..fmu_export import export_fmu
    from ..outputs import check_outputs

    scenario = load(args)
    target = args.output or Path(f"{scenario.simulation.name}.fmu")
    check_outputs({"-o": target})
    result = export_fmu(scenario, target)
    print(f"{result.path}: FMI {result.fmi_version}.0, {len(scenario.fmus)} embedded FMU(s), "
          f"{len(scenario.connections)} link(s), {len(result.outputs)} output(s), {len(result.inputs)} input(s), "
          f"step {scenario.simulation.step_s:g} s")
    for note in result.notes:
        print(f"spacecosim export-fmu: note: {note}", file=sys.stderr)
    return 0
