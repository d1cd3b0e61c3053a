"""A relay in front of the Foxglove SDK's WebSocket server that also admits ``foxglove.websocket.v1`` clients.

The SDK's server (foxglove-sdk 0.30) completes the WebSocket handshake only for the subprotocol
``foxglove.sdk.v1`` and answers HTTP 400 to a client that offers ``foxglove.websocket.v1``, the name under which
the same protocol was published first (Foxglove's ws-protocol specification; the SDK renamed it without
changing a message) and which ``@foxglove/ws-protocol`` 0.8's client and the viewers built on it (Lichtblick,
older Foxglove Studio) offer. The relay listens where ``replay serve`` was asked to; for each connection it
reads the client's HTTP upgrade request, and when the client offers ``foxglove.websocket.v1`` but not
``foxglove.sdk.v1`` it asks the SDK's server (on a loopback port of its own) for ``foxglove.sdk.v1`` and
names the subprotocol ``foxglove.websocket.v1`` again in the server's answer. Everything else — the other
headers, the key and its accept value (RFC 6455 §4.2.2: computed from the key alone), every frame after the
handshake in both directions — passes unchanged, byte for byte.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import threading
from collections.abc import Callable

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"
MAX_HEAD_BYTES = 64 * 1024  # an HTTP request or response head longer than this is refused
HEAD_TIMEOUT_S = 10.0  # a request or response head not complete by then: the connection is closed
_PROTOCOL_HEADER = re.compile(rb"^sec-websocket-protocol:(.*)$", re.IGNORECASE | re.MULTILINE)


def offered(head: bytes) -> list[str]:
    """The subprotocols a client's upgrade request offers, in its order (every ``Sec-WebSocket-Protocol`` line)."""
    return [name.strip() for value in _PROTOCOL_HEADER.findall(head)
            for name in value.decode("latin-1").split(",") if name.strip()]


def rename_protocol(head: bytes, name: str) -> bytes:
    """The HTTP head with every ``Sec-WebSocket-Protocol`` line replaced by one naming ``name`` only."""
    lines = head.split(b"\r\n")
    kept = [line for line in lines if not _PROTOCOL_HEADER.match(line)]
    at = next(i for i, line in enumerate(lines) if _PROTOCOL_HEADER.match(line))
    kept.insert(at, b"Sec-WebSocket-Protocol: " + name.encode("latin-1"))
    return b"\r\n".join(kept)


async def _read_head(reader: asyncio.StreamReader) -> tuple[bytes, bytes] | None:
    """(head up to and without the blank line, what was read after it), or None at EOF, when too long or too
    slow (``HEAD_TIMEOUT_S``)."""
    data = b""
    deadline = asyncio.get_running_loop().time() + HEAD_TIMEOUT_S
    while b"\r\n\r\n" not in data:
        try:
            async with asyncio.timeout_at(deadline):
                chunk = await reader.read(4096)
        except (TimeoutError, ConnectionError):
            return None
        if not chunk or len(data) + len(chunk) > MAX_HEAD_BYTES:
            return None
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    return head, rest


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    with contextlib.suppress(ConnectionError, asyncio.CancelledError):
        while chunk := await reader.read(65536):
            writer.write(chunk)
            await writer.drain()
    with contextlib.suppress(Exception):
        writer.close()


class Relay:
    """Serve ``(host, port)`` and relay every connection to the SDK's server on ``127.0.0.1:sdk_port``, in a
    thread of its own (``start`` returns once it listens, ``stop`` ends it and its connections)."""

    def __init__(self, host: str, port: int, sdk_port: int) -> None:
        self.host, self.requested_port, self.sdk_port = host, port, sdk_port
        self.port: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stop: Callable[[], None] | None = None

    def start(self) -> None:
        """Listen; raises ``OSError`` when the address cannot be had (the port is taken, the host unknown, …),
        ``OverflowError``/``ValueError`` for a port out of 0–65535."""
        self._thread = threading.Thread(target=self._run, name="foxglove-relay", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop)
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - told to ``start``, which raises it in the caller's thread
            self._error = self._error or exc
        finally:
            self._ready.set()  # ``start`` never waits for a thread that has ended

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        done = asyncio.Event()
        tasks: set[asyncio.Task] = set()

        async def connection(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            task = asyncio.current_task()
            tasks.add(task)
            try:
                await self._relay(reader, writer)
            except OSError:  # a peer went away (reset, broken pipe): only this connection ends
                pass
            except asyncio.CancelledError:
                # ``stop`` cancels the open connections. Ending normally here matters: on Python 3.11 the
                # server's done-callback calls ``task.exception()``, which raises for a cancelled task and
                # prints "Exception in callback … CancelledError" with a traceback (fixed in 3.12).
                pass
            finally:
                tasks.discard(task)
                with contextlib.suppress(Exception):
                    writer.close()

        try:
            server = await asyncio.start_server(connection, self.host, self.requested_port)
        except (OSError, OverflowError, ValueError) as exc:  # taken, unknown host, a port out of 0-65535
            self._error = exc
            self._ready.set()
            return
        self.port = server.sockets[0].getsockname()[1]
        self._stop = done.set
        self._ready.set()
        async with server:
            await done.wait()
            server.close()
            for task in list(tasks):
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _relay(self, client_reader: asyncio.StreamReader, client_writer: asyncio.StreamWriter) -> None:
        request = await _read_head(client_reader)
        if request is None:
            return
        head, rest = request
        protocols = offered(head)
        legacy = LEGACY_SUBPROTOCOL in protocols and SDK_SUBPROTOCOL not in protocols
        if legacy:
            head = rename_protocol(head, SDK_SUBPROTOCOL)
        try:
            server_reader, server_writer = await asyncio.open_connection("127.0.0.1", self.sdk_port)
        except OSError:
            client_writer.write(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n\r\n")
            return
        try:
            server_writer.write(head + b"\r\n\r\n" + rest)
            answer = await _read_head(server_reader)
            if answer is None:
                return
            response, after = answer
            if legacy and offered(response) == [SDK_SUBPROTOCOL]:
                response = rename_protocol(response, LEGACY_SUBPROTOCOL)
            client_writer.write(response + b"\r\n\r\n" + after)
            await client_writer.drain()
            await asyncio.gather(_pipe(client_reader, server_writer), _pipe(server_reader, client_writer))
        finally:
            with contextlib.suppress(Exception):
                server_writer.close()
