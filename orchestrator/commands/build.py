"""``spacecosim build``: package every built-in FMU (only those whose sources changed), and fill numba's cache for
the helio FMU's solver once per environment (``packaging.warm_numba_cache``)."""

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
    import time

    from ..build import build_all
    from ..packaging import warm_numba_cache

    for result in build_all(args.names or None, force=args.force, fmi=FMI_CHOICES[args.fmi]):
        print(f"{result.name:10s} {'built' if result.rebuilt else 'up to date':10s} {result.path}")
        started = time.monotonic()
        warmed = warm_numba_cache(result.path)  # once per environment: numba's cache for the FMU's first runs
        if warmed:
            print(f"{'':10s} {'warmed':10s} numba's cache for {', '.join(warmed)}, compiled once for this machine "
                  f"({time.monotonic() - started:.1f} s)")
    return 0
