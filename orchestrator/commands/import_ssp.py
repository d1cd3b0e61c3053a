"""``spacecosim import-ssp``: turn an SSP 1.0 package into an editable scenario (TOML) and its FMUs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-ssp", help="turn an SSP 1.0 package into a scenario file and its FMUs",
        description="Read SYSTEM.ssp (components and their FMUs, connections, parameter bindings inline and in "
                    ".ssv files, DefaultExperiment, libcosim's step annotations) and write it as a scenario that "
                    "`spacecosim run` takes, with the FMUs extracted beside it. What a scenario cannot hold is "
                    "named. `spacecosim run SYSTEM.ssp` runs a package without this step. See docs/other-tools.md.")
    parser.add_argument("package", type=Path,
                        help="the SSP package: an .ssp file, its unzipped folder, or a system structure (.ssd)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the scenario file to write (default: <package name>.toml in the current folder)")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="folder for the package's FMUs (default: <scenario name>_fmus beside the scenario)")
    parser.set_defaults(handler=run)


def _name(package: Path) -> str:
    """The default scenario name of a package: the .ssp's or .ssd's stem, the folder's name (a folder's
    ``SystemStructure.ssd`` is named after its folder)."""
    if package.is_dir() or package.name == "SystemStructure.ssd":
        folder = package if package.is_dir() else package.parent
        return folder.resolve().name or "system"
    return package.stem


def run(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..resolver import BuildingResolver
    from ..scenario import load_scenario
    from ..ssp_import import import_ssp, write_scenario

    target = args.output or Path(f"{_name(args.package)}.toml")
    check_outputs({"-o": target})
    fmu_dir = args.fmu_dir or target.with_name(f"{target.stem}_fmus")
    check_outputs(folders={"--fmu-dir": fmu_dir})
    imported = import_ssp(args.package, fmu_dir)
    write_scenario(imported, target)
    for note in imported.notes:
        print(f"spacecosim import-ssp: note: {note}", file=sys.stderr)
    scenario = load_scenario(target, resolve=BuildingResolver())  # the written file, checked as `run` will
    print(f"{target}: {len(scenario.fmus)} FMU(s) in {fmu_dir}, {len(scenario.connections)} connection(s); "
          f"run it with `spacecosim run {target}`")
    return 0
