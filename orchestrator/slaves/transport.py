"""The channel between the master and an FMU's worker process: values in shared memory, one byte to wake.

Shared by both ends (``isolated`` in the master, ``worker`` in the worker process), so it imports the standard
library only. Three things cross between the two processes:

- **Values** live in one shared mapping (``SharedMemory``: an anonymous ``memfd`` on Linux, a temporary file
  elsewhere), laid out by the master: the step's start time and size, a dirty flag per port (set by the master
  when it changes a port's values), the FMU's log tail (``SharedLog``, written as the FMU logs so that it
  survives a crash), a string area, and the value arrays of every numeric port at offsets the master chose. The
  master's and the worker's ``Port.values`` are the same memory: the worker's fmi2Get* writes where the master
  reads, the master writes inputs where the worker's fmi2Set* reads (fmi3Get*/fmi3Set* for an FMI 3.0 FMU).
- **Wake-ups and replies** are bytes on two pipes (master → worker commands, worker → master replies): a step
  is one byte each way (``STEP``, then ``OK`` or ``ENDED``). Pipes were measured against eventfd, a socket pair
  and a futex (docs/benchmarks.md): a round trip costs about 5 µs like eventfd, a pipe's end of file tells
  each side at once that the other has gone, and one ordered stream carries the slow path too.
- **Slow calls** (set-up, parameters, events, ``get_values``, errors) are frames ``op, u32 length, pickle`` on
  the same pipes, so that the FMI order of the master's calls is kept.
"""

from __future__ import annotations

import contextlib
import ctypes
import mmap
import os
import pickle
import struct
import sys
import tempfile
from collections import deque

# ---------------------------------------------------------------------------------------------- frames
# master → worker
STEP = b"S"  # step from times[0] by times[1]; reply OK/ENDED with every every-step port filled in
GET = b"G"  # u16 port index follows: read that port into shared memory; reply OK
REFRESH = b"A"  # read every every-step port into shared memory; reply OK
STRINGS = b"T"  # u32 length + pickle {port index: [bytes | None, ...]}: String values set since the last call
CALL = b"C"  # u32 length + pickle (method, args): a slow call; reply RESULT or FAILED
SAVE = b"V"  # u32 key follows: fmi2GetFMUstate into that saved state (sent ahead of the next command); reply OK
# worker → master
OK = b"0"
ENDED = b"E"  # the step ended the run (Discard with Terminated); the every-step ports are filled in
OVERFLOW = b"s"  # like OK, but the string values did not fit the string area: u32 length + pickle of them
OVERFLOW_ENDED = b"e"
RESULT = b"R"  # u32 length + pickle of the call's result
FAILED = b"!"  # u32 length + pickle (fmu, call, time_s, status, log tail): an FmuError in the worker

# The FMI calls a slow call makes, for errors, are the version table's (``FmiVersion.calls``, orchestrator/slaves/
# fmi.py): a CALL's method names its operation ("step": STEP's; GET's and REFRESH's: ``FmiVersion.get_call``).

_LENGTH = struct.Struct("<I")
_INDEX = struct.Struct("<H")
_NONE = 0xFFFFFFFF  # the length of a NULL string

# ---------------------------------------------------------------------------------------------- layout
TIMES_OFFSET = 0  # f64 time_s, f64 step_s
DIRTY_OFFSET = 64  # u8 per port: the master changed its values since the worker last set them
MAX_PORTS = 4096
LOG_OFFSET = DIRTY_OFFSET + MAX_PORTS  # u32 active slot, u32 length × 2, then two slots
LOG_SLOT_BYTES = 8192
STRING_OFFSET = LOG_OFFSET + 16 + 2 * LOG_SLOT_BYTES
STRING_BYTES = 256 * 1024
VALUES_OFFSET = STRING_OFFSET + STRING_BYTES
SIZE_BYTES = 64 * 1024 * 1024  # sparse: only the pages written take memory
LOG_SEPARATOR = "\x00"


class SharedMemory:
    """The shared mapping of one worker (created by the master, opened by the worker from its descriptor)."""

    def __init__(self, fd: int | None = None):
        if fd is None:
            fd = _anonymous_file(SIZE_BYTES)
        self.fd = fd
        self.map = mmap.mmap(fd, SIZE_BYTES)
        self.times = (ctypes.c_double * 2).from_buffer(self.map, TIMES_OFFSET)
        self.dirty = (ctypes.c_ubyte * MAX_PORTS).from_buffer(self.map, DIRTY_OFFSET)
        self._log_header = (ctypes.c_uint32 * 3).from_buffer(self.map, LOG_OFFSET)
        self._next = VALUES_OFFSET

    def allocate(self, nbytes: int) -> int:
        """The offset of ``nbytes`` of fresh value memory (8-byte aligned; the master lays out, never frees)."""
        offset = self._next
        self._next = offset + (nbytes + 7) // 8 * 8
        if self._next > SIZE_BYTES:
            raise MemoryError(f"more than {SIZE_BYTES - VALUES_OFFSET} bytes of ports for one FMU")
        return offset

    def array(self, ctype, count: int, offset: int):
        """A ctypes array of ``count`` ``ctype`` at ``offset`` in the mapping."""
        return (ctype * count).from_buffer(self.map, offset)

    # -------------------------------------------------------------------- strings
    def write_strings(self, values: list[bytes | None]) -> bool:
        """Pack String values into the string area; False when they do not fit (then they go by pipe)."""
        parts = [_LENGTH.pack(_NONE) if v is None else _LENGTH.pack(len(v)) + v for v in values]
        data = b"".join(parts)
        if len(data) > STRING_BYTES:
            return False
        self.map[STRING_OFFSET:STRING_OFFSET + len(data)] = data
        return True

    def read_strings(self, count: int) -> list[bytes | None]:
        """The ``count`` String values packed by ``write_strings``."""
        values: list[bytes | None] = []
        position = STRING_OFFSET
        data = self.map
        for _ in range(count):
            (length,) = _LENGTH.unpack_from(data, position)
            position += 4
            if length == _NONE:
                values.append(None)
            else:
                values.append(data[position:position + length])
                position += length
        return values

    # -------------------------------------------------------------------- the log tail
    def write_log(self, lines) -> None:
        """Store the log tail in the inactive slot, then make it the active one (a crash mid-write keeps the
        previous tail)."""
        data = LOG_SEPARATOR.join(lines).encode("utf-8", "replace")[-LOG_SLOT_BYTES:]
        header = self._log_header
        slot = 1 - header[0]
        start = LOG_OFFSET + 16 + slot * LOG_SLOT_BYTES
        self.map[start:start + len(data)] = data
        header[1 + slot] = len(data)
        header[0] = slot

    def read_log(self) -> list[str]:
        """The log tail last stored by ``write_log``."""
        header = self._log_header
        slot = header[0]
        start = LOG_OFFSET + 16 + slot * LOG_SLOT_BYTES
        data = self.map[start:start + header[1 + slot]].decode("utf-8", "replace")
        return [line for line in data.split(LOG_SEPARATOR) if line]

    def close(self) -> None:
        """Unmap (once no ctypes array points into the mapping any more) and close the descriptor."""
        del self.times, self.dirty, self._log_header
        with contextlib.suppress(BufferError):  # a port array still points into it: it goes with the process
            self.map.close()
        os.close(self.fd)


class SharedLog(deque):
    """The FMU's log tail (a deque of its last lines) that also writes itself into shared memory at every
    line, so that the master can read it after the worker died."""

    def __init__(self, memory: SharedMemory, maxlen: int):
        super().__init__(maxlen=maxlen)
        self._memory = memory

    def append(self, line: str) -> None:
        super().append(line)
        self._memory.write_log(self)


def _anonymous_file(size: int) -> int:
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("spacecosim-fmu", os.MFD_CLOEXEC)
    else:  # pragma: no cover - not Linux
        with tempfile.TemporaryFile(dir="/dev/shm" if os.path.isdir("/dev/shm") else None) as handle:
            fd = os.dup(handle.fileno())
    os.ftruncate(fd, size)
    return fd


# ---------------------------------------------------------------------------------------------- pipe I/O


def write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` (a pipe write may be cut short by a signal)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def read_exact(fd: int, count: int) -> bytes:
    """Read exactly ``count`` bytes; ``EOFError`` when the other end has gone."""
    chunks = []
    while count:
        chunk = os.read(fd, count)
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        count -= len(chunk)
    return b"".join(chunks)


def frame(op: bytes, payload: object) -> bytes:
    """``op``, the pickle's length and the pickle of ``payload``."""
    data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    return op + _LENGTH.pack(len(data)) + data


def read_payload(fd: int) -> object:
    """The pickle after an op byte (its length first)."""
    (length,) = _LENGTH.unpack(read_exact(fd, 4))
    return pickle.loads(read_exact(fd, length))


def port_index(index: int) -> bytes:
    return _INDEX.pack(index)


def read_port_index(fd: int) -> int:
    return _INDEX.unpack(read_exact(fd, 2))[0]


def state_key(key: int) -> bytes:
    return _LENGTH.pack(key)


def read_state_key(fd: int) -> int:
    return _LENGTH.unpack(read_exact(fd, 4))[0]


def python_identity() -> dict[str, object]:
    """What the worker tells the master about itself."""
    return {"pid": os.getpid(), "executable": sys.executable, "version": sys.version.split()[0]}
