"""``spacecosim replay``: inspect, export, plot, re-drive and serve the MCAP logs of runs (docs/replay.md)."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

from ..errors import SpacecosimError

EXIT_DEVIATES = 3  # replay drive: the FMU ran but its outputs deviate beyond the tolerance
EXIT_DIFFERENT, EXIT_DIFF_ERROR = 1, 2  # replay diff, as diff(1) and cmp(1): 0 equal, 1 different, 2 trouble


def register(subparsers: argparse._SubParsersAction) -> None:
    replay = subparsers.add_parser("replay", help="inspect, export, plot, re-drive or serve a run's MCAP log",
                                   description="Work with the MCAP log of a run (finished or cut short).")
    commands = replay.add_subparsers(dest="replay_command", metavar="SUBCOMMAND")
    replay.set_defaults(handler=lambda args: (replay.print_help(), 2)[1])

    info = commands.add_parser("info", help="channels, signals, units, time range, scenario and versions")
    info.add_argument("log", type=Path, help="MCAP log")
    info.add_argument("--json", action="store_true", help="print the information as JSON")
    info.set_defaults(handler=info_command)

    export = commands.add_parser("export", help="signals as a table (CSV), one row per recorded time")
    export.add_argument("log", type=Path, help="MCAP log")
    export.add_argument("--signals", nargs="+", default=[], metavar="GLOB",
                        help="signals to export, as <fmu>.<variable> glob patterns (default: all)")
    export.add_argument("--format", choices=["csv"], default="csv", help="output format (default: csv)")
    export.add_argument("-o", "--output", type=Path, default=None, help="output file (default: stdout)")
    export.set_defaults(handler=export_command)

    plot = commands.add_parser("plot", help="plot signals against simulated time (PNG)")
    plot.add_argument("log", type=Path, help="MCAP log")
    plot.add_argument("signals", nargs="+", metavar="SIGNAL", help="<fmu>.<variable> (glob patterns allowed)")
    plot.add_argument("-o", "--output", type=Path, default=None,
                      help="PNG file (default: <log name>.png beside the log)")
    plot.add_argument("--by-unit", action="store_true", help="one panel per unit instead of one per signal")
    plot.add_argument("--title", default=None, help="title (default: scenario name and epoch)")
    plot.set_defaults(handler=plot_command)

    drive = commands.add_parser(
        "drive", help="re-run one FMU alone with its recorded inputs and compare its outputs",
        description="Re-run one FMU of the log alone, fed with its recorded inputs and scheduled events, and "
                    "compare its outputs with the recorded ones. Exit code 0: reproduced within the tolerance; "
                    f"{EXIT_DEVIATES}: some output deviates beyond it; 1: the replay could not run.")
    drive.add_argument("log", type=Path, help="MCAP log")
    drive.add_argument("--fmu", required=True, metavar="NAME", help="the FMU instance to replay")
    drive.add_argument("--fmu-path", type=Path, default=None,
                       help="replay this .fmu instead of the recorded one (e.g. a changed model)")
    drive.add_argument("--tolerance", type=float, default=None, metavar="ATOL",
                       help="absolute tolerance, in each signal's unit (default 1e-9)")
    drive.add_argument("--rtol", type=float, default=None, help="relative tolerance (default 1e-9)")
    drive.add_argument("--set", dest="overrides", action="append", default=[], metavar="PARAM=VALUE",
                       help="change a parameter from its recorded value (NAME.param=value or param=value); "
                            "repeatable")
    drive.add_argument("--json", action="store_true", help="print the result as JSON")
    drive.set_defaults(handler=drive_command)

    diff = commands.add_parser(
        "diff", help="compare two logs signal by signal on their common times",
        description="Compare two logs signal by signal at the simulated times both recorded: largest |Δ| and "
                    "relative Δ, the first time beyond the tolerance, signals in one log only, the settings, start "
                    "values and provenance that differ. A value passes when |a − b| ≤ ATOL + RTOL·max(|a|, |b|); "
                    "with the defaults (0 and 0) values must be bit-identical (except that NaN equals NaN and "
                    "-0.0 equals 0.0). "
                    "Booleans and Strings must be equal. Exit code 0: equal within the tolerance (same signals, "
                    "same time span, every common time within it); 1: different; 2: a log cannot be read "
                    "(damaged, not a spacecosim log) or a usage error. Settings and provenance differences are "
                    "reported only: they do not change the exit code. (docs/replay.md)")
    diff.add_argument("log_a", type=Path, metavar="A", help="MCAP log")
    diff.add_argument("log_b", type=Path, metavar="B", help="MCAP log to compare with A")
    diff.add_argument("--rtol", type=float, default=0.0,
                      help="relative tolerance, of max(|a|, |b|) (default 0: bit-identical values)")
    diff.add_argument("--atol", type=float, default=0.0,
                      help="absolute tolerance, in each signal's unit (default 0: bit-identical values)")
    diff.add_argument("--all", dest="every_signal", action="store_true",
                      help="list every signal compared, not only those that differ")
    diff.add_argument("--json", action="store_true", help="print the result as JSON")
    diff.set_defaults(handler=diff_command)

    serve = commands.add_parser("serve", help="play the log to the Foxglove app over WebSocket")
    serve.add_argument("log", type=Path, help="MCAP log")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1, loopback)")
    serve.add_argument("--port", type=int, default=8765, help="port (default 8765; 0 picks a free one)")
    serve.add_argument("--speed", type=float, default=1.0, help="playback speed, × real time (default 1)")
    serve.add_argument("--paused", action="store_true",
                       help="wait for play in the app instead of starting when a client subscribes")
    serve.set_defaults(handler=serve_command)


def info_command(args: argparse.Namespace) -> int:
    from ..replay.info import describe, format_info
    from ..replay.reader import open_log

    with open_log(args.log) as log:
        print(json.dumps(describe(log), indent=2) if args.json else format_info(log))
        if log.damage:
            print(f"spacecosim replay: warning: {args.log} is damaged ({len(log.damage)} finding(s)); information "
                  "from what is intact", file=sys.stderr)
        if log.cut_short is not None:
            print(f"spacecosim replay: warning: {args.log} was cut short; information up to its last complete "
                  "record", file=sys.stderr)
    return 0


def export_command(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..replay.export import write_csv
    from ..replay.reader import open_log, select_signals

    if args.output is not None:
        check_outputs({"-o": args.output})
    with open_log(args.log) as log:
        signals = select_signals(log, args.signals)
        if args.output is None:
            try:
                write_csv(log, signals, sys.stdout)
                sys.stdout.flush()
            except BrokenPipeError:  # the reader stopped early (| head): not an error
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 0
        else:
            args.output.parent.mkdir(parents=True, exist_ok=True)
            with open(args.output, "w", newline="") as out:
                count = write_csv(log, signals, out)
            print(f"{args.output}: {count} rows × {len(signals)} signal(s)", file=sys.stderr)
        _warn_cut_short(log)
    return 0


def plot_command(args: argparse.Namespace) -> int:
    from ..outputs import check_outputs
    from ..replay.plot import plot
    from ..replay.reader import open_log, select_signals

    if args.output is not None:
        check_outputs({"-o": args.output})
    with open_log(args.log) as log:
        signals = select_signals(log, args.signals)
        # a String signal has no curve: one a glob matched is left out (said), one named by itself is an error
        named = set(args.signals)
        text = [s for s in signals if s.type == "string" and s.key not in named]
        if text and len(text) < len(signals):
            signals = [s for s in signals if s not in text]
            print(f"spacecosim replay plot: note: left out {len(text)} String signal(s) the patterns matched "
                  f"({', '.join(s.key for s in text)}): they have no curve (replay export shows them)", file=sys.stderr)
        output = args.output or args.log.with_suffix(".png")
        plot(log, signals, output, by_unit=args.by_unit, title=args.title)
        print(f"{output}: {len(signals)} signal(s)")
        _warn_cut_short(log)
    return 0


def drive_command(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from ..compose import parse_override
    from ..replay.drive import DEFAULT_ATOL, DEFAULT_RTOL, drive, format_result
    from ..replay.reader import open_log

    overrides = dict(parse_override(text) for text in args.overrides)
    for key in overrides:
        if "." in key and key.split(".", 1)[0] != args.fmu:
            raise SpacecosimError(f"--set {key}: replay drive changes parameters of --fmu {args.fmu} only")
    atol = DEFAULT_ATOL if args.tolerance is None else args.tolerance
    rtol = DEFAULT_RTOL if args.rtol is None else args.rtol
    if not (0 <= atol < math.inf and 0 <= rtol < math.inf):  # (nan too)
        raise SpacecosimError(f"--tolerance and --rtol must be finite numbers ≥ 0, got {atol!r} and {rtol!r}")
    with open_log(args.log) as log:
        result = drive(log, args.fmu, fmu_path=args.fmu_path, overrides=overrides, atol=atol, rtol=rtol)
        if args.json:
            data = asdict(result)
            data["ok"] = result.ok
            print(json.dumps(data, indent=2, default=str))
        else:
            print(format_result(result, log))
    return 0 if result.ok else EXIT_DEVIATES


def diff_command(args: argparse.Namespace) -> int:
    """``replay diff``: 0 equal, 1 different, 2 when a log cannot be read (one line on stderr, no traceback)."""
    from ..replay.diff import compare, format_result, to_data
    from ..replay.reader import open_log

    try:
        with open_log(args.log_a) as a, open_log(args.log_b) as b:
            for log in (a, b):
                if log.damage:
                    raise SpacecosimError(
                        f"{log.path} is damaged ({len(log.damage)} finding(s), the first: {log.damage[0]}); "
                        f"replay diff compares intact logs only (`spacecosim replay info {log.path}` lists the "
                        "damage)")
            result = compare(a, b, rtol=args.rtol, atol=args.atol)
            text = (json.dumps(to_data(result), indent=2, allow_nan=False) if args.json
                    else format_result(result, every_signal=args.every_signal))
            _warn_cut_short(a)
            _warn_cut_short(b)
    except SpacecosimError as exc:
        print(f"spacecosim replay diff: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_DIFF_ERROR
    try:
        print(text, flush=True)
    except BrokenPipeError:  # the reader stopped early (| head): the verdict is the exit code
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0 if result.equal else EXIT_DIFFERENT


def serve_command(args: argparse.Namespace) -> int:
    from ..replay.reader import open_log
    from ..replay.serve import LOOPBACK, serve

    if args.speed <= 0:
        raise SpacecosimError("--speed must be > 0")
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # also when started with SIGINT ignored (a `&` job)
    with open_log(args.log) as log:
        if args.host not in LOOPBACK:
            print(f"spacecosim replay serve: warning: listening on {args.host}, not loopback: anyone who can "
                  "reach this address can read the log", file=sys.stderr)
        _warn_cut_short(log)

        def ready(info) -> None:
            span = ("no messages" if log.start_ns is None else
                    f"t = {log.sim_time_s(log.start_ns):g} s → {log.sim_time_s(log.end_ns):g} s")
            print(f"serving {args.log} ({len(log.channels)} channels, {log.message_count} messages, {span}) "
                  f"on {info.url} at {args.speed:g}× real time", flush=True)
            if info.app_url:
                print(f"open in Foxglove: {info.app_url}", flush=True)
            start = "press play in the app" if args.paused else "playback starts when a client subscribes"
            print(f"{start}; Ctrl-C to stop", flush=True)

        sent = serve(log, host=args.host, port=args.port, speed=args.speed, start_paused=args.paused,
                     on_ready=ready)
    print(f"stopped: {sent} messages sent", flush=True)
    return 0


def _warn_cut_short(log) -> None:
    """A damaged or cut-short log reads up to what is intact: say so on stderr."""
    if log.damage:
        print(f"spacecosim replay: warning: {log.path} is damaged ({len(log.damage)} finding(s)); read what is "
              "intact: " + "; ".join(log.damage), file=sys.stderr)
    if log.cut_short is not None:
        print(f"spacecosim replay: warning: {log.path} was cut short ({log.cut_short})", file=sys.stderr)


def _terminate_as_interrupt(signum, frame):  # noqa: ARG001 (signal handler signature)
    raise KeyboardInterrupt
