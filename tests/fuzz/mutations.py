"""Hypothesis strategies for the fuzzing of bad input (issue 13): mutated scenarios and damaged logs, and the
checks that classify what the loader and the reader did with them. Used by tests/fuzz/test_fuzz.py (the CI
suite) and tests/fuzz/run_fuzz.py (``make fuzz``, 10^5 scenarios and 10^4 logs).

The property: every input ends in a ``Scenario`` / an open log, or in the project's own error
(``SpacecosimError``); anything else — a Python traceback for the user — is a failure. Moreover a scenario
that validates satisfies what the run relies on (``runnable_problems``), and a log read without a word of
damage holds exactly the messages written (its CRCs protect them).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import date, datetime, time, timedelta, timezone
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

from orchestrator.errors import SpacecosimError

# ----------------------------------------------------------------------------------------------- TOML writing


def _string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value: Any) -> str:
    """``value`` as an inline TOML value (tables inline, keys quoted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, datetime | date | time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_string(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(document: dict[str, Any]) -> str:
    """A document as TOML text: one ``key = value`` line per top-level key."""
    return "".join(f"{_string(str(k))} = {toml_value(v)}\n" for k, v in document.items())


# ----------------------------------------------------------------------------------------------- values

BIG = int("9" * 400)
SPECIAL_INTS = [0, 1, -1, 3, 1000, 1001, 2**31 - 1, 2**31, -(2**31) - 1, 2**53 + 1, 2**63, 2**64, 10**20, BIG, -BIG]
SPECIAL_FLOATS = [0.0, -0.0, 0.1, 0.01, 1.0, 2.5, -1.0, 1e-9, 1.5e-9, 1e-10, 1e10, 1.8e10, 2e10, 1e11, 1e300,
                  -1e300, 5e-324, math.inf, -math.inf, math.nan]
SPECIAL_STRINGS = ["", "a", "a.y", "b.u", "a.u", "b.y", "a.x0", "x" * 300, "a\x00b", "é", "*", "[", "a.*", "tps",
                   "lin.fmu", "../x", "/", "events", "sim_time_s", "2010-03-01T00:00:00Z",
                   "0001-01-01T00:00:00+05:00", "9999-12-31T23:59:59-05:00", "2600-01-01T00:00:00Z",
                   "1969-12-31T23:59:59Z", ">100000000", ".3f", "{", "jacobi", "gauss-seidel", "zstd", "lz4",
                   "none", "EA", "sub", "missing.toml"]
_offsets = st.builds(lambda m: timezone(timedelta(minutes=m)), st.integers(-23 * 60 - 59, 23 * 60 + 59))
_specials = st.sampled_from(SPECIAL_INTS + SPECIAL_FLOATS + SPECIAL_STRINGS)
leaves = st.one_of(  # the special values (range edges, names the scenario uses) half of the time
    _specials, _specials, _specials, _specials, _specials, _specials,
    st.integers(), st.floats(), st.booleans(), st.text(max_size=20),
    st.datetimes(timezones=st.none() | _offsets), st.dates(), st.times(),
)
values = st.recursive(leaves, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
    st.sampled_from(["a", "x", "fmu", "from", "to", "at", "set", "signal", "a.y", "min", "max"]) | st.text(max_size=5),
    inner, max_size=3), max_leaves=6)


# ----------------------------------------------------------------------------------------------- scenarios


def seed_files(fmu: Path) -> dict[str, dict[str, Any]]:
    """A valid scenario composed of three files: base.toml ← s.toml (+ params.toml)."""
    return {
        "base.toml": {
            "simulation": {"name": "osc", "epoch": "2010-03-01T00:00:00Z", "stop": 1.0, "step": 0.1,
                           "algorithm": "jacobi"},
            "fmus": {"a": {"fmu": str(fmu), "step_multiple": 1, "parameters": {"b_per_s": 1.0, "x0": 1.0}},
                     "b": {"fmu": str(fmu), "parameters": {"b_per_s": -1.0}}},
            "connections": [{"from": "b.y", "to": "a.u"}],
        },
        "params.toml": {"fmus": {"b": {"parameters": {"x0": 0.5}}}},
        "s.toml": {
            "base": "base.toml", "include": ["params.toml"],
            "simulation": {"name": "child", "start": 0.0, "stop": 2.0, "description": "fuzz seed"},
            "connections": [{"from": "a.y", "to": "b.u"}],
            "events": [{"at": 1.0, "set": {"a.b_per_s": 2.0}}],
            "record": {"every": 1, "signals": ["*"], "chunk_size_bytes": 4096, "compression": "zstd"},
            "report": [{"signal": "a.y", "label": "y", "format": ".3f"}],
            "sweep": {"name": "fuzz", "outputs": ["a.y"]},
        },
    }


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    found = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            found += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            found += _paths(v, (*prefix, i))
    return found


def _set(document: Any, path: tuple, value: Any, delete: bool = False) -> None:
    for step in path[:-1]:
        document = document[step]
    if delete:
        del document[path[-1]]
    else:
        document[path[-1]] = value


OVERRIDE_KEYS = ["a.x0", "a.b_per_s", "b.x0", "a.u", "a.y", "simulation.step", "simulation.stop",
                 "simulation.start", "simulation.epoch", "simulation.nope", "nope.x", "a", "simulation.name"]
NAMES = ["sub", "bad\x00name.toml", "x" * 300 + ".toml", "missing.toml", "s.toml", "loop.toml", "chain0.toml",
         "garbage.bin", "", "params.toml", "base.toml"]


@dataclass
class ScenarioCase:
    """A mutated scenario: its files (bytes), the file to load, overrides, and what was done (for the table)."""

    files: dict[str, bytes]
    main: str
    overrides: dict[str, Any]
    kind: str


def draw_scenario(draw: Callable, fmu: Path) -> ScenarioCase:
    """One mutated scenario (drawn with hypothesis' ``data.draw``)."""
    documents = seed_files(fmu)
    extra: dict[str, bytes] = {"garbage.bin": bytes(range(256))}
    kinds = []
    for _ in range(draw(st.sampled_from([1, 1, 1, 2, 3]), label="mutations")):
        kind = draw(st.sampled_from(["value", "value", "value", "delete", "compose", "chain"]), label="kind")
        name = draw(st.sampled_from(sorted(documents)), label="file")
        document = documents[name]
        paths = _paths(document)
        if kind == "value" or (kind == "delete" and paths):
            path = draw(st.sampled_from(paths), label="path") if paths and draw(st.booleans()) else (
                draw(st.sampled_from(["simulation", "fmus", "record", "connections", "events", "report", "sweep",
                                      "base", "include", "extra"]), label="top"),)
            if kind == "delete":
                with contextlib.suppress(KeyError, IndexError, TypeError):
                    _set(document, path, None, delete=True)
                kinds.append("delete")
            else:
                with contextlib.suppress(KeyError, IndexError, TypeError):
                    _set(document, path, draw(values, label="value"))
                kinds.append(f"value:{path[0]}")
        elif kind == "compose":
            key = draw(st.sampled_from(["base", "include"]), label="compose key")
            target = draw(st.sampled_from(NAMES), label="name")
            document[key] = target if key == "base" or draw(st.booleans()) else [target]
            kinds.append(f"compose:{key}")
        else:
            depth = draw(st.integers(1, 40), label="chain depth")
            for i in range(depth):
                extra[f"chain{i}.toml"] = f'base = "chain{i + 1}.toml"\n'.encode() if i + 1 < depth else b""
            extra["loop.toml"] = b'include = ["s.toml"]\n'
            document["base"] = draw(st.sampled_from(["chain0.toml", "loop.toml"]))
            kinds.append("compose:chain")
    files = {name: to_toml(doc).encode() for name, doc in documents.items()}
    if draw(st.integers(0, 4), label="bytes?") == 0:
        name = draw(st.sampled_from(sorted(files)), label="damaged file")
        data = bytearray(files[name])
        op = draw(st.sampled_from(["flip", "insert", "truncate", "latin1", "deep"]), label="byte op")
        position = draw(st.integers(0, max(0, len(data) - 1)), label="position")
        if op == "flip" and data:
            data[position] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[position:position] = draw(st.binary(min_size=1, max_size=8))
        elif op == "truncate":
            del data[position:]
        elif op == "latin1":
            data[position:position] = b"\xe9"
        else:
            depth = draw(st.integers(30, 3000), label="nesting")
            data += b"\ndeep = " + b"[" * depth + b"]" * depth + b"\n"
        files[name] = bytes(data)
        kinds.append(f"bytes:{op}")
    overrides = {}
    if draw(st.integers(0, 3), label="overrides?") == 0:
        for _ in range(draw(st.integers(1, 3))):
            key = draw(st.sampled_from(OVERRIDE_KEYS), label="override key")
            overrides[key] = draw(values | st.text(max_size=10).map(_override_text), label="override")
        kinds.append("override")
    return ScenarioCase({**extra, **files}, "s.toml", overrides, "+".join(sorted(set(kinds))) or "none")


def _override_text(text: str) -> Any:
    from orchestrator.compose import toml_value as parse

    return parse(text)


def runnable_problems(scenario) -> list[str]:
    """What a validated scenario must satisfy for its run not to fail on it (each a sentence; [] when fine)."""
    from orchestrator.logformat import fmu_topic, reserved_topics
    from orchestrator.model import MAX_SCHEDULE
    from orchestrator.validation import CHUNK_SIZE_BYTES, NAME_MAX_BYTES

    sim = scenario.simulation
    found = []
    if len(sim.name.encode()) > NAME_MAX_BYTES:
        found.append("name too long for the default log file")
    if sim.epoch_ns + sim.start_ns < 0:
        found.append("log time of the start below 0")
    if sim.stop_ns is not None and sim.epoch_ns + sim.stop_ns >= 2**64:
        found.append("log time of the stop beyond 64 bits")
    if not sim.start_ns < sim.end_ns or sim.epoch_ns + sim.end_ns >= 2**64:
        found.append("no step whose log time fits 64 bits before the end (stop, or the last writable time)")
    if not CHUNK_SIZE_BYTES[0] <= scenario.record.chunk_size_bytes <= CHUNK_SIZE_BYTES[1]:
        found.append("chunk size out of bounds")
    if math.lcm(*(i.step_multiple for i in scenario.fmus.values())) > MAX_SCHEDULE:
        found.append("step-multiple period beyond MAX_SCHEDULE")
    if any(fmu_topic(name) in reserved_topics() for name in scenario.fmus):
        found.append("a reserved FMU instance name")
    for instance in scenario.fmus.values():
        for name, value in instance.parameters.items():
            if isinstance(value, float) and not math.isfinite(value):
                found.append(f"non-finite parameter {name}")
            if isinstance(value, str) and "\0" in value:
                found.append(f"NUL in parameter {name}")
    try:
        json.dumps(scenario.merged, sort_keys=True, default=str)  # the sweep's case hash
    except (ValueError, TypeError, RecursionError) as exc:
        found.append(f"merged document not hashable: {exc}")
    for event in scenario.events:
        if sim.stop_ns is not None and not sim.start_ns <= event.at_ns < sim.stop_ns:
            found.append("event outside the run")
    return found


def load_outcome(case: ScenarioCase, resolve) -> tuple[str, str]:
    """(outcome, detail): ``valid``, ``problems`` or ``crash`` (an exception that is not SpacecosimError, or a
    valid scenario the run would fail on, or a problem without file or key)."""
    from orchestrator.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="fuzz-") as folder:
        root = Path(folder)
        (root / "sub").mkdir()
        for name, data in case.files.items():
            (root / name).write_bytes(data)
        try:
            scenario = load_scenario(root / case.main, case.overrides, resolve=resolve)
        except SpacecosimError as exc:
            problems = getattr(exc, "problems", [])
            bad = [p for p in problems if not (p.file and p.key and p.message)]
            if bad:
                return "crash", f"a problem without file, key or message: {bad[0]!r}"
            first = problems[0].message.split(":")[0][:40] if problems else type(exc).__name__
            return "problems", first
        except Exception as exc:  # noqa: BLE001 - exactly what the fuzzing looks for
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        unmet = runnable_problems(scenario)
        if unmet:
            return "crash", "valid but the run would fail: " + "; ".join(unmet)
        return "valid", ""


# ----------------------------------------------------------------------------------------------- logs


def make_logs(folder: Path, fmu: Path) -> dict[str, tuple[bytes, set]]:
    """Real logs written by the recorder (foxglove's MCAP writer), without loading an FMU: a scenario's
    metadata, two FMU channels fed from port arrays, events; zstd, lz4 and uncompressed, small chunks.
    Returns name -> (bytes, the set of (topic, log_time, data) of every message written)."""
    from helpers import read_log_messages

    from orchestrator.model import recorded_signals
    from orchestrator.recorder import McapRecorder, Tap
    from orchestrator.scenario import load_scenario
    from orchestrator.slaves import Port

    path = folder / "fuzz.toml"
    path.write_text(to_toml(seed_files(fmu)["base.toml"]))
    scenario = load_scenario(path)
    logs = {}
    for compression in ("zstd", "lz4", "none"):
        log = folder / f"{compression}.mcap"
        with McapRecorder(log, scenario.simulation.epoch_ns, compression=compression,
                          chunk_size_bytes=1024) as recorder:
            recorder.write_run_metadata(scenario, {"package_version": "fuzz"})
            ports = {}
            for name, variables in recorded_signals(scenario).items():
                reals = [v for v in variables if v.type == "Real"]
                ports[name] = Port("Real", reals)
                recorder.add_fmu(name, reals, [Tap.of_port(ports[name])])
            recorder.log(0, "run of osc started")
            for k in range(60):
                for name, port in ports.items():
                    for i in range(len(port.values)):
                        port.values[i] = k * 0.5 + i
                    recorder.record(name, k * 10_000_000)
                if k == 30:
                    recorder.log(k * 10_000_000, "event: a.b_per_s = 2.0", name="events")
            recorder.log(60 * 10_000_000, "run completed")
        data = log.read_bytes()
        written = {(topic, t, json.dumps(values, sort_keys=True)) for topic, t, values in read_log_messages(log)}
        logs[compression] = (data, written)
    return logs


@dataclass
class LogCase:
    data: bytes
    kind: str


def draw_damage(draw: Callable, logs: dict[str, tuple[bytes, set]]) -> tuple[str, LogCase]:
    """One damaged copy of one of ``logs``: cut short, bit-flipped, overwritten or zeroed."""
    name = draw(st.sampled_from(sorted(logs)), label="log")
    data = bytearray(logs[name][0])
    kind = draw(st.sampled_from(["truncate", "flip", "flip", "flips", "overwrite", "zero", "truncate+flip"]),
                label="damage")
    if kind in ("truncate", "truncate+flip"):
        del data[draw(st.integers(0, len(data) - 1), label="cut at"):]
    if "flip" in kind and data:
        for _ in range(1 if kind != "flips" else draw(st.integers(2, 8), label="flips")):
            data[draw(st.integers(0, len(data) - 1), label="bit at")] ^= 1 << draw(st.integers(0, 7))
    if kind in ("overwrite", "zero") and data:
        start = draw(st.integers(0, len(data) - 1), label="from")
        length = draw(st.integers(1, 64), label="length")
        fill = bytes(length) if kind == "zero" else draw(st.binary(min_size=length, max_size=length))
        data[start:start + length] = fill[:len(data) - start]
    return name, LogCase(bytes(data), kind)


def read_outcome(case: LogCase, written: set) -> tuple[str, str]:
    """(outcome, detail) of reading a damaged log as ``replay info``, ``export`` and ``plot`` do:
    ``finished`` / ``cut short`` / ``damaged`` (opened and read), ``refused`` (a LogFormatError/RecordingError),
    ``crash`` (any other exception, or messages that were never written, or a log read as finished whose
    messages differ from those written)."""
    from orchestrator.replay.info import describe, format_info
    from orchestrator.replay.reader import open_log, series

    fd, name = tempfile.mkstemp(suffix=".mcap", prefix="fuzz-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(case.data)
        try:
            with open_log(name) as log:
                describe(log)
                format_info(log)
                seen = set()
                for message in log.messages():
                    seen.add((message.channel.topic, message.log_time, json.dumps(message.decode(), sort_keys=True)))
                numeric = [s for s in log.signals() if s.type != "string"]
                if numeric:
                    series(log, numeric)
                status = log.status
        except SpacecosimError as exc:
            return "refused", str(exc).split(":")[-1].strip()[:40] or type(exc).__name__
        except Exception as exc:  # noqa: BLE001 - exactly what the fuzzing looks for
            return "crash", f"{type(exc).__name__}: {exc}"[:200]
        if not seen <= written:
            return "crash", f"{len(seen - written)} message(s) read that were never written"
        if status == "finished" and seen != written:
            return "crash", f"read as finished but {len(written - seen)} message(s) are missing"
        return status, ""
    finally:
        os.unlink(name)
