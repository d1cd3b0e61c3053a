"""``replay info``: what a log holds — the run, its channels and signals, time range and whether it is whole.

``describe`` gives a JSON-ready dict (the ``--json`` output); ``format_info`` the text a user reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

from .reader import EVENTS_TOPIC, NS_PER_S, ProvenanceRecord, RunLog, format_utc

NO_PROVENANCE = "not recorded (a log written before spacecosim recorded the provenance of its numerics)"


def describe(log: RunLog) -> dict[str, Any]:
    """Everything ``info`` reports, as plain data (times in Unix ns, ISO 8601 UTC and simulated seconds)."""
    run = log.run
    start, end = log.start_ns, log.end_ns
    return {
        "path": str(log.path),
        "size_bytes": log.size_bytes,
        "status": log.status,
        "finished": log.finished,
        "cut_short": log.cut_short,
        "damage": list(log.damage),
        "writer": {"library": log.library, "profile": log.profile},
        "scenario": {
            "name": run.scenario_name, "file": run.scenario_file, "description": run.description,
            "epoch_utc": run.epoch_utc, "start_s": run.start_ns / NS_PER_S,
            "stop_s": None if run.stop_ns is None else run.stop_ns / NS_PER_S, "stop_when": run.stop_when,
            "step_s": run.step_s, "algorithm": run.algorithm, "record_every": run.record_every,
        },
        "versions": dict(run.versions),
        "provenance": None if log.provenance is None else provenance_data(log.provenance),
        "time_range": None if start is None or end is None else {
            "start_log_time_ns": start, "end_log_time_ns": end,
            "start_utc": format_utc(start), "end_utc": format_utc(end),
            "start_sim_s": log.sim_time_s(start), "end_sim_s": log.sim_time_s(end),
        },
        "message_count": log.message_count,
        "channels": [
            {"topic": c.topic, "schema": c.schema_name, "encoding": c.message_encoding,
             "messages": c.message_count, "signals": len(c.signals)} for c in log.channels.values()],
        "signals": [
            {"signal": s.key, "type": s.type, "unit": s.unit, "causality": s.causality,
             "description": s.description} for s in log.signals()],
        "fmus": [
            {"name": f.name, "model_name": f.model_name, "guid": f.guid, "reference": f.reference, "path": f.path,
             "generation_tool": f.generation_tool, "step_multiple": f.step_multiple,
             "parameters": dict(f.parameters)} for f in log.fmus.values()],
        "connections": [{"from": a, "to": b} for a, b in log.connections],
        "events": [{"at_s": e.at_ns / NS_PER_S, "set": dict(e.changes)} for e in log.events],
        "attachments": [{"name": a.name, "media_type": a.media_type, "size_bytes": len(a.data)}
                        for a in log.attachments],
    }


def format_info(log: RunLog) -> str:
    """The text of ``replay info``."""
    d = describe(log)
    run, scenario = log.run, d["scenario"]
    lines = [f"log          {d['path']} ({_size(d['size_bytes'])})"]
    if log.finished:
        lines.append("status       finished (summary and footer present), every CRC matches")
    if log.damage:
        lines.append(f"status       DAMAGED: {len(log.damage)} finding(s); what is intact is shown")
        lines += [f"  - {entry}" for entry in log.damage]
    if log.cut_short is not None:
        lines.append("status       CUT SHORT: " + log.cut_short)
    lines.append(f"written by   {log.library or '?'}" + (f", profile {log.profile}" if log.profile else ""))
    lines.append(f"scenario     {scenario['name']}  ({scenario['file']})")
    if scenario["description"]:
        lines.append(f"             {scenario['description']}")
    stop = "none" if scenario["stop_s"] is None else f"{scenario['stop_s']:g} s"
    until = f", stop when {scenario['stop_when']}" if scenario["stop_when"] else ""
    lines.append(f"epoch        {run.epoch_utc}")
    lines.append(f"run          step {scenario['step_s']:g} s, {scenario['algorithm']}, "
                 f"start {scenario['start_s']:g} s, stop {stop}{until}; "
                 f"recorded every {scenario['record_every']} step(s)")
    v = d["versions"]
    lines.append(f"versions     spacecosim {v.get('package_version', '?')}, fmpy {v.get('fmpy_version', '?')}, "
                 f"pythonfmu {v.get('pythonfmu_version', '?')}, Python {v.get('python_version', '?')}")
    lines.append(f"             git {v.get('git_revision', '?')}; written {v.get('created_utc', '?')} "
                 f"on {v.get('host', '?')}")
    lines += provenance_lines(log.provenance, v)
    span = d["time_range"]
    if span is None:
        lines.append("time range   (no messages)")
    else:
        lines.append(f"time range   {span['start_utc']} → {span['end_utc']}")
        lines.append(f"             simulated {span['start_sim_s']:g} s → {span['end_sim_s']:g} s "
                     f"({_duration(span['end_sim_s'] - span['start_sim_s'])})")
    lines.append(f"messages     {d['message_count']} in {len(d['channels'])} channel(s)")
    lines += ["", "channels"]
    rows = [("topic", "schema", "messages", "signals")]
    rows += [(c["topic"], c["schema"], str(c["messages"]), str(c["signals"]) if c["topic"] != EVENTS_TOPIC else "-")
             for c in d["channels"]]
    lines += text_table(rows, right={2, 3})
    lines += ["", "signals"]
    rows = [("signal", "unit", "causality", "type", "description")]
    rows += [(s["signal"], s["unit"] or "-", s["causality"], s["type"], s["description"]) for s in d["signals"]]
    lines += text_table(rows)
    lines += ["", "FMUs"]
    for f in d["fmus"]:
        lines.append(f"  {f['name']}: {f['model_name']} (GUID {f['guid']}), {f['generation_tool'] or '?'}, "
                     f"step multiple {f['step_multiple']}")
        lines.append(f"    fmu        {f['reference']}" + (f"  → {f['path']}" if f["path"] != f["reference"] else ""))
        parameters = ", ".join(f"{k} = {value!r}" for k, value in f["parameters"].items()) or "(defaults)"
        lines.append(f"    parameters {parameters}")
    if d["connections"]:
        lines += ["", "connections  " + ", ".join(f"{c['from']} → {c['to']}" for c in d["connections"])]
    if d["events"]:
        lines += ["", "events"]
        lines += [f"  t = {e['at_s']:g} s: " + ", ".join(f"{k} = {value!r}" for k, value in e["set"].items())
                  for e in d["events"]]
    if d["attachments"]:
        lines += ["", "attachments  " + ", ".join(f"{a['name']} ({a['media_type']}, {a['size_bytes']} bytes)"
                                                  for a in d["attachments"])]
    return "\n".join(lines)


def provenance_data(record: ProvenanceRecord) -> dict[str, Any]:
    """The provenance record as plain data (``info --json``)."""
    return {"python": record.python, "numpy_version": record.numpy_version, "scipy_version": record.scipy_version,
            "threadpoolctl_version": record.threadpoolctl_version, "threadpools": [dict(t) for t in record.threadpools],
            "cpu_model": record.cpu_model, "machine": record.machine, "cpu_count": record.cpu_count,
            "cpu_flags": list(record.cpu_flags), "platform": record.platform, "libc": record.libc,
            "environment": dict(record.environment)}


def provenance_lines(record: ProvenanceRecord | None, versions: Mapping[str, str]) -> list[str]:
    """The ``numerics`` block of ``info``: versions, BLAS libraries with kernel and threads, CPU, OS."""
    if record is None:
        return [f"numerics     {NO_PROVENANCE}"]
    lines = [f"numerics     {record.python}, numpy {record.numpy_version}, scipy {record.scipy_version}, "
             f"fmpy {versions.get('fmpy_version', '?')} (threadpoolctl {record.threadpoolctl_version})"]
    lines += [f"             {library_summary(entry)}" for entry in record.threadpools]
    if not record.threadpools:
        lines.append("             no BLAS or OpenMP library loaded")
    cpus = "?" if record.cpu_count is None else str(record.cpu_count)
    lines.append(f"             CPU {record.cpu_model or '?'} ({record.machine or '?'}, {cpus} logical CPUs"
                 + (f"; {' '.join(record.cpu_flags)})" if record.cpu_flags else ")"))
    lines.append(f"             OS {record.platform or '?'}" + (f", {record.libc}" if record.libc else ""))
    environment = " ".join(f"{k}={v}" for k, v in record.environment.items())
    lines.append(f"             environment {environment or '(no BLAS kernel or thread variable set)'}")
    return lines


def library_summary(entry: Mapping[str, Any]) -> str:
    """One threadpoolctl entry in a line: ``blas openblas 0.3.30, kernel Haswell, 2 threads (pthreads):
    scipy.libs/libscipy_openblas-6cdc3b4a.so``."""
    path = PurePath(str(entry.get("filepath", "")))
    where = f"{path.parent.name}/{path.name}" if path.name else "?"
    kernel = f", kernel {entry['architecture']}" if entry.get("architecture") else ""
    layer = f" ({entry['threading_layer']})" if entry.get("threading_layer") else ""
    threads = entry.get("num_threads", "?")
    return (f"{entry.get('user_api', '?')} {entry.get('internal_api', '?')} {entry.get('version') or '?'}{kernel}, "
            f"{threads} thread{'' if threads == 1 else 's'}{layer}: {where}")


def text_table(rows: list[tuple[str, ...]], right: set[int] = frozenset()) -> list[str]:
    """Rows of cells as aligned text lines (columns in ``right`` right-aligned), indented by two spaces."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = []
    for row in rows:
        cells = [cell.rjust(w) if i in right else cell.ljust(w) for i, (cell, w) in enumerate(zip(row, widths,
                                                                                               strict=True))]
        out.append(("  " + "  ".join(cells)).rstrip())
    return out


def _size(size: int) -> str:
    for unit in ("bytes", "kB", "MB", "GB"):
        if size < 1000 or unit == "GB":
            return f"{size} {unit}" if unit == "bytes" else f"{size:.1f} {unit}"
        size /= 1000
    return f"{size} bytes"  # pragma: no cover


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:g} s"
    if seconds < 2 * 86_400:
        return f"{seconds / 3600:.4g} h"
    return f"{seconds / 86_400:.4g} days"
