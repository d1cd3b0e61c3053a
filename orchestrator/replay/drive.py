"""``replay drive``: re-run one FMU of a log alone, fed with its recorded inputs; compare its outputs.

A regression check for a changed model: the FMU (the built-in by its reference, rebuilt if stale; else the
``.fmu`` path the log records; or a path given by the user) is instantiated and initialized with the recorded
parameters (plus overrides), then stepped as the run stepped it — steps of ``step_multiple × step`` from the
recorded start, with the same floating-point times — and at each recorded time its outputs are compared with
the recorded ones.

Inputs: a recorded input at t holds the value applied during the step that ended at t, so before the step
[a, a + h] the FMU gets the inputs of the first record after a. Scheduled events of this FMU (metadata
``events``) are applied before the first step starting at or after their time, before the inputs, as the run
did. When records are at most one FMU step apart (``record_every`` ≤ ``step_multiple`` on a common grid) every
step's inputs are known and a deterministic FMU is reproduced exactly; with decimation (``record_every`` >
``step_multiple``) the inputs of the steps between two records are not in the log: Real inputs are interpolated
linearly between the records (in the step's end time, the time the recorded inputs belong to), others held at
the next record's, and the comparison is then only approximate.

This loads the FMU into the calling process: call it from a process that has loaded no other Python FMU
(the ``spacecosim replay drive`` command is its own process).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..build import builtin_fmu_path, builtin_reference, ensure_built
from ..errors import SpacecosimError
from ..model import FmuInstance
from ..modeldescription import read_fmu_model
from ..slaves import Port, Slave, fmu_slave_class, port_values
from .reader import NS_PER_S, RunLog, Signal

DEFAULT_ATOL = 1e-9
DEFAULT_RTOL = 1e-9


@dataclass
class Deviation:
    """The largest deviation of one output over the replay (replayed − recorded)."""

    signal: str
    unit: str
    compared: int = 0
    max_abs: float = 0.0  # largest |replayed − recorded|, in the signal's unit
    at_abs_s: float | None = None  # simulated time of it [s]
    recorded: Any = None  # the values there
    replayed: Any = None
    max_rel: float = 0.0  # largest |replayed − recorded| / |recorded| (inf where recorded is 0 and Δ is not)
    at_rel_s: float | None = None
    failures: int = 0  # comparisons beyond the tolerance
    first_failure_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.failures == 0


@dataclass
class DriveResult:
    """What a replay of one FMU did and found."""

    fmu: str
    model_name: str
    fmu_path: str
    source: str  # how the FMU was found
    guid_recorded: str
    guid: str
    parameters: dict[str, Any]
    inputs: list[str]
    unrecorded_inputs: list[str]
    step_s: float
    steps: int = 0
    records: int = 0
    events_applied: int = 0
    exact: bool = True  # every step's inputs were recorded
    ended_at_s: float | None = None  # the FMU ended the run by itself (Discard + Terminated)
    atol: float = DEFAULT_ATOL
    rtol: float = DEFAULT_RTOL
    notes: list[str] = field(default_factory=list)
    deviations: list[Deviation] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(d.ok for d in self.deviations)


def resolve_fmu(log: RunLog, name: str, fmu_path: Path | None = None) -> tuple[Path, str]:
    """The ``.fmu`` to replay ``name`` with and how it was found: ``fmu_path`` if given, else the built-in
    FMU of the recorded reference (built if missing or stale), else the recorded path."""
    record = _fmu_record(log, name)
    if fmu_path is not None:
        if not Path(fmu_path).is_file():
            raise SpacecosimError(f"--fmu-path {fmu_path}: no such file")
        return Path(fmu_path), "given by --fmu-path"
    builtin = builtin_reference(record.reference)
    if builtin is not None:
        builtin_name, fmi = builtin
        if Path(record.path) == builtin_fmu_path(builtin_name, 3).resolve():
            fmi = 3  # the run used the FMI 3.0 build (spacecosim run --fmi 3)
        return ensure_built(builtin_name, fmi), f"built-in '{record.reference}' (rebuilt if its sources changed)"
    path = Path(record.path)
    if path.is_file():
        return path, "the path recorded in the log"
    raise SpacecosimError(f"FMU '{name}' was {record.reference!r}, recorded at {record.path}, which no longer "
                          "exists; give the .fmu to replay with --fmu-path")


def drive(log: RunLog, name: str, *, fmu_path: Path | None = None, overrides: Mapping[str, Any] | None = None,
          atol: float = DEFAULT_ATOL, rtol: float = DEFAULT_RTOL) -> DriveResult:
    """Replay FMU ``name`` of ``log`` against its recording; a comparison passes where
    |replayed − recorded| ≤ atol + rtol·|recorded| (atol in the signal's unit)."""
    record = _fmu_record(log, name)
    channel = log.channels.get(f"/{name}")
    if channel is None or not channel.signals:
        raise SpacecosimError(f"the log records no signal of FMU '{name}': nothing to compare")
    path, source = resolve_fmu(log, name, fmu_path)
    try:
        model = read_fmu_model(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable FMU is the user's to fix
        raise SpacecosimError(f"cannot read {path} as an FMI 2.0 co-simulation FMU: {exc}") from None
    parameters = dict(record.parameters)
    for key, value in (overrides or {}).items():
        parameters[key.removeprefix(f"{name}.")] = value
    missing = [p for p in parameters if p not in model.variables]
    if missing:
        raise SpacecosimError(f"{model.model_name} ({path}) has no variable {', '.join(map(repr, missing))} "
                              "that the log (or --set) gives a value")
    run = log.run
    inputs = [s for s in channel.signals if s.causality == "input"]
    outputs = [s for s in channel.signals if s.causality == "output"]
    absent = [s.name for s in channel.signals if s.name not in model.variables]
    if absent:
        raise SpacecosimError(f"{model.model_name} ({path}) has no variable {', '.join(absent)} recorded in the log")
    unrecorded = [v.name for v in model.variables.values()
                  if v.causality == "input" and v.name not in {s.name for s in inputs}]
    result = DriveResult(name, model.model_name, str(path), source, record.guid, model.guid, parameters,
                         [s.name for s in inputs], unrecorded, record.step_multiple * run.step_ns / NS_PER_S,
                         atol=atol, rtol=rtol, deviations=[Deviation(s.key, s.unit) for s in outputs])
    if model.guid != record.guid:
        result.notes.append(f"the FMU's GUID {model.guid} differs from the recorded {record.guid} (rebuilt or "
                            "changed model)")
    if unrecorded:
        result.notes.append(f"input(s) {', '.join(unrecorded)} not recorded: they keep their start values")
    if run.record_every > record.step_multiple or record.step_multiple % run.record_every:
        result.exact = False
        result.notes.append(f"recorded every {run.record_every} step(s) while the FMU steps every "
                            f"{record.step_multiple}: inputs between records are not in the log (Real inputs "
                            "interpolated linearly between records), so deviations are expected")
    if log.cut_short is not None:
        result.notes.append("the log was cut short: replayed up to its last complete record")
    if log.damage:
        result.notes.append(f"the log is damaged ({'; '.join(log.damage)}): the records it lost are not compared")
    instance = FmuInstance(name, record.reference, model, record.step_multiple, parameters)
    slave = fmu_slave_class(model)(instance)  # FMI 2.0 or 3.0
    try:
        slave.instantiate()
        _replay(log, slave, run, inputs, outputs, result)
    finally:
        slave.shutdown()
    return result


def _replay(log: RunLog, slave: Slave, run, inputs: list[Signal], outputs: list[Signal],
            result: DriveResult) -> None:
    stop_s = None if run.stop_ns is None else run.stop_ns / NS_PER_S
    slave.initialize(result.parameters, run.start_ns / NS_PER_S, stop_s)
    in_ports = list(slave.port([s.name for s in inputs]).values()) if inputs else []
    out_ports = list(slave.port([s.name for s in outputs]).values()) if outputs else []
    deviation = {d.signal.split(".", 1)[1]: d for d in result.deviations}
    events = [(e.at_ns, {k.split(".", 1)[1]: v for k, v in e.changes.items() if k.split(".", 1)[0] == slave.name})
              for e in log.events]
    events = [(at, changes) for at, changes in events if changes]
    multiple_ns = slave.step_multiple * run.step_ns
    j, t_ns, next_event = 0, run.start_ns, 0
    previous: tuple[int, dict[str, Any]] | None = None
    for message in log.messages(topics=[f"/{slave.name}"]):
        record_ns = message.log_time - run.epoch_ns
        data = message.decode()
        while t_ns < record_ns and result.ended_at_s is None:
            while next_event < len(events) and events[next_event][0] <= t_ns:
                slave.set_values(events[next_event][1], "scheduled event")
                result.events_applied += 1
                next_event += 1
            end_ns = t_ns + multiple_ns
            if previous is None or end_ns >= record_ns:
                _fill(in_ports, data)  # the inputs applied during the step that ends at this record: exact
            else:  # decimated: between records, Real inputs interpolated linearly in the step's end time
                _fill(in_ports, data, previous[1], (end_ns - previous[0]) / (record_ns - previous[0]))
            for port in in_ports:
                slave.set(port)
            alive = slave.do_step(t_ns / NS_PER_S, result.step_s)
            j += 1
            result.steps += 1
            t_ns = run.start_ns + j * multiple_ns
            if not alive:
                result.ended_at_s = t_ns / NS_PER_S
        result.records += 1
        previous = (record_ns, data)
        time_s = record_ns / NS_PER_S
        for port in out_ports:
            slave.get(port)
            for variable, value in zip(port.names, port_values(port), strict=True):
                if variable in data:
                    _compare(deviation[variable], data[variable], value, time_s, result.atol, result.rtol)


def _fill(ports: list[Port], data: Mapping[str, Any], before: Mapping[str, Any] | None = None,
          weight: float = 1.0) -> None:
    """Set the ports from a record; with ``before``, Real values interpolated: before + weight·(data − before)."""
    for port in ports:
        for i, variable in enumerate(port.names):
            value = data.get(variable)
            if before is not None and port.kind == "Real" and value is not None:
                old = before.get(variable)
                if old is not None:
                    value = old + weight * (value - old)
            if value is None:
                if port.kind == "Real" and variable in data:
                    port.values[i] = math.nan  # a log without the value (older JSON logs wrote null)
                continue
            port.values[i] = value.encode("utf-8") if port.kind == "String" else value


def _compare(d: Deviation, recorded: Any, replayed: Any, time_s: float, atol: float, rtol: float) -> None:
    d.compared += 1
    if isinstance(recorded, float) and isinstance(replayed, float) and not (
            math.isfinite(recorded) and math.isfinite(replayed)):  # NaN and ±inf are recorded as they are
        same = recorded == replayed or (math.isnan(recorded) and math.isnan(replayed))
        recorded, replayed = (None, None) if same else (recorded, math.inf)
    if recorded is None or replayed is None or isinstance(recorded, str) or isinstance(replayed, str):
        delta = 0.0 if recorded == replayed else math.inf
        scale = 0.0
    else:
        delta = abs(float(replayed) - float(recorded))
        scale = abs(float(recorded))
    relative = delta / scale if scale else (0.0 if delta == 0 else math.inf)
    if d.at_abs_s is None or delta > d.max_abs:
        d.max_abs, d.at_abs_s, d.recorded, d.replayed = delta, time_s, recorded, replayed
    if relative > d.max_rel:
        d.max_rel, d.at_rel_s = relative, time_s
    if not delta <= atol + rtol * scale:
        d.failures += 1
        if d.first_failure_s is None:
            d.first_failure_s = time_s


def format_result(result: DriveResult, log: RunLog) -> str:
    """The report of ``replay drive``."""
    lines = [f"drive {result.fmu} ({result.model_name}) against {log.path}"]
    same = "as recorded" if result.guid == result.guid_recorded else f"recorded {result.guid_recorded}"
    lines.append(f"  FMU         {result.fmu_path} ({result.source}); GUID {result.guid} ({same})")
    lines.append("  parameters  " + (", ".join(f"{k} = {v!r}" for k, v in result.parameters.items()) or "-"))
    lines.append("  inputs      " + (", ".join(result.inputs) or "none") + " (from the log)")
    run = log.run
    lines.append(f"  grid        {result.records} records, {result.steps} steps of {result.step_s:g} s "
                 f"(step {run.step_s:g} s × multiple {result.step_s / run.step_s:g}), record every "
                 f"{run.record_every}: {'exact inputs' if result.exact else 'decimated, inputs approximate'}")
    lines.append(f"  events      {result.events_applied} applied")
    if result.ended_at_s is not None:
        lines.append(f"  ended       the FMU ended the run by itself at t = {result.ended_at_s:g} s")
    for note in result.notes:
        lines.append(f"  note        {note}")
    rows = [("signal", "unit", "max |Δ|", "at t [s]", "max |Δ|/|rec|", "at t [s]", "result")]
    for d in result.deviations:
        status = "ok" if d.ok else f"FAIL ({d.failures} of {d.compared} beyond, first at t = {d.first_failure_s:g} s)"
        rows.append((d.signal, d.unit or "-", f"{d.max_abs:.3g}", _t(d.at_abs_s, d.max_abs), f"{d.max_rel:.3g}",
                     _t(d.at_rel_s, d.max_rel), status))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines.append("")
    lines += ["  " + "  ".join(c.ljust(w) if i in (0, 1, 6) else c.rjust(w)
                               for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip() for row in rows]
    failed = [d for d in result.deviations if not d.ok]
    tolerance = f"|Δ| ≤ {result.atol:g} + {result.rtol:g}·|recorded|"
    lines.append("")
    if failed:
        lines.append(f"DEVIATES: {len(failed)} of {len(result.deviations)} output(s) beyond {tolerance}")
    else:
        lines.append(f"reproduced: {len(result.deviations)} output(s) within {tolerance} at {result.records} "
                     "recorded times")
    return "\n".join(lines)


def _t(time_s: float | None, value: float) -> str:
    return "-" if time_s is None or value == 0 else f"{time_s:g}"


def _fmu_record(log: RunLog, name: str):
    record = log.fmus.get(name)
    if record is None:
        raise SpacecosimError(f"the log has no FMU named '{name}'; its FMUs are: {', '.join(log.fmus) or 'none'}")
    return record
