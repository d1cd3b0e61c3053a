"""``replay diff``: two logs compared signal by signal on the simulated times both recorded (docs/replay.md).

Both logs are read in time order side by side (``export.rows`` of each, merged on simulated time
``log_time − epoch_ns``, in integer nanoseconds), so memory does not grow with their length. At every time both
logs recorded, every signal that both hold (same ``<fmu>.<variable>``) is compared:

* numbers (Reals, Integers, Enumerations) pass when ``|a − b| ≤ atol + rtol·max(|a|, |b|)`` — symmetric, so A
  against B is B against A; Integers are subtracted exactly. NaN equals NaN and an infinity equals itself; a
  non-finite value against any other value is a difference beyond every tolerance (Δ = inf). With the
  defaults (0 and 0) values must be equal: the same doubles, except that -0.0 equals 0.0 and every NaN equals
  every NaN;
* Booleans and Strings pass when they are equal.

Per signal: the times compared, how many are beyond the tolerance, the largest |Δ| and |Δ|/max(|a|, |b|) and
their times, the first time beyond the tolerance and both values there.

The logs are **equal** (exit code 0) when every signal is in both, every signal is within the tolerance at every
common time, and both logs span the same simulated times (first and last recorded time); within that span
their times may differ (another step, ``record_every``, step control), and only the common times are compared.
Differences of the scenario's settings and start values and of the provenance (versions, FMU builds, BLAS,
CPU) are reported to explain a difference; they do not decide it: a change that moves no recorded signal
beyond the tolerance leaves the logs equal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any

from ..errors import SpacecosimError
from .export import rows
from .info import library_summary, text_table
from .reader import NS_PER_S, RunLog, Signal

DEFAULT_RTOL = 0.0
DEFAULT_ATOL = 0.0
NUMERIC = ("number", "integer")
_MISSING = object()


@dataclass
class SignalDiff:
    """How one signal of both logs compares over their common times."""

    signal: str
    type: str  # "number", "integer", "boolean" or "string" (A's; a type that differs in B is in ``note``)
    unit: str
    compared: int = 0  # common times at which both logs hold it
    beyond: int = 0  # of those, how many are beyond the tolerance
    max_abs: float | None = None  # largest |a − b| (None for Booleans and Strings)
    max_abs_at_s: float | None = None
    max_rel: float | None = None  # largest |a − b| / max(|a|, |b|)
    max_rel_at_s: float | None = None
    first_beyond_s: float | None = None  # the first common time beyond the tolerance
    a_there: Any = None  # the values of A and B at that time
    b_there: Any = None
    note: str = ""

    @property
    def ok(self) -> bool:
        return self.compared > 0 and self.beyond == 0


@dataclass(frozen=True)
class Difference:
    """One setting or provenance entry that differs: what, and its value in A and in B."""

    what: str
    a: Any
    b: Any


@dataclass(frozen=True)
class Side:
    """What one log is: its file, scenario, status and the times it recorded."""

    path: str
    scenario: str
    status: str
    times: int  # distinct simulated times with a message of an FMU
    start_s: float | None
    end_s: float | None


@dataclass
class DiffResult:
    """The comparison of log A with log B (``compare``)."""

    a: Side
    b: Side
    rtol: float
    atol: float
    common_times: int
    signals: list[SignalDiff]
    only_in_a: list[str]
    only_in_b: list[str]
    settings: list[Difference]
    provenance: list[Difference]
    notes: list[str] = field(default_factory=list)

    @property
    def same_span(self) -> bool:
        return (self.a.start_s, self.a.end_s) == (self.b.start_s, self.b.end_s)

    @property
    def equal(self) -> bool:
        """Equal within the tolerance: the same signals, the same span, every signal within it at common times."""
        return (not self.only_in_a and not self.only_in_b and self.same_span
                and all(s.ok for s in self.signals))

    @property
    def first_difference(self) -> SignalDiff | None:
        """The signal whose first time beyond the tolerance is the earliest (the first in recording order on a tie)."""
        beyond = [s for s in self.signals if s.first_beyond_s is not None]
        return min(beyond, key=lambda s: s.first_beyond_s) if beyond else None


# ----------------------------------------------------------------------------------------------- comparing


def compare(a: RunLog, b: RunLog, *, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> DiffResult:
    """Compare log ``a`` with log ``b`` (see the module docstring); ``SpacecosimError`` for a tolerance that is
    negative or not finite, or a message that does not decode."""
    for name, value in (("--rtol", rtol), ("--atol", atol)):
        if not (math.isfinite(value) and value >= 0):
            raise SpacecosimError(f"{name} must be a finite number ≥ 0, got {value!r}")
    signals_a = {s.key: s for s in a.signals()}
    signals_b = {s.key: s for s in b.signals()}
    common = [key for key in signals_a if key in signals_b]
    diffs, comparers = [], []
    for key in common:
        sa, sb = signals_a[key], signals_b[key]
        d = SignalDiff(key, sa.type, sa.unit, note=_described_differently(sa, sb))
        numeric = sa.type in NUMERIC and sb.type in NUMERIC
        if numeric:
            d.max_abs, d.max_rel = 0.0, 0.0
        diffs.append(d)
        comparers.append((key, _numbers(d, atol, rtol) if numeric else _equality(d)))
    frames_a, frames_b = iter_frames(a, a.signals()), iter_frames(b, b.signals())
    span_a, span_b, common_times = _Span(), _Span(), 0
    fa, fb = next(frames_a, None), next(frames_b, None)
    while fa is not None or fb is not None:
        if fb is None or (fa is not None and fa[0] < fb[0]):
            span_a.add(fa[0])
            fa = next(frames_a, None)
        elif fa is None or fb[0] < fa[0]:
            span_b.add(fb[0])
            fb = next(frames_b, None)
        else:
            span_a.add(fa[0])
            span_b.add(fb[0])
            common_times += 1
            values_a, values_b, t_s = fa[1], fb[1], fa[0] / NS_PER_S
            for key, check in comparers:
                va, vb = values_a.get(key, _MISSING), values_b.get(key, _MISSING)
                if va is not _MISSING and vb is not _MISSING:
                    check(va, vb, t_s)
            fa, fb = next(frames_a, None), next(frames_b, None)
    notes = [f"{d.signal}: at no time recorded in both logs" for d in diffs if d.compared == 0]
    return DiffResult(
        a=_side(a, span_a), b=_side(b, span_b), rtol=rtol, atol=atol, common_times=common_times, signals=diffs,
        only_in_a=[k for k in signals_a if k not in signals_b], only_in_b=[k for k in signals_b if k not in signals_a],
        settings=settings_differences(a, b), provenance=provenance_differences(a, b), notes=notes)


def iter_frames(log: RunLog, signals: Sequence[Signal]) -> Iterator[tuple[int, dict[str, Any]]]:
    """``(simulated time [ns], {signal key: value})`` per recorded time, in time order (``export.rows``)."""
    epoch = log.run.epoch_ns
    for log_time, _, values in rows(log, signals):
        yield log_time - epoch, values


class _Span:
    """The number of distinct times seen and the first and last of them [ns]."""

    __slots__ = ("count", "first", "last")

    def __init__(self):
        self.count, self.first, self.last = 0, None, None

    def add(self, t_ns: int) -> None:
        self.count += 1
        if self.first is None:
            self.first = t_ns
        self.last = t_ns


def _side(log: RunLog, span: _Span) -> Side:
    return Side(str(log.path), log.run.scenario_name, log.status, span.count,
                None if span.first is None else span.first / NS_PER_S,
                None if span.last is None else span.last / NS_PER_S)


def _numbers(d: SignalDiff, atol: float, rtol: float) -> Callable[[Any, Any, float], None]:
    """A check of two numbers at one time, accumulating into ``d`` (tolerance: module docstring)."""

    def check(a: Any, b: Any, t_s: float) -> None:
        d.compared += 1
        if a == b:
            return
        nan_a, nan_b = _nan(a), _nan(b)
        if nan_a and nan_b:
            return
        if not (nan_a or isinstance(a, int | float)) or not (nan_b or isinstance(b, int | float)):
            _beyond(d, a, b, t_s)  # not a number (a log whose schema and signal table disagree): unequal
            return
        if nan_a or nan_b or math.isinf(a) or math.isinf(b):  # against another value: beyond every tolerance
            delta = relative = math.inf
            beyond = True
        else:
            delta = abs(a - b)  # exact for Integers; overflows to inf for doubles far apart
            scale = max(abs(a), abs(b))  # > 0, as a != b
            relative = delta / scale
            beyond = not delta <= atol + rtol * scale
        if delta > d.max_abs:
            d.max_abs, d.max_abs_at_s = float(delta), t_s
        if relative > d.max_rel:
            d.max_rel, d.max_rel_at_s = float(relative), t_s
        if beyond:
            _beyond(d, a, b, t_s)

    return check


def _nan(value: Any) -> bool:
    """NaN, or no value at all (older JSON logs wrote null for NaN)."""
    return value is None or (isinstance(value, float) and math.isnan(value))


def _equality(d: SignalDiff) -> Callable[[Any, Any, float], None]:
    """A check of two Booleans or Strings (or values of two kinds) at one time: equal or not."""

    def check(a: Any, b: Any, t_s: float) -> None:
        d.compared += 1
        if a != b or type(a) is not type(b):
            _beyond(d, a, b, t_s)

    return check


def _beyond(d: SignalDiff, a: Any, b: Any, t_s: float) -> None:
    d.beyond += 1
    if d.first_beyond_s is None:
        d.first_beyond_s, d.a_there, d.b_there = t_s, a, b


def _described_differently(a: Signal, b: Signal) -> str:
    changed = [f"{what} {x or '-'} in A, {y or '-'} in B"
               for what, x, y in (("type", a.type, b.type), ("unit", a.unit, b.unit),
                                  ("causality", a.causality, b.causality)) if x != y]
    return "; ".join(changed)


# ----------------------------------------------------------------------------------------------- settings, provenance


def settings_differences(a: RunLog, b: RunLog) -> list[Difference]:
    """What the runs were asked to do, where it differs: the scenario's settings, the FMUs and their start
    values, connections and scheduled events."""
    ra, rb = a.run, b.run
    out = _differing([
        ("scenario", ra.scenario_name, rb.scenario_name),
        ("scenario file", ra.scenario_file, rb.scenario_file),
        ("epoch", ra.epoch_utc, rb.epoch_utc if rb.epoch_ns != ra.epoch_ns else ra.epoch_utc),
        ("start [s]", ra.start_ns / NS_PER_S, rb.start_ns / NS_PER_S),
        ("stop [s]", _seconds(ra.stop_ns), _seconds(rb.stop_ns)),
        ("stop when", ra.stop_when, rb.stop_when),
        ("step [s]", ra.step_ns / NS_PER_S, rb.step_ns / NS_PER_S),
        ("algorithm", ra.algorithm, rb.algorithm),
        ("record every", ra.record_every, rb.record_every),
    ])
    for name in _union(a.fmus, b.fmus):
        fa, fb = a.fmus.get(name), b.fmus.get(name)
        if fa is None or fb is None:
            out.append(Difference(f"FMU {name}", _present(fa), _present(fb)))
            continue
        out += _differing([(f"{name}: FMU", fa.reference, fb.reference),
                           (f"{name}: model", fa.model_name, fb.model_name),
                           (f"{name}: step multiple", fa.step_multiple, fb.step_multiple)])
        for key in _union(fa.parameters, fb.parameters):
            va, vb = fa.parameters.get(key, _MISSING), fb.parameters.get(key, _MISSING)
            if not _same(va, vb):
                out.append(Difference(f"{name}.{key} (start value)", _unset(va), _unset(vb)))
    connections_a = [f"{x} → {y}" for x, y in a.connections]
    connections_b = [f"{x} → {y}" for x, y in b.connections]
    out += _only("connection", connections_a, connections_b)
    events_a = [_event(e) for e in a.events]
    events_b = [_event(e) for e in b.events]
    out += _only("event", events_a, events_b)
    return out


def provenance_differences(a: RunLog, b: RunLog) -> list[Difference]:
    """Where the numbers were computed, where it differs (informational): versions, git revision, host, FMU
    builds, and the provenance record (BLAS libraries with kernel and threads, CPU, OS, environment)."""
    va, vb = a.run.versions, b.run.versions
    out = _differing([(key, va.get(key, "-"), vb.get(key, "-"))
                      for key in _union(va, vb) if key != "created_utc"])  # the time of writing always differs
    for name in (n for n in a.fmus if n in b.fmus):
        fa, fb = a.fmus[name], b.fmus[name]
        out += _differing([(f"{name}: GUID", fa.guid, fb.guid), (f"{name}: generated by", fa.generation_tool,
                                                                  fb.generation_tool),
                           (f"{name}: .fmu", fa.path, fb.path)])
    pa, pb = a.provenance, b.provenance
    if pa is None or pb is None:
        if pa is not pb:
            out.append(Difference("provenance record", _recorded(pa), _recorded(pb)))
        return out
    out += _differing([
        ("Python", pa.python, pb.python), ("numpy", pa.numpy_version, pb.numpy_version),
        ("scipy", pa.scipy_version, pb.scipy_version),
        ("threadpoolctl", pa.threadpoolctl_version, pb.threadpoolctl_version),
        ("CPU", pa.cpu_model, pb.cpu_model), ("machine", pa.machine, pb.machine),
        ("logical CPUs", pa.cpu_count, pb.cpu_count),
        ("CPU SIMD extensions", " ".join(pa.cpu_flags), " ".join(pb.cpu_flags)),
        ("OS", pa.platform, pb.platform), ("C library", pa.libc, pb.libc)])
    for key in _union(pa.environment, pb.environment):
        out += _differing([(f"${key}", pa.environment.get(key, "(not set)"), pb.environment.get(key, "(not set)"))])
    libraries_a, libraries_b = _libraries(pa.threadpools), _libraries(pb.threadpools)
    for label in _union(libraries_a, libraries_b):
        la, lb = libraries_a.get(label), libraries_b.get(label)
        if la is None or lb is None:
            out.append(Difference(f"{label} library", _library(la), _library(lb)))
            continue
        out += _differing([(f"{label} {_LIBRARY_FIELDS.get(key, key)}", la.get(key, "-"), lb.get(key, "-"))
                           for key in _union(la, lb) if key != "filepath"])
        out += _differing([(f"{label} file", PurePath(str(la.get("filepath", ""))).name,
                            PurePath(str(lb.get("filepath", ""))).name)])
    return out


_LIBRARY_FIELDS = {"architecture": "kernel", "num_threads": "threads", "internal_api": "implementation",
                   "threading_layer": "threading layer"}


def _libraries(threadpools: Sequence[Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """threadpoolctl's entries by a label that does not depend on where the environment is installed: the
    folder of the library (``numpy.libs``, ``scipy.libs``, ``lib``) and its API (``blas``, ``openmp``)."""
    out: dict[str, Mapping[str, Any]] = {}
    for entry in threadpools:
        folder = PurePath(str(entry.get("filepath", ""))).parent.name or "?"
        label = f"{entry.get('user_api', '?')} in {folder}"
        n = 1
        while (label if n == 1 else f"{label} #{n}") in out:
            n += 1
        out[label if n == 1 else f"{label} #{n}"] = entry
    return out


def _differing(entries: Sequence[tuple[str, Any, Any]]) -> list[Difference]:
    return [Difference(what, x, y) for what, x, y in entries if not _same(x, y)]


def _same(x: Any, y: Any) -> bool:
    """Equal values: numbers by value (a start value 1 is 1.0), anything else of the same type."""
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (x, y))
    return x == y and (numbers or type(x) is type(y))


def _only(what: str, a: Sequence[str], b: Sequence[str]) -> list[Difference]:
    return ([Difference(f"{what} {x}", "yes", "no") for x in a if x not in b]
            + [Difference(f"{what} {y}", "no", "yes") for y in b if y not in a])


def _union(a: Mapping | Sequence, b: Mapping | Sequence) -> list:
    return list(a) + [k for k in b if k not in a]


def _event(event) -> str:
    return f"at t = {event.at_ns / NS_PER_S:g} s: " + ", ".join(f"{k} = {v!r}" for k, v in event.changes.items())


def _seconds(ns: int | None) -> float | None:
    return None if ns is None else ns / NS_PER_S


def _present(record) -> str:
    return "present" if record is not None else "absent"


def _unset(value: Any) -> Any:
    return "(not set)" if value is _MISSING else value


def _recorded(record) -> str:
    return "recorded" if record is not None else "not recorded (an older log)"


def _library(entry: Mapping[str, Any] | None) -> str:
    return "not loaded" if entry is None else library_summary(entry)


# ----------------------------------------------------------------------------------------------- reporting


def to_data(result: DiffResult) -> dict[str, Any]:
    """The result as JSON-ready data (``--json``): non-finite numbers as the strings "nan", "inf", "-inf"."""
    first = result.first_difference
    data = {
        "equal": result.equal,
        "rtol": result.rtol, "atol": result.atol,
        "a": vars(result.a), "b": vars(result.b),
        "common_times": result.common_times, "same_span": result.same_span,
        "first_difference": None if first is None else {"signal": first.signal, "t_s": first.first_beyond_s},
        "signals": [{**vars(s), "ok": s.ok} for s in result.signals],
        "only_in_a": result.only_in_a, "only_in_b": result.only_in_b,
        "settings": [vars(d) for d in result.settings],
        "provenance": [vars(d) for d in result.provenance],
        "notes": result.notes,
    }
    return _finite(data)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def format_result(result: DiffResult, *, every_signal: bool = False) -> str:
    """The report of ``replay diff``: both logs, times, settings and provenance that differ, the table of the
    signals that differ (every signal with ``every_signal``), signals only in one log, the verdict."""
    lines = [f"replay diff  A {result.a.path}", f"             B {result.b.path}"]
    for name, side in (("A", result.a), ("B", result.b)):
        span = "no messages" if side.start_s is None else f"t = {side.start_s:g} s → {side.end_s:g} s"
        lines.append(f"  {name}  {side.scenario}, {side.status}, {side.times} recorded times, {span}")
    lines.append(f"  common times  {result.common_times} (A {result.a.times}, B {result.b.times})"
                 + ("" if result.same_span else "; the logs span different times"))
    lines.append(f"  tolerance     {_tolerance(result)}")
    for title, entries in (("settings that differ", result.settings),
                           ("provenance that differs (informational)", result.provenance)):
        if entries:
            lines += ["", title]
            rows_ = [("", "A", "B")] + [(d.what, _text(d.a), _text(d.b)) for d in entries]
            lines += text_table(rows_)
    shown = result.signals if every_signal else [s for s in result.signals if not s.ok]
    if shown:
        lines.append("")
        rows_ = [("signal", "unit", "compared", "beyond", "max |Δ|", "at t [s]", "max rel Δ", "at t [s]",
                  "first beyond [s]", "A there", "B there")]
        for s in shown:
            rows_.append((s.signal, s.unit or "-", str(s.compared), str(s.beyond), _number(s.max_abs),
                          _time(s.max_abs_at_s), _number(s.max_rel), _time(s.max_rel_at_s),
                          _time(s.first_beyond_s), _value(s, s.a_there), _value(s, s.b_there)))
        lines += text_table(rows_, right=set(range(2, 9)))
        lines += [f"  note: {s.signal}: {s.note}" for s in shown if s.note]
    for name, only in (("A", result.only_in_a), ("B", result.only_in_b)):
        if only:
            lines += ["", f"only in {name}  {len(only)} signal(s): " + ", ".join(only)]
    if result.notes:
        lines.append("")
        lines += [f"note: {note}" for note in result.notes]
    lines += ["", _verdict(result)]
    return "\n".join(lines)


def _verdict(result: DiffResult) -> str:
    signals = len(result.signals)
    if result.equal:
        exact = "identical" if result.rtol == 0 and result.atol == 0 else f"within {_tolerance(result)}"
        return f"EQUAL: {signals} signal(s) {exact} at {result.common_times} common time(s)"
    why = []
    beyond = [s for s in result.signals if s.beyond]
    if beyond:
        first = result.first_difference
        why.append(f"{len(beyond)} of {signals} signal(s) beyond {_tolerance(result)}, first {first.signal} at "
                   f"t = {first.first_beyond_s:g} s")
    unmatched = [s for s in result.signals if s.compared == 0]
    if unmatched:
        why.append(f"{len(unmatched)} signal(s) at no common time")
    if result.only_in_a or result.only_in_b:
        why.append(f"{len(result.only_in_a) + len(result.only_in_b)} signal(s) in one log only")
    if not result.same_span:
        why.append(f"A spans {_span(result.a)}, B {_span(result.b)}")
    return "DIFFERENT: " + "; ".join(why)


def _tolerance(result: DiffResult) -> str:
    text = f"|Δ| ≤ {result.atol:g} + {result.rtol:g}·max(|a|, |b|)"
    return text + (" (identical values)" if result.rtol == 0 and result.atol == 0 else "")


def _span(side: Side) -> str:
    return "no times" if side.start_s is None else f"t = {side.start_s:g} s → {side.end_s:g} s"


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _time(value: float | None) -> str:
    return "-" if value is None else f"{value:g}"


def _value(s: SignalDiff, value: Any) -> str:
    if s.first_beyond_s is None:
        return "-"
    return repr(value) if isinstance(value, float | str) else str(value)


def _text(value: Any) -> str:
    if value is None:
        return "-"
    return value if isinstance(value, str) else repr(value)
