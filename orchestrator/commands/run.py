"""``spacecosim run`` and ``spacecosim validate``: run a scenario (or only check it).

``run`` stands on the Python API (docs/api.md, "The CLI on the API"): it loads through ``sources.load_source``
and runs through ``orchestrator.api.runs.execute``, the two functions ``orchestrator.run`` calls; what is its
own is the command line: ``--set`` text, the output-path and checkpoint checks, the printed summary, the exit
codes.

``validate`` imports neither fmpy nor numpy (nor the MCAP writer): the run's modules are imported by
``run_command`` only, so that ``spacecosim validate`` of built-in FMUs answers in a tenth of a second.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..summarytext import print_summary

if TYPE_CHECKING:  # what a command needs is imported by its handler (a light --help, a fast validate)
    from ..checkpoint import Checkpoint
    from ..model import Scenario
    from ..outcome import RunSummary

EXIT_WRITE_ERROR = 74  # sysexits.h EX_IOERR: the log or the summary could not be written during the run


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", type=Path,
                        help="scenario file (TOML), or an SSP 1.0 package: .ssp, its unzipped folder, or a .ssd")
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                        help="FMI version of the built-in FMUs the scenario names ('tps'): 2 (default) or 3, their "
                             "pythonfmu3 builds ('tps@fmi3' and 'tps@fmi2' name one version in the scenario)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter (fmu.parameter=value) or simulation.key=value; repeatable")


def add_output_arguments(parser: argparse.ArgumentParser, checked_only: bool = False) -> None:
    """``-o``, ``--log`` / ``--no-record``, ``--summary-json`` and ``--overwrite`` (``validate`` checks them)."""
    check = " (checked as `run` would write it)" if checked_only else ""
    parser.add_argument("-o", "--output-dir", type=Path, default=None,
                        help=f"folder for the MCAP log (default: logs/){check}")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--log", type=Path, default=None,
                       help=f"exact path of the MCAP log; an existing file only with --overwrite{check}")
    where.add_argument("--no-record", action="store_true", help="do not write an MCAP log")
    parser.add_argument("--summary-json", type=Path, default=None, help=f"write the run summary as JSON{check}")
    parser.add_argument("--overwrite", action="store_true",
                        help="let --log replace an existing file (never one another run is writing, nor the log "
                             "being resumed from), and --summary-json a file that is not a run summary")


def register(subparsers: argparse._SubParsersAction) -> None:
    run = subparsers.add_parser("run", help="run a scenario co-simulation and record it to MCAP")
    add_scenario_arguments(run)
    add_output_arguments(run)
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar, only errors")
    run.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                     help="store a checkpoint of every FMU and the master in the log every SECONDS of simulated time")
    run.add_argument("--resume", type=Path, default=None, metavar="LOG",
                     help="continue from the last checkpoint in LOG (same scenario and --set) into a new log")
    run.set_defaults(handler=run_command)

    validate = subparsers.add_parser("validate", help="check a scenario (and the output paths given) without "
                                                      "running it")
    add_scenario_arguments(validate)
    add_output_arguments(validate, checked_only=True)
    validate.set_defaults(handler=validate_command, resume=None)


def load(args: argparse.Namespace) -> Scenario:
    """The scenario of ``args`` with its ``--set`` overrides, its built-in FMUs built if stale; an SSP package
    (``.ssp``, its unzipped folder, or a bare ``.ssd``) is imported first, its notes on stderr; a folder without a
    system structure, or an FMU, is refused in one line (``InputKindError``): ``sources.load_source``, which
    ``orchestrator.run`` loads through too."""
    from ..compose import parse_override
    from ..sources import load_source

    overrides = dict(parse_override(text) for text in args.overrides)
    return load_source(args.scenario, overrides, fmi=args.fmi,
                       note=lambda note: print(f"spacecosim {args.command}: note: {note}", file=sys.stderr))


def write_summary_json(path: Path | None, summary: RunSummary) -> bool:
    """Write the summary (atomically: a reader never sees half of it); on stderr, with why, when its path
    cannot be written. False then."""
    if path is None:
        return True
    text = json.dumps(summary.to_dict(), indent=2, default=str) + "\n"
    staged = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if path.exists() and not path.is_file():  # /dev/stdout, a FIFO: written to, never replaced
            with open(path, "w") as sink:
                sink.write(text)
            return True
        path.parent.mkdir(parents=True, exist_ok=True)
        staged.write_text(text)
        os.replace(staged, path)
        return True
    except OSError as exc:
        with contextlib.suppress(OSError):
            staged.unlink(missing_ok=True)
        from ..logfile import os_error_text

        print(f"spacecosim run: cannot write the summary to {path}: {os_error_text(exc)}; here it is:\n{text}",
              end="", file=sys.stderr)
        return False


def check_outputs(args: argparse.Namespace, default_log: bool = True) -> Scenario:
    """The scenario of ``args``, with its output paths checked (orchestrator/outputs.py; the folder of the
    default log too unless ``default_log`` is false and no ``-o`` is given): one ``ScenarioError`` lists the
    problems of both."""
    from ..errors import ScenarioError
    from ..outputs import run_output_problems

    try:
        scenario, problems = load(args), []
    except ScenarioError as exc:
        scenario, problems = None, exc.problems
    inputs = list(scenario.sources) if scenario is not None else [args.scenario]
    record = not args.no_record and (default_log or args.log is not None or args.output_dir is not None)
    outputs = run_output_problems(log=args.log, output_dir=args.output_dir, record=record,
                                  summary_json=args.summary_json, overwrite=args.overwrite, resume=args.resume,
                                  inputs=inputs)
    if problems or outputs:
        raise ScenarioError([*problems, *outputs], "scenario" if not outputs else
                            "scenario and its outputs" if problems else "command's outputs")
    return scenario


def run_command(args: argparse.Namespace) -> int:
    """The scenario loaded and checked here (``check_outputs``, ``checkpoint_options``), run by the Python
    API's ``execute`` (orchestrator/api/runs.py), what ``orchestrator.run`` runs through too."""
    from ..api.runs import AUTO, execute
    from ..errors import LogWriteError, RunFailed, RunInterrupted

    scenario = check_outputs(args)
    every_ns, resume = checkpoint_options(args, scenario)
    try:
        summary = execute(scenario, log=None if args.no_record else AUTO if args.log is None else args.log,
                          output_dir=args.output_dir, progress=not args.quiet, overwrite=args.overwrite,
                          checkpoint_every_ns=every_ns, resume=resume).summary
    except RunFailed as exc:
        written = write_summary_json(args.summary_json, exc.summary)
        if isinstance(exc.error, LogWriteError):
            print(f"spacecosim run: {scenario.simulation.name} failed. {exc}", file=sys.stderr)
            return EXIT_WRITE_ERROR
        kept = f" The log is complete and readable: {exc.summary.log_path}" if exc.summary.log_path else ""
        print(f"spacecosim run: {scenario.simulation.name} failed. {exc}{kept}", file=sys.stderr)
        return 1 if written else EXIT_WRITE_ERROR
    except RunInterrupted as exc:
        write_summary_json(args.summary_json, exc.summary)
        print(f"spacecosim run: {exc}", file=sys.stderr)
        return 130
    written = write_summary_json(args.summary_json, summary)
    print_warnings(summary)
    if not args.quiet:
        print_summary(summary, scenario)
    return 0 if written else EXIT_WRITE_ERROR


def checkpoint_options(args: argparse.Namespace, scenario: Scenario) -> tuple[int | None, Checkpoint | None]:
    """``--checkpoint-every`` in ns and the checkpoint of ``--resume``, checked before anything runs."""
    from ..checkpoint import find_checkpoint, require_serializable, scenario_digest
    from ..errors import CheckpointError

    every_ns = None
    if args.checkpoint_every is not None:
        if not 0 < args.checkpoint_every < math.inf:
            raise CheckpointError(f"--checkpoint-every takes a positive number of seconds, not {args.checkpoint_every}")
        if args.no_record:
            raise CheckpointError("--checkpoint-every writes into the log: it cannot go with --no-record")
        every_ns = max(1, round(args.checkpoint_every * 1e9))
    resume = None
    if args.resume is not None:
        resume, damaged = find_checkpoint(args.resume)
        for note in damaged:
            print(f"spacecosim run: note: {note}", file=sys.stderr)
    if every_ns is not None or resume is not None:
        require_serializable(scenario)
    if resume is not None and resume.scenario_digest != scenario_digest(scenario):
        raise CheckpointError(f"{args.resume}: its checkpoint is of another scenario (file, --set or FMUs differ)")
    return every_ns, resume


def print_warnings(summary: RunSummary, most: int = 10) -> None:
    """The run's warnings on stderr (also with -q): the first ``most`` of them."""
    for warning in summary.warnings[:most]:
        print(f"spacecosim run: warning: {warning}", file=sys.stderr)
    if len(summary.warnings) > most:
        print(f"spacecosim run: … and {len(summary.warnings) - most} more warnings (see the log's /events)",
              file=sys.stderr)


def validate_command(args: argparse.Namespace) -> int:
    from ..hosting import scenario_hosting

    scenario = check_outputs(args, default_log=False)
    sim = scenario.simulation
    stop = f"{sim.stop_ns / 1e9:g} s" if sim.stop_ns is not None else "none"
    print(f"{args.scenario}: valid — {len(scenario.fmus)} FMU(s), {len(scenario.connections)} connection(s), "
          f"{len(scenario.events)} event(s); step {sim.step_s:g} s, stop {stop}"
          + (f", stop when {sim.stop_when}" if sim.stop_when else "") + f", {sim.algorithm}")
    for name, hosting in scenario_hosting(scenario).items():  # docs/orchestrator.md, "Hosting"
        print(f"  {name}: {hosting.describe()}")
    control = sim.step_control
    if control is not None:
        measured = ", ".join(control.signals) or "the connected outputs"
        print(f"  step control: {control.error_test} on {measured} (tolerance {control.tolerance:g}, absolute "
              f"{control.absolute_tolerance:g}), steps {control.min_step_ns / 1e9:g}–{control.max_step_ns / 1e9:g} s"
              + (f", sampled peaks within {control.peak_tolerance:g}" if control.peak_tolerance else ""))
    if sim.event_tolerance_ns is not None:
        print(f"  events and stop_when located by bisection to {sim.event_tolerance_ns / 1e9:g} s")
    for connection in scenario.connections:
        if connection.transformed:
            print(f"  {connection.source} → {connection.target}: {conversion_text(scenario, connection)}")
    return 0


def conversion_text(scenario: Scenario, connection) -> str:
    """``km → m: × 1000`` (a unit conversion) or ``× 2 + 1`` (a linear transformation of the scenario)."""
    source = scenario.fmus[connection.source.fmu].model.variables[connection.source.variable]
    target = scenario.fmus[connection.target.fmu].model.variables[connection.target.variable]
    text = f"× {connection.factor:.10g}" + (f" {connection.offset:+.10g}" if connection.offset else "")
    if source.unit and target.unit and source.unit != target.unit:
        return f"converted {source.unit} → {target.unit} ({text})"
    return f"transformed ({text})"
