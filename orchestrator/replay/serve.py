"""``replay serve``: play a log to the Foxglove app over the Foxglove WebSocket protocol (``foxglove-sdk``).

Every channel of the log is advertised with its topic, message encoding, schema (name, encoding, bytes) and
metadata exactly as recorded, and its messages are sent with their recorded ``log_time``, paced on log time
divided by the playback speed. The server advertises the SDK's *PlaybackControl* capability with the log's
time range, so the Foxglove app shows a playback bar: play, pause, seek and speed requests are answered here
(``on_playback_control_request``); it also advertises *Time* and broadcasts the playback position.

Playback starts shortly (0.3 s) after the first client subscribes to a channel, so that all of its
subscriptions are in place (or, with ``start_paused``, when a client presses play). At the end of the log the
server stays up (status *Ended*): a seek or play request replays it. The server listens on loopback by default;
``serve`` returns when interrupted (Ctrl-C), after stopping it.

Clients may offer the subprotocol ``foxglove.sdk.v1`` (the Foxglove app, the SDK's clients) or
``foxglove.websocket.v1`` (the same protocol under its first name: ``@foxglove/ws-protocol`` 0.8, Lichtblick):
the SDK's server listens on a loopback port of its own behind a relay (orchestrator/replay/relay.py) that
listens where asked and admits both.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from urllib.parse import urlencode

from ..errors import SpacecosimError
from .reader import LogMessage, RunLog
from .relay import Relay

LOOPBACK = ("127.0.0.1", "localhost", "::1")
APP = "https://app.foxglove.dev"  # the Foxglove web app, which opens a WebSocket data source from its URL
MIN_SPEED = 0.01
TIME_BROADCAST_S = 0.05  # wall seconds between broadcasts of the playback time
MAX_WAIT_S = 0.05  # the player re-checks for pause, seek and speed at least this often
AUTOPLAY_DELAY_S = 0.3  # after a client's first subscription, so that its other subscriptions are in place


@dataclass(frozen=True)
class ServeInfo:
    """Where the server listens, for the caller to print."""

    host: str
    port: int
    url: str
    app_url: str | None


class Player:
    """The playback state machine: a position in log time, a status and a speed, changed by the app's
    requests (server thread) and advanced by ``run`` (the calling thread)."""

    def __init__(self, log: RunLog, publish: Callable[[LogMessage], None], speed: float = 1.0):
        import foxglove.websocket as ws

        self._ws = ws
        self.log = log
        self.publish = publish
        self.start_ns = log.start_ns if log.start_ns is not None else log.run.epoch_ns
        self.end_ns = log.end_ns if log.end_ns is not None else self.start_ns
        self.speed = max(float(speed), MIN_SPEED)
        self.status = ws.PlaybackStatus.Paused
        self.position_ns = self.start_ns
        self.sent = 0
        self._cond = threading.Condition()
        self._seek_ns: int | None = self.start_ns
        self._anchor = (time.monotonic(), self.start_ns)
        self._server = None
        self._stopped = False
        self._autoplay_at: float | None = None

    # ---------------------------------------------------------------- requests (server thread)
    def attach(self, server) -> None:
        self._server = server

    def play_soon(self, delay_s: float = AUTOPLAY_DELAY_S) -> None:
        """Start playing ``delay_s`` wall seconds from now, unless a request comes first."""
        with self._cond:
            if self._autoplay_at is None and self.sent == 0:
                self._autoplay_at = time.monotonic() + delay_s

    def play(self) -> None:
        with self._cond:
            if self.status == self._ws.PlaybackStatus.Ended:
                self._seek_ns = self.start_ns
            self._set_status(self._ws.PlaybackStatus.Playing)

    def pause(self) -> None:
        with self._cond:
            self._set_status(self._ws.PlaybackStatus.Paused)

    def seek(self, log_time: int) -> None:
        with self._cond:
            self._seek_ns = min(max(int(log_time), self.start_ns), self.end_ns)
            self.position_ns = self._seek_ns
            if self.status == self._ws.PlaybackStatus.Ended:
                self.status = self._ws.PlaybackStatus.Paused
            self._cond.notify_all()

    def set_speed(self, speed: float) -> None:
        with self._cond:
            self.speed = max(float(speed), MIN_SPEED)
            self._anchor = (time.monotonic(), self.position_ns)
            self._cond.notify_all()

    def state(self, did_seek: bool = False, request_id: str | None = None):
        return self._ws.PlaybackState(status=self.status, current_time=self.position_ns,
                                      playback_speed=self.speed, did_seek=did_seek, request_id=request_id)

    def _set_status(self, status) -> None:
        self._autoplay_at = None
        if status == self._ws.PlaybackStatus.Playing and self.status != status:
            self._anchor = (time.monotonic(), self.position_ns)
        self.status = status
        self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    # ---------------------------------------------------------------- playback (calling thread)
    def run(self) -> None:
        """Play until ``stop`` (or KeyboardInterrupt in the calling thread)."""
        playing = self._ws.PlaybackStatus.Playing
        messages: Iterator[LogMessage] = iter(())
        pending: LogMessage | None = None
        last_time_broadcast = 0.0
        while True:
            with self._cond:
                if self._stopped:
                    return
                if self._seek_ns is not None:
                    messages = self.log.messages(start_ns=self._seek_ns)
                    pending = next(messages, None)
                    self.position_ns = self._seek_ns
                    self._anchor = (time.monotonic(), self._seek_ns)
                    self._seek_ns = None
                    self._broadcast_time()
                if self._autoplay_at is not None and time.monotonic() >= self._autoplay_at:
                    self._set_status(playing)
                    self._broadcast_state()
                if self.status != playing:
                    self._cond.wait(MAX_WAIT_S)
                    continue
                if pending is None:
                    self.status = self._ws.PlaybackStatus.Ended
                    self.position_ns = self.end_ns
                    self._broadcast_state()
                    print(f"end of the log (t = {self.log.sim_time_s(self.end_ns):g} s): {self.sent} messages "
                          "sent; seek or press play to replay, Ctrl-C to stop", file=sys.stderr, flush=True)
                    continue
                wall0, log0 = self._anchor
                wait = wall0 + (pending.log_time - log0) / 1e9 / self.speed - time.monotonic()
                if wait > 0:
                    self._cond.wait(min(wait, MAX_WAIT_S))
                    continue
                message = pending
                self.position_ns = message.log_time
            self.publish(message)
            self.sent += 1
            pending = next(messages, None)
            now = time.monotonic()
            if now - last_time_broadcast >= TIME_BROADCAST_S:
                last_time_broadcast = now
                self._broadcast_time()

    def _broadcast_time(self) -> None:
        if self._server is not None:
            self._server.broadcast_time(self.position_ns)

    def _broadcast_state(self) -> None:
        if self._server is not None:
            self._server.broadcast_playback_state(self.state())


def serve(log: RunLog, *, host: str = "127.0.0.1", port: int = 8765, speed: float = 1.0,
          start_paused: bool = False, on_ready: Callable[[ServeInfo], None] | None = None) -> int:
    """Serve ``log`` until interrupted; returns the number of messages sent. ``port`` 0 picks a free port;
    ``on_ready`` is called once the server listens."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise SpacecosimError(f"--port must be a whole number from 0 to 65535 (0: a free one), got {port!r:.40}")
    try:
        import foxglove
        from foxglove.websocket import Capability, PlaybackCommand, ServerListener
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise SpacecosimError(f"replay serve needs the foxglove-sdk package ({exc})") from None

    context = foxglove.Context()
    channels = {
        c.topic: foxglove.Channel(c.topic, schema=foxglove.Schema(name=c.schema_name, encoding=c.schema_encoding,
                                                                  data=c.schema_data) if c.schema_name else None,
                                  message_encoding=c.message_encoding, context=context,
                                  metadata=dict(c.metadata))
        for c in log.channels.values()}

    def publish(message: LogMessage) -> None:
        channels[message.channel.topic].log(message.data, log_time=message.log_time)

    player = Player(log, publish, speed)

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:  # noqa: ARG002 (SDK signature)
            if not start_paused and player.status == foxglove.websocket.PlaybackStatus.Paused:
                player.play_soon()

        def on_playback_control_request(self, request):
            did_seek = request.seek_time is not None
            if did_seek:
                player.seek(request.seek_time)
            if request.playback_speed and request.playback_speed > 0:
                player.set_speed(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                player.play()
            else:
                player.pause()
            return player.state(did_seek=did_seek, request_id=request.request_id)

    try:
        server = foxglove.start_server(
            name=f"spacecosim replay: {log.run.scenario_name}", host="127.0.0.1", port=0,
            capabilities=[Capability.Time, Capability.PlaybackControl], server_listener=Listener(),
            context=context, playback_time_range=(player.start_ns, player.end_ns))
    except Exception as exc:  # noqa: BLE001 - the SDK's errors are its own types
        raise SpacecosimError(f"cannot start the Foxglove WebSocket server: {exc}") from None
    relay = Relay(host, port, server.port)
    try:
        relay.start()
    except (OSError, OverflowError, ValueError) as exc:  # e.g. the port is taken, the host unknown
        server.stop()
        raise SpacecosimError(f"cannot listen on {host}:{port}: {getattr(exc, 'strerror', None) or exc}") from None
    player.attach(server)
    try:
        if on_ready is not None:
            shown = f"[{host}]" if ":" in host else host
            url = f"ws://{shown}:{relay.port}"
            app_url = f"{APP}?{urlencode({'ds': 'foxglove-websocket', 'ds.url': url})}"
            on_ready(ServeInfo(host, relay.port, url, app_url))
        player.run()
    except KeyboardInterrupt:
        pass
    finally:
        player.stop()
        relay.stop()
        server.stop()
    return player.sent
