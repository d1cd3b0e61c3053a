"""``spacecosim export-ssp``: write a scenario as an SSP 1.0 package for other co-simulation tools."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .run import add_scenario_arguments, load


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export-ssp", help="write a scenario as an SSP 1.0 package (system structure, FMUs, parameters)",
        description="Write SCENARIO as an SSP 1.0 package: SystemStructure.ssd (components with their "
                    "connectors, connections, parameter values, units, default experiment with the step) and "
                    "the FMUs under resources/. See docs/other-tools.md.")
    add_scenario_arguments(parser)
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the .ssp file to write (default: <scenario name>.ssp in the current folder)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..ssp import export_ssp

    scenario = load(args)
    target = args.output or Path(f"{scenario.simulation.name}.ssp")
    check_outputs({"-o": target})
    result = export_ssp(scenario, target)
    print(f"{result.path}: {len(scenario.fmus)} component(s), {len(set(result.resources.values()))} FMU "
          f"resource(s), {len(scenario.connections)} connection(s)")
    for note in result.notes:
        print(f"spacecosim export-ssp: note: {note}", file=sys.stderr)
    return 0
