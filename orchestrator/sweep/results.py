"""Results of a sweep: one record per case (JSON beside its MCAP log), the results table (CSV), resume by hash.

The case hash is the SHA-256 of the composed scenario (the merged TOML document of the scenario, its base and
includes, with ``--set`` and the case's overrides applied; ``[sweep]`` left out) and the GUID and file digest
of every FMU the case loads. The overrides are in the composed document already and are not hashed again: a
case that sets a parameter to the value the scenario gives it is the same case. Two cases with the same hash
compute the same thing, so a case whose hash has a finished record in the output
folder is not run again (unless ``--force``). A record is finished when its case ran to an end, including an
FMU error (it would fail again the same way); an interrupted case or one whose worker died is run again.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..model import Scenario, Value
from ..outcome import Status

HASH_FORMAT = "spacecosim-sweep-1"
FIXED_COLUMNS = ("status", "error", "wall_time_s", "attempts", "log", "hash")
CHECKPOINT_COLUMNS = ("resumed_from_s", "note")  # with --checkpoint-every
RESUMED = re.compile(r"\.resumed-([0-9]+)\.mcap")  # <case>.resumed-<n>.mcap: the n-th resumption of <case>.mcap


@dataclass
class CaseResult:
    """What one case did: its ``status`` (a run's, or ``died`` when its process died twice, ``timed out``, or
    ``pending``), outputs, log and timings."""

    case: str
    hash: str
    parameters: dict[str, Value]
    status: Status = Status.PENDING
    error: str = ""
    wall_time_s: float = 0.0  # process start to result, as the sweep saw it
    run_time_s: float = 0.0  # the run itself (RunSummary.wall_time_s)
    setup_time_s: float = 0.0  # of the run: its FMUs' instantiation and initialization (RunSummary.setup_time_s)
    log_path: str = ""
    outputs: dict[str, Value] = field(default_factory=dict)
    attempts: int = 0
    exit_codes: list[int] = field(default_factory=list)  # of worker processes that died
    pid: int | None = None  # of the case process that produced the result
    resumed_from_s: float | None = None  # --checkpoint-every: the simulated time its last run continued from
    resumed_from_log: str = ""  # the log holding that checkpoint
    note: str = ""  # e.g. why a checkpoint could not be used (the case restarted)
    sim_end_s: float | None = None  # the simulated time the run reached [s] (None in records of older versions)
    steps: int | None = None  # the macro steps the run took
    format: str = HASH_FORMAT

    def __post_init__(self) -> None:
        self.status = Status(self.status)

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def finished(self) -> bool:
        return self.status.finished

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "status": str(self.status)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CaseResult:
        """A stored result; a status this version does not know reads as ``pending`` (the case runs again)."""
        known = set(cls.__dataclass_fields__)
        fields = {k: v for k, v in data.items() if k in known}
        try:
            fields["status"] = Status(fields.get("status", Status.PENDING))
        except ValueError:
            fields["status"] = Status.PENDING
        return cls(**fields)


# ----------------------------------------------------------------------------------------------- hashing


_DIGESTS: dict[tuple[str, float, int], str] = {}


def file_digest(path: Path) -> str:
    """SHA-256 of a file, cached by (path, mtime, size) for the life of the process."""
    stat = path.stat()
    key = (str(path), stat.st_mtime, stat.st_size)
    if key not in _DIGESTS:
        sha = hashlib.sha256()
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                sha.update(block)
        _DIGESTS[key] = sha.hexdigest()
    return _DIGESTS[key]


def case_hash(scenario: Scenario) -> str:
    """The hash of what a case computes (its composed scenario and FMUs, see the module docstring); 16 hex."""
    document = {k: v for k, v in scenario.merged.items() if k != "sweep"}
    fmus = {name: {"guid": inst.model.guid, "sha256": file_digest(inst.model.path)}
            for name, inst in sorted(scenario.fmus.items())}
    payload = {"format": HASH_FORMAT, "scenario": document, "fmus": fmus}
    text = json.dumps(payload, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------------- records


class ResultStore:
    """The records of one output folder: ``<case>.json`` beside ``<case>.mcap``, looked up by hash."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def log_path(self, case_id: str) -> Path:
        return self.folder / f"{case_id}.mcap"

    def record_path(self, case_id: str) -> Path:
        return self.folder / f"{case_id}.json"

    def finished(self) -> dict[str, CaseResult]:
        """Finished records in the folder, by hash."""
        found: dict[str, CaseResult] = {}
        if not self.folder.is_dir():
            return found
        for path in sorted(self.folder.glob("*.json")):
            try:
                data = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and data.get("format") == HASH_FORMAT:
                try:
                    result = CaseResult.from_dict(data)
                except TypeError:  # a record missing fields: not a result of ours, the case runs again
                    continue
                if result.finished:
                    found[result.hash] = result
        return found

    def save(self, result: CaseResult) -> None:
        """Write a case's record atomically (a reader never sees half a file)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.record_path(result.case)
        staged = path.with_suffix(".json.tmp")
        staged.write_text(json.dumps(result.to_dict(), indent=1, default=str) + "\n")
        os.replace(staged, path)


def resumed_log(log: Path, n: int) -> Path:
    """``<case>.resumed-<n>.mcap``, beside ``<case>.mcap`` (``log``): the log of the n-th resumption."""
    return log.with_name(f"{log.stem}.resumed-{n}{log.suffix}")


def log_chain(log: Path) -> list[tuple[int, Path]]:
    """The logs of a case that exist: ``(0, <case>.mcap)`` and ``(n, <case>.resumed-<n>.mcap)``, by n."""
    found = [(0, log)] if log.exists() else []
    prefix = f"{log.stem}"
    if log.parent.is_dir():
        for path in log.parent.iterdir():
            if path.name.startswith(prefix):
                match = RESUMED.fullmatch(path.name[len(prefix):])
                if match:
                    found.append((int(match.group(1)), path))
    return sorted(found)


# ----------------------------------------------------------------------------------------------- table


def cell(value: Any) -> str:
    """A value as a CSV cell that reads back the same: repr for floats, true/false, empty for None."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def table_columns(results: Sequence[CaseResult], outputs: Sequence[str], checkpoints: bool = False) -> list[str]:
    parameters = list(dict.fromkeys(k for r in results for k in r.parameters))
    return ["case", *parameters, *outputs, *FIXED_COLUMNS, *(CHECKPOINT_COLUMNS if checkpoints else ())]


def table_rows(results: Iterable[CaseResult], outputs: Sequence[str],
               checkpoints: bool = False) -> list[dict[str, str]]:
    rows = []
    for r in results:
        row = {"case": r.case, **{k: cell(v) for k, v in r.parameters.items()},
               **{o: cell(r.outputs.get(o)) for o in outputs},
               "status": r.status, "error": r.error, "wall_time_s": f"{r.wall_time_s:.3f}",
               "attempts": str(r.attempts), "log": r.log_path, "hash": r.hash}
        if checkpoints:
            row.update(resumed_from_s=cell(r.resumed_from_s), note=r.note)
        rows.append(row)
    return rows


def write_table(path: Path, results: Sequence[CaseResult], outputs: Sequence[str], checkpoints: bool = False) -> Path:
    """Write the results table (one row per case, in case order) atomically; returns its path. With
    ``checkpoints`` (--checkpoint-every) it has the columns ``resumed_from_s`` and ``note`` too."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.with_name(path.name + ".tmp")
    # surrogateescape: a log path the file system gave as undecodable bytes is written back as those bytes
    with open(staged, "w", newline="", encoding="utf-8", errors="surrogateescape") as handle:
        writer = csv.DictWriter(handle, fieldnames=table_columns(results, outputs, checkpoints))
        writer.writeheader()
        writer.writerows(table_rows(results, outputs, checkpoints))
    os.replace(staged, path)
    return path
