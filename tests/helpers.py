"""Helpers importable by every test module (``from helpers import run_cli``; tests/ is on pytest's pythonpath).

Built FMUs embed Python and share the host interpreter's ``sys.modules``; end-to-end tests of built FMUs
therefore run them in a fresh subprocess (``run_python``), never in the pytest process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


# Runs the code as ``python -c`` would (in __main__, the same exit status for an exception or SystemExit), then
# ends the interpreter with os._exit: pythonfmu's C++ statics can abort a process that loaded a pythonfmu FMU
# during the interpreter's own exit ("corrupted double-linked list", docs/orchestrator.md), after the code ran.
_RUNNER = """
def _run_then_exit():
    import os, sys, traceback
    status, code = 0, sys.argv.pop(1)  # sys.argv is then ["-c"], as for python -c CODE
    try:
        exec(compile(code, "<string>", "exec"), sys.modules["__main__"].__dict__)
    except SystemExit as stop:
        if stop.code is None or isinstance(stop.code, int):
            status = stop.code or 0
        else:
            print(stop.code, file=sys.stderr)
            status = 1
    except BaseException:
        traceback.print_exc()
        status = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


_run_then_exit()
"""


def run_python(code: str, *, timeout_s: float = 600, cwd: Path | None = None,
               env: dict[str, str] | None = None, warm: bool = False) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter of this venv; returns the completed process (text output). The
    interpreter ends with ``os._exit`` once the code has run (see ``_RUNNER``).

    ``warm=True``: in a process forked from the warm server instead (tests/warm_cli.py: fmpy, numpy, scipy and
    the built-in FMUs' libraries imported, no FMU ever loaded, no physics package): for code that drives built
    FMUs and does not depend on what a fresh interpreter has or has not imported."""
    env = {**os.environ, **(env or {})}
    if warm:
        import warm_cli

        done = warm_cli.run_python(textwrap.dedent(code), timeout_s=timeout_s, cwd=cwd or REPO_ROOT, env=env)
        if done is not None:
            return done
    return subprocess.run([sys.executable, "-c", _RUNNER, textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout_s, cwd=cwd or REPO_ROOT, env=env)


def run_cli(*args: str, timeout_s: float = 600, cwd: Path | None = None,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``spacecosim ARGS...`` (as ``python -m orchestrator``) in a subprocess: one forked from a warm
    interpreter that has imported the CLI and done nothing else (tests/warm_cli.py), 0.5 s less a call."""
    import warm_cli

    return warm_cli.run_cli(list(map(str, args)), timeout_s=timeout_s, cwd=cwd or REPO_ROOT,
                            env={**os.environ, **(env or {})})


def read_log_messages(path: Path) -> list[tuple[str, int, dict]]:
    """Every message of an MCAP log as ``(topic, log_time, values)``, read with the ``mcap`` library alone.

    FMU channels are ROS 1 messages, decoded by mcap-ros1-support's decoder factory (field names = variable
    names for spacecosim's own FMUs); ``/events`` is JSON.
    """
    import json

    from mcap.reader import make_reader
    from mcap_ros1.decoder import DecoderFactory

    from orchestrator.internals import drop_generated_modules

    found, decoders, factory = [], {}, DecoderFactory()
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if channel.message_encoding == "json":
                values = json.loads(message.data)
            else:
                if channel.id not in decoders:
                    path_before = list(sys.path)  # genpy's module folder goes, as the reader's does
                    decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                    drop_generated_modules(path_before)
                decoded = decoders[channel.id](message.data)
                values = {name: getattr(decoded, name) for name in decoded.__slots__}
            found.append((channel.topic, message.log_time, values))
    return found


UV = REPO_ROOT / ".venv" / "bin" / "uv"  # the project's installer where `make` could install it (Makefile)


def make_venv(interpreter: str | Path, venv: Path, requirements: list[str], *, env: dict[str, str] | None = None,
              timeout_s: float = 900) -> subprocess.CompletedProcess:
    """A fresh virtual environment of ``interpreter`` at ``venv``, with pip in it and ``requirements`` installed:
    by uv where the project's venv has it (a few seconds; the same environment, pip included: ``uv venv
    --seed``), else by ``python -m venv`` and pip (ensurepip alone takes 4–5 s). What the tests that use it check
    is the environment, not the installer: what they run there (``pythonfmu deploy``, a worker) is unchanged.
    Returns the failing step's process, or the last one's."""
    python = str(venv / "bin" / "python")
    if UV.exists():
        steps = [[str(UV), "venv", "--quiet", "--seed", "--clear", "--python", str(interpreter), str(venv)],
                 [str(UV), "pip", "install", "--quiet", "--python", python, *requirements]]
    else:
        steps = [[str(interpreter), "-m", "venv", "--clear", str(venv)],
                 [python, "-m", "pip", "install", "--quiet", *requirements]]
    for command in steps:
        done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout_s)
        if done.returncode != 0:
            break
    return done
