"""The ``spacecosim`` command: one console script, one sub-command per module.

Each orchestrator module that offers a sub-command has a ``register(subparsers)`` function that adds its
parser and sets ``handler`` (a function ``args -> exit code``). Physics-side tools register through the
``spacecosim.commands`` entry-point group, loaded here by name so the orchestrator never imports physics.

Start-up is kept short: a command of the orchestrator's own (``spacecosim validate …``) imports only its module,
whose handlers import what their work needs (fmpy, numpy, the MCAP writer); ``spacecosim --help`` imports every
command module (light at import) and reads the entry points, loading none of the tools.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Sequence

# Orchestrator modules with sub-commands, in the order `spacecosim --help` lists them, with the sub-commands each
# registers.
COMMAND_MODULES = {
    "orchestrator.commands.demo": ("demo",),
    "orchestrator.commands.run": ("run", "validate"),
    "orchestrator.commands.build": ("build",),
    "orchestrator.commands.sweep": ("sweep",),
    "orchestrator.commands.sensitivity": ("sensitivity",),
    "orchestrator.commands.table1": ("table1",),
    "orchestrator.commands.target": ("target",),
    "orchestrator.commands.radiation_study": ("radiation-study",),
    "orchestrator.commands.replay": ("replay",),
    "orchestrator.commands.export_ssp": ("export-ssp",),
    "orchestrator.commands.import_ssp": ("import-ssp",),
    "orchestrator.commands.export_fmu": ("export-fmu",),
}
MODULE_OF = {command: module for module, commands in COMMAND_MODULES.items() for command in commands}


# One-line help of the physics-side tools, for `spacecosim --help` (which does not load them).
TOOL_HELP = {
    "flyby-search": "search ballistic Earth-Venus-Earth / Earth-Mars-Earth flyby trajectories",
    "tps-costs": "life-cycle cost of the 13 TPS materials per ft² per flight",
}


def make_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every sub-command; a physics-side tool is loaded only when ``command`` names it, and when
    ``command`` is one of the orchestrator's own, only its module is imported (the parser then knows only the
    sub-commands of that module).

    Loading a tool imports its physics package into this process, where a pythonfmu FMU loaded later would
    find it in ``sys.modules`` and run it instead of the copy bundled in the FMU (docs/architecture.md): so
    ``run``, ``replay drive`` and the others never load one, and ``spacecosim --help`` lists them unloaded.
    """
    parser = argparse.ArgumentParser(
        prog="spacecosim",
        description="FMI co-simulation of spacecraft missions: tether release, radiation, TPS cost.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    if command in MODULE_OF:
        importlib.import_module(MODULE_OF[command]).register(subparsers)
        return parser
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    from importlib import metadata  # the entry points: only when a tool may be named or all are listed

    for entry in sorted(metadata.entry_points(group="spacecosim.commands"), key=lambda e: e.name):
        package = entry.value.split(":")[0].split(".")[0]
        if entry.name != command:
            subparsers.add_parser(entry.name, add_help=False,
                                  help=TOOL_HELP.get(entry.name, f"a tool of {package}"))
            continue
        try:
            entry.load()(subparsers)
        except ImportError as exc:  # a tool whose package is missing must not break the others
            subparsers.add_parser(entry.name, help=f"(unavailable: {exc})")
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    return next((arg for arg in argv if not arg.startswith("-")), None)


def take_interrupts() -> None:
    """A shell starts a background job (``spacecosim sweep … &`` in a script) with SIGINT ignored, and Python
    then installs no handler of its own: give SIGINT its default meaning back (KeyboardInterrupt; ``run``
    installs its own), so that every command stops on SIGINT wherever it was started."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one sub-command; its exit code."""
    take_interrupts()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = make_parser(_command_of(argv))
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    from .errors import SpacecosimError

    try:
        return int(handler(args) or 0)
    except SpacecosimError as exc:
        print(f"spacecosim {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"spacecosim {args.command}: interrupted", file=sys.stderr)
        return 130


def printable_output() -> None:
    """Standard output never fails on a character it cannot encode: a path given as bytes the file system
    encoding cannot decode (Python holds them as lone surrogates) is printed as backslash escapes, as standard
    error already does, instead of ending the command in UnicodeEncodeError (a UTF-8 locale's strict output)."""
    stream = sys.stdout
    if getattr(stream, "errors", None) == "strict" and hasattr(stream, "reconfigure"):
        stream.reconfigure(errors="backslashreplace")


def entry() -> None:
    """The console script: ``main``, then the end of the process (``internals.end_process``: ``os._exit`` once
    the output is flushed when an FMU was loaded; the MCAP log and every FMU were already closed by then)."""
    printable_output()
    code = main()
    from .internals import end_process

    end_process(code)


if __name__ == "__main__":
    entry()
