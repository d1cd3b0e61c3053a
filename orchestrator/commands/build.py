"""``spacecosim build``: package every built-in FMU (only those whose sources changed)."""

from __future__ import annotations

import argparse

FMI_CHOICES = {"2": (2,), "3": (3,), "both": (2, 3)}  # orchestrator/build.py: FMI_VERSIONS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("build", help="build the built-in FMUs into build/fmus/ (FMI 3.0: build/fmus/fmi3/)")
    parser.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    parser.add_argument("--fmi", choices=list(FMI_CHOICES), default="2",
                        help="FMI version of the builds: 2 (default: what scenarios name by 'tps'), 3 (pythonfmu3; "
                             "a scenario names one by 'tps@fmi3') or both")
    parser.add_argument("--force", action="store_true", help="rebuild even when the sources did not change")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..build import build_all

    for result in build_all(args.names or None, force=args.force, fmi=FMI_CHOICES[args.fmi]):
        print(f"{result.name:10s} {'built' if result.rebuilt else 'up to date':10s} {result.path}")
    return 0
