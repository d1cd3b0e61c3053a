"""``spacecosim demo``: the three-FMU scenario of the project, with its key results (what ``make demo`` runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..paths import REPO_ROOT
from ..summarytext import print_summary

DEMO_SCENARIO = REPO_ROOT / "scenarios" / "rlv_release_entry.toml"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the demo: tether release, RLV entry, TPS and radiation")
    parser.add_argument("-o", "--output-dir", type=Path, default=None, help="folder for the MCAP log (logs/)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..execution import run_scenario
    from ..outputs import check_outputs
    from ..resolver import BuildingResolver
    from ..scenario import load_scenario

    output_dir = args.output_dir or REPO_ROOT / "logs"
    check_outputs(folders={"--output-dir": output_dir})
    scenario = load_scenario(DEMO_SCENARIO, resolve=BuildingResolver())
    print(f"spacecosim demo: {scenario.simulation.description}")
    print(f"  scenario: {DEMO_SCENARIO.relative_to(REPO_ROOT)} "
          f"({', '.join(f'{n} ({i.model.model_name})' for n, i in scenario.fmus.items())})")
    summary = run_scenario(scenario, output_dir, progress=True)
    print_summary(summary, scenario)
    print("  next: spacecosim replay info " + str(summary.log_path))
    return 0
