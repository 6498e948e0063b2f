"""Websocket abuse: garbage, wrong types, non-finite and huge values, huge frames, floods.

Every bad control message gets ``{"type": "error", "message": ...}`` and the connection stays
usable; garbage on the telemetry and viser sockets is ignored or closes only that socket; the sim
keeps real time and other viewers keep their frame rate throughout.
"""

from __future__ import annotations

import itertools
import json
import random
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from unittest import mock

import httpx
import pytest
import viser
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession
from starlette.websockets import WebSocketDisconnect
from websockets.sync.client import ClientConnection, connect

from tests.reliability.conftest import ServeProcess, make_client, receive_json, receive_until

SEED = 20261213
BAD_CONTROL_TEXT = (
    "", " ", "not json", "{", '{"type":', "[]", "1", "null", '"claim"', "true",
    '{"type": 5}', '{"type": null}', '{"type": ["twist"]}', '{"no_type": 1}',
    '{"type": "fly"}', '{"type": "' + "x" * 3000 + '"}',
    '{"type": "twist"}', '{"type": "twist", "v": null}', '{"type": "twist", "v": "fast"}',
    '{"type": "twist", "v": [0, 0, 0]}', '{"type": "twist", "v": [0, 0, 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": ["a", 0, 0, 0, 0, 0]}', '{"type": "twist", "v": [NaN, 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [Infinity, 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [0, -Infinity, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [1e400, 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [1e308, 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [' + "9" * 400 + ', 0, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [true, false, 0, 0, 0, 0]}',
    '{"type": "twist", "v": [{}, [], 0, 0, 0, 0]}', '{"type": "twist", "v": {"0": 1}}',
    '{"type": "mode"}', '{"type": "mode", "mode": "policy"}', '{"type": "mode", "mode": 3}',
    '{"type": "mode", "mode": "scripted"}', '{"type": "mode", "mode": ["idle"]}',
    '{"type": "drag"}', '{"type": "drag", "pose": [0, 0, 0, 0, 0, 0, 0]}',
    '{"type": "drag", "pose": [0, 0, 0, 1, 0, 0]}',
    '{"type": "drag", "pose": [1e9, 0, 0, 1, 0, 0, 0]}',
    '{"type": "drag", "pose": [0, 0, 0, NaN, 0, 0, 0]}', '{"type": "drag", "pose": "home"}',
    "[" * 2000 + "]" * 2000,  # deep nesting under the size limit
    '{"a":' * 1000 + "1" + "}" * 1000,
)  # fmt: skip

FLOOD_GARBAGE = BAD_CONTROL_TEXT[:24]
"""Malformed and wrong-typed messages (each is also tested on its own above)."""


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("ws"), ui=True) as c:
        yield c


def _driver(client: TestClient) -> tuple[WebSocketTestSession, str]:
    ws = client.websocket_connect("/ws/control").__enter__()
    hello = receive_json(ws)
    ws.send_text(json.dumps({"type": "claim"}))
    receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
    return ws, hello["client_id"]


_probes = iter(range(10**9))


def _still_drives(ws: WebSocketTestSession) -> None:
    """The connection still answers: a uniquely named bad message gets its own error back."""
    probe = f"probe-{next(_probes)}"
    ws.send_text(json.dumps({"type": probe}))
    msg = receive_until(ws, lambda m: m["type"] == "error" and probe in m["message"], limit=5000)
    assert "unknown type" in msg["message"]


@pytest.mark.parametrize("raw", BAD_CONTROL_TEXT, ids=lambda r: r[:40])
def test_bad_control_message_gets_clear_error_and_keeps_connection(
    client: TestClient, raw: str
) -> None:
    ws, _ = _driver(client)
    try:
        ws.send_text(raw)
        reply = receive_until(ws, lambda m: m["type"] in ("error", "driver", "hello"))
        assert reply["type"] == "error", (raw[:60], reply)
        assert isinstance(reply["message"], str) and len(reply["message"]) > 5
        assert len(json.dumps(reply)) < 10_000  # bounded, whatever the input
        _still_drives(ws)
    finally:
        ws.__exit__(None, None, None)
    assert client.get("/api/health").json()["sim_running"] is True


def test_binary_and_random_bytes_get_errors(client: TestClient) -> None:
    rng = random.Random(SEED)
    ws, _ = _driver(client)
    try:
        for n in (0, 1, 7, 64, 4096, 70_000):
            ws.send_bytes(bytes(rng.getrandbits(8) for _ in range(n)))
            reply = receive_until(ws, lambda m: m["type"] == "error")
            assert "binary" in reply["message"]
        _still_drives(ws)
    finally:
        ws.__exit__(None, None, None)


def test_huge_frame_is_refused_unparsed(client: TestClient) -> None:
    ws, _ = _driver(client)
    try:
        huge = json.dumps({"type": "twist", "v": [0.0] * 6, "pad": "x" * 1_000_000})
        t0 = time.monotonic()
        ws.send_text(huge)
        reply = receive_until(ws, lambda m: m["type"] == "error")
        assert "too long" in reply["message"] and time.monotonic() - t0 < 2.0
        _still_drives(ws)
    finally:
        ws.__exit__(None, None, None)


def test_telemetry_socket_ignores_what_clients_send(client: TestClient) -> None:
    rng = random.Random(SEED + 1)
    with client.websocket_connect("/ws/telemetry") as ws:
        first = receive_json(ws)
        for raw in BAD_CONTROL_TEXT[:20]:
            ws.send_text(raw)
        ws.send_bytes(bytes(rng.getrandbits(8) for _ in range(5000)))
        later = receive_until(ws, lambda m: m["type"] == "frame" and m["seq"] > first["seq"] + 5)
        assert later["t"] > first["t"]


def _recv_until(ws: ClientConnection, pred: Callable[[dict], bool], *, limit: int) -> dict:
    """First JSON message on a real-socket client satisfying ``pred`` within ``limit``."""
    for _ in range(limit):
        msg = json.loads(ws.recv(timeout=10))
        if pred(msg):
            return msg
    raise AssertionError(f"no matching message within {limit} messages")


class _Viewer(threading.Thread):
    """Records telemetry frames (wall time, sim time, seq) on its own connection until stopped."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.stop = threading.Event()
        self.frames: list[tuple[float, float, int]] = []  # (wall, sim t, seq)
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            with connect(self.url, max_size=2**20) as ws:
                while not self.stop.is_set():
                    m = json.loads(ws.recv(timeout=10))
                    self.frames.append((time.monotonic(), m["t"], m["seq"]))
        except BaseException as exc:  # reported by the test
            self.error = exc

    def between(self, w0: float, w1: float) -> list[tuple[float, float, int]]:
        return [f for f in self.frames if w0 <= f[0] <= w1]


def _sim_over_wall(frames: list[tuple[float, float, int]]) -> float:
    (w0, t0, _), (w1, t1, _) = frames[0], frames[-1]
    return (t1 - t0) / (w1 - w0)


def _frames_per_sim_s(frames: list[tuple[float, float, int]]) -> float:
    return (len(frames) - 1) / (frames[-1][1] - frames[0][1])


FLOOD_MESSAGES = 3000
"""Messages of the flood (sent at up to 1,000 per second)."""
FLOOD_MIN_PACE = 0.25
"""Least sim pace during the flood, as a fraction of its pace just before it [-]."""


def test_flood_of_1000_messages_per_second_keeps_sim_real_time(tmp_path: Path) -> None:
    """One driver sends 3,000 messages at up to 1,000/s (valid twists and garbage); a viewer
    watches. Counted in events and sim time, so it holds on a busy machine: every message is
    answered in order, the viewer gets >= 50 frames per simulated second, and the sim keeps at
    least ``FLOOD_MIN_PACE`` of the pace it had just before the flood.

    Against a real ``bimanual serve`` process over loopback: with the in-process test client the
    flooding client, the viewer and the server share one GIL.
    """
    rng = random.Random(SEED + 2)
    with ServeProcess(tmp_path / "data") as srv:
        ws_url = srv.url.replace("http://", "ws://")
        httpx.post(f"{srv.url}/api/reset", json={"seed": 0}, timeout=10).raise_for_status()
        viewer = _Viewer(f"{ws_url}/ws/telemetry")
        viewer.start()
        # max_queue=None: the server's error replies to the garbage are buffered, not back-pressured
        with connect(f"{ws_url}/ws/control", max_size=2**20, max_queue=None) as ws:
            json.loads(ws.recv(timeout=10))  # hello
            ws.send(json.dumps({"type": "claim"}))
            _recv_until(ws, lambda m: m["type"] == "driver" and m["you"], limit=100)
            ws.send(json.dumps({"type": "mode", "mode": "space_mouse"}))
            time.sleep(1.5)  # the baseline: same machine, no flood
            sent, t0 = 0, time.monotonic()
            while sent < FLOOD_MESSAGES:
                due = min(FLOOD_MESSAGES, int((time.monotonic() - t0) * 1000))
                for _ in range(due - sent):
                    if rng.random() < 0.5:
                        v = [rng.uniform(-0.01, 0.01) for _ in range(3)] + [0.0, 0.0, 0.0]
                        ws.send(json.dumps({"type": "twist", "v": v}))
                    else:
                        ws.send(rng.choice(FLOOD_GARBAGE))
                    sent += 1
                time.sleep(0.001)
            t1 = time.monotonic()
            probe = f"probe-{next(_probes)}"  # the connection still answers, in order
            ws.send(json.dumps({"type": probe}))
            msg = _recv_until(
                ws, lambda m: m["type"] == "error" and probe in m["message"], limit=10_000
            )
            assert "unknown type" in msg["message"]
            ws.send(json.dumps({"type": "mode", "mode": "idle"}))
        viewer.stop.set()
        viewer.join(timeout=15)
    assert viewer.error is None, viewer.error
    before, during = viewer.between(t0 - 1.4, t0), viewer.between(t0, t1)
    rate = FLOOD_MESSAGES / (t1 - t0)
    pace, base = _sim_over_wall(during), _sim_over_wall(before)
    assert len(during) >= 20, f"only {len(during)} frames during the flood"
    assert _frames_per_sim_s(during) >= 50.0, (
        f"viewer got {_frames_per_sim_s(during):.1f} frames per sim second during the flood"
        f" ({rate:.0f} msg/s)"
    )
    # The flood costs CPU: with a core to spare the sim keeps its pace (bench figures); on a
    # machine with none (scripts/test.sh --under-load: 0.45x measured) it must still get its
    # share, never starve behind the socket.
    assert pace >= FLOOD_MIN_PACE * base, f"sim at {pace:.2f}x real time, {base:.2f}x before"
    assert all(b[2] > a[2] for a, b in itertools.pairwise(viewer.frames))  # in order


# --------------------------------------------------------------------- viser GUI socket
def _viser(client: TestClient) -> WebSocketTestSession:
    ws = client.websocket_connect("/viser", subprotocols=[f"viser-v{viser.__version__}"])
    return ws.__enter__()


def test_viser_socket_garbage_closes_only_that_socket(client: TestClient) -> None:
    import msgspec

    rng = random.Random(SEED + 3)
    garbage: list[bytes] = [
        b"", b"\x00" * 16, bytes(rng.getrandbits(8) for _ in range(2048)),
        msgspec.msgpack.encode([1, 2, 3]), msgspec.msgpack.encode({"type": "NoSuchMessage"}),
        msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "nope", "updates": {}}),
        msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": 5, "updates": [float("nan")]}),
        msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": "x"}),
        msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "x" * 100_000, "updates": {}}),
    ]  # fmt: skip
    for payload in garbage:
        ws = _viser(client)
        try:
            ws.receive_bytes()  # initial scene
            ws.send_bytes(payload)
            ws.send_text("text where viser expects bytes")
        except WebSocketDisconnect:
            pass
        finally:
            ws.__exit__(None, None, None)
    fresh = _viser(client)  # a new 3D-view client is still served
    try:
        assert len(fresh.receive_bytes()) > 16
    finally:
        fresh.__exit__(None, None, None)
    health = client.get("/api/health").json()
    assert health["ui"] is True and health["sim_running"] is True


def test_a_watcher_cannot_drag_the_bracket_through_the_3d_view(client: TestClient) -> None:
    """Only the driver drives ("others watch"): a 3D-view client that never claimed the seat
    must not move the bracket on the driver's behalf."""
    import msgspec

    session = client.app.state.bm.session
    ws, _ = _driver(client)
    calls: list[tuple[object, ...]] = []
    try:
        ws.send_text(json.dumps({"type": "mode", "mode": "kinesthetic"}))
        deadline = time.monotonic() + 5
        while session.latest().mode != "kinesthetic" and time.monotonic() < deadline:
            time.sleep(0.02)
        bracket = [float(x) for x in session.latest().bracket]
        target = {"position": (bracket[0], bracket[1], bracket[2] + 0.1), "wxyz": bracket[3:]}
        with mock.patch.object(session, "set_drag_target", side_effect=lambda *a: calls.append(a)):
            watcher = _viser(client)  # another browser: never claimed the seat
            try:
                watcher.receive_bytes()
                name = "/bracket_drag"
                for msg in (
                    {"type": "TransformControlsDragStartMessage", "name": name},
                    {"type": "TransformControlsUpdateMessage", "name": name, **target},
                    {"type": "TransformControlsDragEndMessage", "name": name},
                ):
                    watcher.send_bytes(msgspec.msgpack.encode(msg))
                time.sleep(0.5)
            finally:
                watcher.__exit__(None, None, None)
        ws.send_text(json.dumps({"type": "mode", "mode": "idle"}))
    finally:
        ws.__exit__(None, None, None)
    assert calls == [], f"a non-driver's 3D view sent drag targets on the driver's behalf: {calls}"


def _decode_viser(raw: bytes) -> list[dict]:
    """viser's wire format: two u64 sizes, zstd-compressed msgpack, binary tail."""
    import msgspec
    import zstandard

    size = int.from_bytes(raw[:8], "little")
    n = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + n], max_output_size=size)
    return list(msgspec.msgpack.decode(inner).get("messages", []))


CAMERA = {
    "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0), "position": (1.0, 1.0, 1.0),
    "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 480, "image_width": 640,
    "look_at": (0.0, 0.0, 0.0), "up_direction": (0.0, 0.0, 1.0),
}  # fmt: skip


@pytest.mark.parametrize(
    "value", [99_999, float("nan"), float("inf"), -1, 2**62, "abc", None, [1]], ids=repr
)
def test_bad_gui_value_gets_a_clear_error_in_the_3d_view(client: TestClient, value: object) -> None:
    """A bad demo number (viser drops uncastable ones) leaves the 3D view answering the load
    click with a clear notification, never a dead GUI."""
    import msgspec

    replay = client.app.state.bm.ui.replay
    number, load = replay._demo_number._impl.uuid, replay._load_button._impl.uuid
    ws = _viser(client)
    try:
        ws.receive_bytes()
        ws.send_bytes(msgspec.msgpack.encode(CAMERA))  # viser's "client connected" signal
        viser_server = client.app.state.bm.ui.server
        deadline = time.monotonic() + 5
        while not viser_server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        for uuid, updates in ((number, {"value": value}), (load, {"value": True})):
            msg = {"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates}
            ws.send_bytes(msgspec.msgpack.encode(msg))
        deadline, notes = time.monotonic() + 5, []
        while not notes and time.monotonic() < deadline:
            notes = [
                m
                for m in _decode_viser(ws.receive_bytes())
                if str(m.get("type")).startswith("NotificationShow")
            ]
    finally:
        ws.__exit__(None, None, None)
    assert notes, f"no notification for demo number {value!r}"
    assert "replay" in json.dumps(notes).lower()
    assert client.get("/api/health").json()["ui"] is True
