"""Faults while people watch: a diverging sim, a driver that vanishes, a viewer that stalls."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import websockets
import websockets.asyncio.client as wsc
from fastapi.testclient import TestClient

from tests.reliability.conftest import ServeProcess, make_client, receive_json, receive_until


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("faults")) as c:
        yield c


def _claim(ws: object) -> str:
    hello = receive_json(ws)  # type: ignore[arg-type]
    ws.send_text(json.dumps({"type": "claim"}))  # type: ignore[attr-defined]
    receive_until(ws, lambda m: m["type"] == "driver" and m["you"], limit=2000)  # type: ignore[arg-type]
    return str(hello["client_id"])


def _inject_nan(world: object) -> None:
    world.data.qvel[:] = np.nan  # type: ignore[attr-defined]


def _inject_absurd_force(world: object) -> None:
    world.apply_user_wrench(np.array([1e9, -1e9, 1e9, 1e7, 1e7, 1e7]))  # type: ignore[attr-defined]


@pytest.mark.parametrize("inject", [_inject_nan, _inject_absurd_force], ids=["nan", "force"])
def test_diverging_sim_resets_with_reason_and_everyone_carries_on(
    client: TestClient, inject: object
) -> None:
    session = client.app.state.bm.session
    client.post("/api/reset", json={"seed": 1})
    with (
        client.websocket_connect("/ws/control") as driver,
        client.websocket_connect("/ws/telemetry") as viewer,
    ):
        me = _claim(driver)
        driver.send_text(json.dumps({"type": "mode", "mode": "kinesthetic"}))  # user wrench on
        receive_until(viewer, lambda m: m["mode"] == "kinesthetic", limit=300)
        with session.lock:
            inject(session.world)  # type: ignore[operator]
        reset = receive_until(
            viewer, lambda m: "diverged" in (m["last_reset_reason"] or ""), limit=300
        )
        reason = reset["last_reset_reason"]
        assert " at t=" in reason  # says what and when
        # the sim keeps going, real time, without resetting again; the driver keeps the seat
        later = receive_until(viewer, lambda m: m["t"] > reset["t"] + 1.0, limit=400)
        assert later["last_reset_reason"] == reason and later["driver"] == me
        assert all(np.isfinite(later["bracket"]))
        driver.send_text(json.dumps({"type": "mode", "mode": "space_mouse"}))
        driver.send_text(json.dumps({"type": "twist", "v": [0, 0, 0.01, 0, 0, 0]}))
        driver.send_text(json.dumps({"type": "fly"}))
        assert (
            "unknown type"
            in receive_until(driver, lambda m: m["type"] == "error", limit=2000)["message"]
        )
        driver.send_text(json.dumps({"type": "mode", "mode": "idle"}))
        last = receive_until(viewer, lambda m: m["t"] > later["t"] + 0.05, limit=400)
    health = client.get("/api/health").json()  # still stepping: sim time went on
    assert health["sim_running"] and health["t"] >= last["t"] > later["t"]


# ------------------------------------------------------------------ real sockets (uvicorn)
@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    with ServeProcess(tmp_path_factory.mktemp("serve") / "data") as srv:
        yield srv


async def _driver_vanishes(url: str) -> tuple[dict, dict]:
    ws_url = url.replace("http", "ws")
    async with wsc.connect(f"{ws_url}/ws/control") as watcher:
        await watcher.recv()
        a = await wsc.connect(f"{ws_url}/ws/control")
        hello = json.loads(await a.recv())
        await a.send(json.dumps({"type": "claim"}))
        seen = json.loads(await asyncio.wait_for(watcher.recv(), 5))
        a.transport.abort()  # TCP reset: no close frame, no release message
        freed = json.loads(await asyncio.wait_for(watcher.recv(), 5))
        await watcher.send(json.dumps({"type": "claim"}))
        mine = json.loads(await asyncio.wait_for(watcher.recv(), 5))
        assert seen["driver"] == hello["client_id"]
        return freed, mine


def test_vanished_driver_releases_the_seat(server: ServeProcess) -> None:
    freed, mine = asyncio.run(asyncio.wait_for(_driver_vanishes(server.url), 20))
    assert freed == {"type": "driver", "driver": None, "you": False}
    assert mine["type"] == "driver" and mine["you"] is True


def _stalled_viewer(port: int) -> socket.socket:
    """A websocket client that completes the handshake and then never reads again."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET /ws/telemetry HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    assert s.recv(12) == b"HTTP/1.1 101"
    return s


async def _watch(url: str, frames: int) -> tuple[float, float]:
    """(frames per sim second, sim seconds per wall second) over ``frames`` frames seen by a
    healthy viewer."""
    async with wsc.connect(f"{url.replace('http', 'ws')}/ws/telemetry") as ws:
        first = json.loads(await ws.recv())
        t0 = time.monotonic()
        for _ in range(frames):
            last = json.loads(await ws.recv())
        wall = time.monotonic() - t0
    sim_s = last["t"] - first["t"]
    return frames / sim_s, sim_s / wall


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_stalled_viewers_do_not_stall_sim_or_others(server: ServeProcess) -> None:
    """Counted in frames and sim time, the sim's pace compared with its own just before, so a
    busy machine (``scripts/test.sh --under-load``) slows both alike: a sim blocked by the
    stalled sockets would fall to a fraction of its pace, a viewer starved by them would get
    fewer frames per sim second than the 60 Hz publish gives."""
    assert server.proc is not None
    _, pace_alone = asyncio.run(_watch(server.url, 120))
    stalled = [_stalled_viewer(server.port) for _ in range(3)]
    try:
        time.sleep(1.0)  # their socket buffers fill up
        rss0 = _rss_kib(server.proc.pid)
        rate, pace = asyncio.run(_watch(server.url, 240))  # ~4 s
        rss1 = _rss_kib(server.proc.pid)
    finally:
        for s in stalled:
            s.close()
    assert rate >= 50.0, f"healthy viewer got {rate:.1f} frames per sim second next to stalled"
    assert pace >= 0.5 * pace_alone, f"sim pace {pace:.2f}x real time, {pace_alone:.2f}x before"
    assert rss1 - rss0 < 20 * 1024, f"server grew {(rss1 - rss0) / 1024:.1f} MiB in ~4 s"


async def _huge_frames(url: str) -> tuple[int | None, dict]:
    ws_url = url.replace("http", "ws")
    async with wsc.connect(f"{ws_url}/ws/control", max_size=None) as ws:
        await ws.recv()
        try:
            await ws.send("x" * (20 * 2**20))  # 20 MiB: above uvicorn's 16 MiB frame limit
            await asyncio.wait_for(ws.recv(), 10)
        except websockets.exceptions.ConnectionClosed:
            pass
        code = ws.close_code
    async with wsc.connect(f"{ws_url}/ws/control") as ws:  # a new connection is served
        return code, json.loads(await asyncio.wait_for(ws.recv(), 5))


def test_frame_above_size_limit_closes_only_that_socket(server: ServeProcess) -> None:
    code, hello = asyncio.run(asyncio.wait_for(_huge_frames(server.url), 30))
    assert code == 1009  # message too big
    assert hello["type"] == "hello"
    assert httpx.get(f"{server.url}/api/health").json()["sim_running"] is True
