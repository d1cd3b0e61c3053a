"""Checkpoints: the whole state of a run at a communication point, stored in its own MCAP log, to resume from.

``spacecosim run --checkpoint-every SECONDS`` writes, at the first step end at or after every multiple of
SECONDS of simulated time, one MCAP attachment named ``checkpoint/<t_ns>`` (media type and names:
``logformat.CHECKPOINT_*``) holding a ``Checkpoint`` as JSON: every FMU's serialized state (FMI 2.0 §2.1.8,
``fmi2SerializeFMUstate``, base64), the master's own state (the algorithm's value arrays, the step counter
and time, the scheduled events still to come, the ``when`` events not applied yet, the adaptive step size,
which outputs were already warned non-finite) and a digest of the scenario.
``spacecosim run SCENARIO --resume LOG`` loads the same scenario (the digest must match), starts the FMUs as a
run does, restores the last checkpoint of LOG into them and runs on into a new log: the results are those of
the run that was never interrupted, bit for bit (tests/orchestrator/test_checkpoint.py). Attachments are read
record by record, so a log cut short by a crash or a kill still gives its last complete checkpoint.

Every checkpoint read is checked against its attachment's CRC-32 (MCAP: over every field of the record before
it; the writer always fills it in), and its name against the time it holds. A damaged checkpoint is never
used: the run resumes from the last one before it that is intact, and ``find_checkpoint`` says so in a note;
a log whose checkpoints are all damaged is refused (``CheckpointError``).
"""

from __future__ import annotations

import base64
import hashlib
import json
import mmap
import os
import struct
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .errors import CheckpointError
from .logformat import CHECKPOINT_FORMAT, CHECKPOINT_MEDIA_TYPE, CHECKPOINT_PREFIX
from .mcapfile import MAGIC, RECORD_HEADER, Opcode, walk_records
from .model import NS_PER_S, Scenario

# the fields of a Checkpoint that hold roles' exported states (AlgorithmState, StepperState, ScheduledState,
# TriggeredState, NonFiniteState)
ROLE_FIELDS = ("ports", "pending_events", "step_ns", "steps_rejected", "peak_slopes", "previous_step_s", "warned",
               "waiting_triggers")


@dataclass
class Checkpoint:
    """The state of a run after ``k`` steps, at ``t_ns``."""

    scenario_digest: str
    k: int
    t_ns: int
    slaves: dict[str, bytes]  # serialized FMU states, by instance name
    # The roles' own states (each role's ``export_state``, under its names: ROLE_FIELDS)
    ports: list[list[Any]]  # the algorithm's value arrays (outputs, inputs of each link, in order)
    pending_events: int = 0  # how many scheduled events were still to come
    step_ns: int | None = None  # the adaptive stepper's next step
    steps_rejected: int = 0
    peak_slopes: list[float] = field(default_factory=list)  # its last accepted step's mean slopes (peak_tolerance)
    previous_step_s: float = 0.0  # and that step's length [s] (0: none, as in checkpoints written before)
    warned: list[list[str]] = field(default_factory=list)  # [fmu, variable] already warned non-finite
    warnings: list[str] = field(default_factory=list)  # the run's own: its summary's warnings so far
    waiting_triggers: list[int] = field(default_factory=list)  # indices of the 'when' events not applied yet
    format: int = CHECKPOINT_FORMAT
    source: Path | None = field(default=None, compare=False)  # the log it was read from (not stored)

    def role_states(self) -> dict[str, Any]:
        """The fields the roles exported (algorithm, step controller, manipulators, observers), by name: what
        each role's ``import_state`` picks its own from."""
        return {name: getattr(self, name) for name in ROLE_FIELDS}

    def to_bytes(self) -> bytes:
        data = asdict(self)
        del data["source"]
        data["slaves"] = {name: base64.b64encode(state).decode("ascii") for name, state in self.slaves.items()}
        data["ports"] = [[_encode(value) for value in values] for values in self.ports]
        return json.dumps(data).encode("utf-8")

    @classmethod
    def from_bytes(cls, data: bytes, where: str) -> Checkpoint:
        try:
            raw = json.loads(data)
            if raw.pop("format", None) != CHECKPOINT_FORMAT:
                raise ValueError(f"not a checkpoint of format {CHECKPOINT_FORMAT}")
            raw["slaves"] = {name: base64.b64decode(state) for name, state in raw["slaves"].items()}
            raw["ports"] = [[_decode(value) for value in values] for values in raw["ports"]]
            return cls(**raw)
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise CheckpointError(f"{where}: a damaged checkpoint ({exc})") from None


def _encode(value: Any) -> Any:
    return {"b64": base64.b64encode(value).decode("ascii")} if isinstance(value, bytes) else value


def _decode(value: Any) -> Any:
    return base64.b64decode(value["b64"]) if isinstance(value, dict) else value


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 over the merged scenario document and the FMUs' GUIDs: what a resumed run must share."""
    sha = hashlib.sha256(json.dumps(scenario.merged, sort_keys=True, default=str).encode())
    for name, instance in sorted(scenario.fmus.items()):
        sha.update(f"{name}={instance.model.guid};".encode())
    return sha.hexdigest()


def require_serializable(scenario: Scenario) -> None:
    """``CheckpointError`` naming every FMU whose model description does not let its state be serialized."""
    unable = [f"{name} ({i.model.model_name})" for name, i in scenario.fmus.items()
              if not (i.model.can_get_and_set_state and i.model.can_serialize_state)]
    if unable:
        raise CheckpointError("checkpoints need FMUs that can serialize their state (canGetAndSetFMUstate and "
                              f"canSerializeFMUstate); these cannot: {', '.join(unable)}")


def last_checkpoint(log: Path) -> Checkpoint:
    """The last intact checkpoint in a log (also one cut short); ``CheckpointError`` if it has none."""
    return find_checkpoint(log)[0]


@dataclass(frozen=True)
class _Found:
    """One checkpoint attachment of a log: its name and place, and its data or what is wrong with it."""

    name: str
    offset: int
    data: bytes | None
    damage: str = ""


def find_checkpoint(log: Path) -> tuple[Checkpoint, list[str]]:
    """The last intact checkpoint of a log and the notes on the damaged ones after it (each named, with why
    it cannot be used); ``CheckpointError`` when the log has no checkpoint, or none intact."""
    found, broken = _checkpoint_attachments(Path(log))
    if not found:
        raise CheckpointError(f"{log}: the log has no checkpoint (run with --checkpoint-every SECONDS)"
                              + (f"; {broken}" if broken else ""))
    damaged: list[str] = []
    for entry in reversed(found):
        where = f"{log}: {entry.name or 'a checkpoint'} (byte {entry.offset})"
        if entry.data is not None:
            try:
                checkpoint = Checkpoint.from_bytes(entry.data, where)
                if entry.name != f"{CHECKPOINT_PREFIX}{checkpoint.t_ns}":
                    raise CheckpointError(f"{where}: a damaged checkpoint (its name does not match the time it holds, "
                                          f"{checkpoint.t_ns} ns)")
            except CheckpointError as exc:
                damaged.append(str(exc))
                continue
            checkpoint.source = Path(log)
            notes = [f"{text}: not used; resumed from the last intact checkpoint before it, {entry.name} (t = "
                     f"{checkpoint.t_ns / NS_PER_S:.10g} s)" for text in reversed(damaged)]
            return checkpoint, notes + ([broken] if broken else [])
        damaged.append(f"{where}: a damaged checkpoint ({entry.damage})")
    raise CheckpointError(f"{log}: every checkpoint of the log is damaged, none can be resumed from: "
                          + "; ".join(reversed(damaged)))


def _checkpoint_attachments(log: Path) -> tuple[list[_Found], str]:
    """The checkpoint attachments of an MCAP log in file order, each checked against its CRC-32, and a note
    when the records of a finished log cannot be followed to its end (damage that may hide a checkpoint).

    The records outside chunks are followed by their lengths (``mcapfile.walk_records``: chunks are skipped, not
    decompressed) up to the
    end of the data section, or up to where the framing breaks: the last complete record of a log cut short,
    or a record whose length or opcode a flipped bit changed. Checkpoint records are also found by their
    names anywhere in the file (one pass of ``find``) and kept when their CRC holds, so that damage elsewhere,
    before a checkpoint or in a length that makes the framing jump, never hides an intact one.
    An attachment counts as a checkpoint by its name or its media type, so that one whose name a flipped bit
    changed is still reported.
    """
    try:
        with open(log, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            if size == 0:
                return [], ""
            with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
                found: list[_Found] = []
                broken = ""
                mcap = data[:len(MAGIC)] == MAGIC
                walk = walk_records(data, size) if mcap else None
                for offset, opcode, length in walk.records if walk else ():
                    if opcode == Opcode.ATTACHMENT:
                        body = data[offset + RECORD_HEADER.size:offset + RECORD_HEADER.size + length]
                        entry = _attachment(body, offset)
                        if entry is not None:
                            found.append(entry)
                # a record cut short (a kill), or damaged: in a finished log (closing magic), damage
                if walk and walk.broken_at is not None and data[size - len(MAGIC):] == MAGIC:
                    broken = (f"{log}: the log is damaged at byte {walk.broken_at} (a record there claims more "
                              "bytes than the file holds); a checkpoint after it may be lost")
                known = {entry.offset for entry in found}  # and those a damaged length made it jump over
                found += [entry for entry in _intact_beyond(data, len(MAGIC) if mcap else 0)
                          if entry.offset not in known]
                found.sort(key=lambda entry: entry.offset)
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{log}: cannot read the log ({getattr(exc, 'strerror', None) or exc})") from None
    if not mcap and not found:
        raise CheckpointError(f"{log}: not an MCAP log (it does not start with the MCAP magic)")
    return found, broken


_UNPARSED = "its record does not parse"
_NAME_AT = RECORD_HEADER.size + 16 + 4  # an attachment's name: after opcode, length, log_time, create_time, its length


def _intact_beyond(data, start: int) -> list[_Found]:
    """Checkpoint attachment records at or after ``start`` found by their names (``checkpoint/``), kept when
    their fields parse to the record's length (intact, or failing their CRC: a damaged checkpoint); what
    does not parse there cannot be told to be a record at all."""
    found, size, prefix = [], len(data), CHECKPOINT_PREFIX.encode()
    at = data.find(prefix, start + _NAME_AT)
    while at != -1:
        record = at - _NAME_AT
        if data[record] == Opcode.ATTACHMENT:
            (length,) = struct.unpack_from("<Q", data, record + 1)
            if length <= size - record - RECORD_HEADER.size:
                entry = _attachment(data[record + RECORD_HEADER.size:record + RECORD_HEADER.size + length], record)
                if entry is not None and entry.damage != _UNPARSED:  # intact, or a whole record failing its CRC
                    found.append(entry)
        at = data.find(prefix, at + 1)
    return found


def _attachment(body: bytes, offset: int) -> _Found | None:
    """A checkpoint attachment's record body (MCAP: log_time, create_time, name, media_type, data, crc) checked;
    None for an attachment that is not a checkpoint."""
    name = media_type = ""
    data, crc, intact = b"", 0, False
    try:  # each field in turn: what parsed before a field that does not still names the record
        at = 16
        (name_length,) = struct.unpack_from("<I", body, at)
        name = body[at + 4:at + 4 + name_length].decode("utf-8", "replace")
        at += 4 + name_length
        (media_length,) = struct.unpack_from("<I", body, at)
        media_type = body[at + 4:at + 4 + media_length].decode("utf-8", "replace")
        at += 4 + media_length
        (data_length,) = struct.unpack_from("<Q", body, at)
        at += 8
        data = body[at:at + data_length]
        at += data_length
        (crc,) = struct.unpack_from("<I", body, at)
        intact = at + 4 == len(body)
    except (struct.error, OverflowError):  # a field cut, or a length beyond any offset
        intact = False
    if not (name.startswith(CHECKPOINT_PREFIX) or media_type == CHECKPOINT_MEDIA_TYPE):
        return None
    if not intact:
        return _Found(name, offset, None, _UNPARSED)
    if crc == 0:
        return _Found(name, offset, None, "its CRC-32 is 0, not computed, so it cannot be told intact")
    actual = zlib.crc32(memoryview(body)[:-4])
    if actual != crc:
        return _Found(name, offset, None, f"it fails its CRC-32: {actual:08x} against {crc:08x} stored")
    return _Found(name, offset, data)
