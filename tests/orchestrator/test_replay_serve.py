"""``spacecosim replay serve``: a WebSocket client (``websockets``) on loopback connects with the Foxglove
subprotocol, gets the server info (playback control and time range), the channels of the log with their
schemas as recorded, subscribes and receives messages; pause, seek and Ctrl-C behave."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

websockets = pytest.importorskip("websockets")

SCENARIO = """
[simulation]
name = "serve-osc"
epoch = "2010-03-01T00:00:00Z"
stop = 2.0
step = 0.01

[fmus.a]
fmu = "{fmu}"
[fmus.a.parameters]
x0 = 1.0

[[events]]
at = 1.0
set = {{ "a.u" = 1.0 }}
"""
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01  # server → client binary opcode: subscription id (u32), log time (u64), payload


@pytest.fixture(scope="module")
def log(tmp_path_factory, linear_fmu) -> Path:
    tmp = tmp_path_factory.mktemp("serve")
    scenario = tmp / "serve.toml"
    scenario.write_text(SCENARIO.format(fmu=linear_fmu))
    path = tmp / "serve.mcap"
    done = run_cli("run", str(scenario), "--log", str(path), "-q", timeout_s=120)
    assert done.returncode == 0, done.stderr
    return path


def _start(log: Path, *args: str) -> tuple[subprocess.Popen, int]:
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "replay", "serve", str(log), "--port", "0",
                                *args], cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    assert line.startswith("serving "), line + process.stderr.read()
    port = int(line.split("ws://127.0.0.1:")[1].split()[0])
    return process, port


def _stop(process: subprocess.Popen) -> tuple[int, str, str]:
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=30)
    return process.returncode, out, err


async def _session(port: int, wanted: int, control=None) -> tuple[dict, dict, list[tuple[int, int, bytes]]]:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                  close_timeout=1) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info, channels, received = None, {}, []
        while len(received) < wanted:
            frame = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    info = op
                elif op["op"] == "advertise":
                    channels.update({c["id"]: c for c in op["channels"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": cid, "channelId": cid} for cid in channels]}))
            elif frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                received.append((subscription, log_time, bytes(frame[13:])))
        return info, channels, received


def test_serve_advertises_the_log_channels_and_plays_their_messages(log):
    process, port = _start(log, "--speed", "50")
    try:
        info, channels, received = asyncio.run(_session(port, wanted=20))
    finally:
        code, out, err = _stop(process)
    assert code == 0 and "Traceback" not in err, err
    assert "stopped:" in out
    assert "playbackControl" in info["capabilities"] and "time" in info["capabilities"]
    assert info["dataStartTime"] == {"sec": 1267401600, "nsec": 0}
    assert info["dataEndTime"] == {"sec": 1267401602, "nsec": 0}
    with open(log, "rb") as stream:
        summary = make_reader(stream).get_summary()
    recorded = {c.topic: (summary.schemas[c.schema_id], c) for c in summary.channels.values()}
    advertised = {c["topic"]: c for c in channels.values()}
    assert set(advertised) == set(recorded) == {"/events", "/a"}
    for topic, (schema, channel) in recorded.items():
        assert advertised[topic]["schemaName"] == schema.name
        assert advertised[topic]["schemaEncoding"] == schema.encoding
        assert advertised[topic]["schema"] == schema.data.decode()
        assert advertised[topic]["encoding"] == channel.message_encoding
    with open(log, "rb") as stream:
        first = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(stream).iter_messages()][:20]
    by_id = {c["id"]: c["topic"] for c in channels.values()}
    assert [(by_id[s], t, d) for s, t, d in received] == first  # in order, with log time and bytes as recorded


def test_serve_answers_pause_seek_and_speed_requests(log):
    """The playback state machine, driven as the SDK's listener drives it (no binary client needed)."""
    from orchestrator.replay.reader import open_log
    from orchestrator.replay.serve import Player

    with open_log(log) as opened:
        sent = []
        player = Player(opened, sent.append, speed=1000.0)
        from foxglove.websocket import PlaybackStatus

        thread = threading.Thread(target=player.run)
        thread.start()
        try:
            player.seek(opened.start_ns + 1_500_000_000)  # t = 1.5 s
            player.play()
            _wait(lambda: player.status == PlaybackStatus.Ended)
            assert sent and sent[0].log_time == opened.start_ns + 1_500_000_000
            assert len(sent) == opened.message_count - sum(1 for m in opened.messages(
                end_ns=opened.start_ns + 1_500_000_000))
            player.pause()
            player.seek(opened.start_ns)
            count = len(sent)
            player.set_speed(0.01)  # paused: nothing more is sent
            time.sleep(0.2)
            assert len(sent) == count and abs(player.state().playback_speed - 0.01) < 1e-6  # f32
            assert player.state(did_seek=True, request_id="r").request_id == "r"
        finally:
            player.stop()
            thread.join(timeout=10)
        assert not thread.is_alive()


def _wait(condition, timeout_s: float = 20) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_serve_refuses_a_file_that_is_not_a_log(tmp_path):
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    done = run_cli("replay", "serve", str(path), "--port", "0", timeout_s=60)
    assert done.returncode == 1 and "is empty (0 bytes)" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize(("options", "said"), [
    (["--port", "99999"], "--port must be a whole number from 0 to 65535"),
    (["--port", "-1"], "--port must be a whole number from 0 to 65535"),
    (["--host", "nope.invalid", "--port", "0"], "cannot listen on nope.invalid:0: "),
])
def test_a_port_out_of_range_or_an_unknown_host_is_one_error_at_once(log, options, said):
    """A port over 65535 ended the relay's thread with OverflowError (a traceback) and left the command waiting
    for it until killed; an unknown host is an OSError of the relay's listen. Each is now one error, exit 1."""
    started = time.monotonic()
    done = run_cli("replay", "serve", str(log), *options, timeout_s=60)
    assert done.returncode == 1 and said in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert time.monotonic() - started < 30


LEGACY = "foxglove.websocket.v1"  # the protocol's first name (@foxglove/ws-protocol 0.8, Lichtblick)
PLAYBACK_CONTROL = 0x03  # client → server binary opcode (foxglove-sdk's protocol): the request's layout below
PLAYBACK_STATE = 0x05  # server → client: status u8, current time u64, speed f32, did seek u8, request id


def _control(command: int, speed: float, seek_ns: int | None, request_id: str) -> bytes:
    """A playback control request: command (0 play, 1 pause) u8, speed f32, had seek u8, seek time u64,
    request id (u32 length, UTF-8), little-endian."""
    rid = request_id.encode()
    return struct.pack("<BBfBQI", PLAYBACK_CONTROL, command, speed, seek_ns is not None, seek_ns or 0,
                       len(rid)) + rid


async def _legacy_session(port: int, seek_ns: int, wanted: int):
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[LEGACY], close_timeout=1) as ws:
        assert ws.subprotocol == LEGACY  # the name the client offered, not the SDK's
        info, channels, received, states = None, {}, [], []
        while len(received) < wanted:
            frame = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    info = op
                elif op["op"] == "advertise":
                    channels.update({c["id"]: c for c in op["channels"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": cid, "channelId": cid} for cid in channels]}))
                    await ws.send(_control(0, 50.0, seek_ns, "play-from"))  # the app's play button after a seek
            elif frame[0] == PLAYBACK_STATE:
                status, current, speed, did_seek, length = struct.unpack_from("<BQfBI", frame, 1)
                states.append((status, current, speed, bool(did_seek), bytes(frame[19:19 + length]).decode()))
            elif frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                received.append((subscription, log_time, bytes(frame[13:])))
        await ws.send(_control(1, 50.0, None, "pause"))
        while not any(s[4] == "pause" for s in states):
            frame = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(frame, bytes) and frame[0] == PLAYBACK_STATE:
                status, current, speed, did_seek, length = struct.unpack_from("<BQfBI", frame, 1)
                states.append((status, current, speed, bool(did_seek), bytes(frame[19:19 + length]).decode()))
        return info, channels, received, states


def test_a_foxglove_websocket_v1_client_plays_the_log_with_the_playback_controls(log):
    """A client that offers only the protocol's first name gets the same session: server info, channels,
    play from a seek (paused server), the messages from there as recorded, pause; a client offering an unknown
    subprotocol is still refused."""
    with open(log, "rb") as stream:
        recorded = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(stream).iter_messages()]
    seek_ns = recorded[0][1] + 1_000_000_000  # t = 1 s of the 2 s run
    process, port = _start(log, "--paused")
    try:
        info, channels, received, states = asyncio.run(_legacy_session(port, seek_ns, wanted=20))

        async def unknown():
            with pytest.raises(websockets.exceptions.InvalidStatus, match="400"):
                async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["other.v1"]):
                    pass

        asyncio.run(unknown())
    finally:
        code, out, err = _stop(process)
    assert code == 0 and "Traceback" not in err, err
    assert "playbackControl" in info["capabilities"]
    assert {c["topic"] for c in channels.values()} == {"/events", "/a"}
    play = next(s for s in states if s[4] == "play-from")
    assert play[0] == 0 and play[1] == seek_ns and play[3] and play[2] == 50.0  # playing, from the seek
    assert next(s for s in states if s[4] == "pause")[0] == 1  # paused
    by_id = {c["id"]: c["topic"] for c in channels.values()}
    assert [(by_id[s], t, d) for s, t, d in received] == [m for m in recorded if m[1] >= seek_ns][:20]


@settings(max_examples=100, deadline=None)
@given(head=st.binary(max_size=2000), name=st.sampled_from(["foxglove.sdk.v1", "foxglove.websocket.v1"]))
def test_the_relay_reads_any_request_head_and_renames_only_the_subprotocol(head, name):
    """Hostile bytes as an upgrade request's head: ``offered`` never raises, and ``rename_protocol`` changes the
    subprotocol lines only."""
    from orchestrator.replay.relay import offered, rename_protocol

    protocols = offered(head)
    assert all(isinstance(p, str) and p for p in protocols)
    if protocols:
        renamed = rename_protocol(head, name)
        assert offered(renamed) == [name]
        keep = [line for line in head.split(b"\r\n") if not line.lower().startswith(b"sec-websocket-protocol:")]
        assert [line for line in renamed.split(b"\r\n")
                if not line.lower().startswith(b"sec-websocket-protocol:")] == keep


def test_the_relay_survives_garbage_and_half_requests_then_serves_a_client():
    """Connections that send bytes that are no HTTP request, a head cut off, or nothing end quietly; the relay
    (here in front of a bare foxglove-sdk server) then still admits a foxglove.websocket.v1 client."""
    import socket

    import foxglove

    from orchestrator.replay.relay import Relay

    server = foxglove.start_server(host="127.0.0.1", port=0)
    relay = Relay("127.0.0.1", 0, server.port)
    relay.start()
    try:
        for junk in (b"\x00\xff" * 100, b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n",
                     b"", b"GET / HTTP/1.1\r\n\r\n", b"x" * 70_000):
            with socket.create_connection(("127.0.0.1", relay.port), timeout=5) as sock, \
                    contextlib.suppress(OSError):
                sock.sendall(junk)

        async def client():
            async with websockets.connect(f"ws://127.0.0.1:{relay.port}", subprotocols=[LEGACY]) as ws:
                assert ws.subprotocol == LEGACY
                assert json.loads(await asyncio.wait_for(ws.recv(), 10))["op"] == "serverInfo"

        asyncio.run(client())
    finally:
        relay.stop()
        server.stop()


def test_stopping_the_relay_with_connections_open_prints_nothing(caplog):
    """``stop`` cancels the connections still open (here: one that sent nothing yet, one relayed to the SDK's
    server); each ends quietly. On Python 3.11 a connection task that ended cancelled made asyncio's own
    done-callback raise, which the event loop reports as an error with a traceback (the CI run of 2026-12-24
    printed it at the end of ``replay serve``)."""
    import logging
    import socket

    import foxglove

    from orchestrator.replay.relay import Relay

    server = foxglove.start_server(host="127.0.0.1", port=0)
    relay = Relay("127.0.0.1", 0, server.port)
    relay.start()
    waiting = socket.create_connection(("127.0.0.1", relay.port), timeout=5)  # no request yet
    relayed = socket.create_connection(("127.0.0.1", relay.port), timeout=5)
    try:
        relayed.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                        b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                        b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")
        relayed.recv(4096)  # the SDK's answer: the connection is now piped both ways
        with caplog.at_level(logging.ERROR, logger="asyncio"):
            relay.stop()
    finally:
        waiting.close()
        relayed.close()
        server.stop()
    assert not [r for r in caplog.records if r.name == "asyncio"], [r.getMessage() for r in caplog.records]
