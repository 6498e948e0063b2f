"""Issue 12 item 7: the driver seat gates every state-changing request, REST and websocket;
a frozen driver loses the seat within seconds."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession

from server.seat_gate import OVERRIDE_HEADER, SEAT_HEADER
from tests.reliability.conftest import ServeProcess, make_client, receive_until, wait_for

GATED = [  # (method, path, body): everything a watcher could do to the driver's session
    ("POST", "/api/recording/start", {}),
    ("POST", "/api/recording/stop", None),
    ("POST", "/api/recording/discard", None),
    ("POST", "/api/disturbance/push", {"target": "bracket", "force_n": 20, "duration_s": 1}),
    ("POST", "/api/disturbance/obstruction", {"enabled": True}),
    ("POST", "/api/reset", {}),
    ("PUT", "/api/scene", {"scene": "single", "start_margin_m": 0.01, "seed": 3}),
    ("POST", "/api/runs", {"model_id": 1}),
    ("POST", "/api/runs/stop", None),
    ("DELETE", "/api/demos/1", None),
    ("PATCH", "/api/demos/1", {"success": True}),
    ("POST", "/api/models", {"kind": "enbip", "demo_ids": [1, 2]}),
    ("POST", "/api/replay", {"demo_id": 1}),
]


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("data"), seat_heartbeat_s=1.0) as c:
        yield c


def _join(client: TestClient) -> tuple[WebSocketTestSession, dict]:
    ws = client.websocket_connect("/ws/control").__enter__()
    hello = json.loads(ws.receive_text())
    assert hello["type"] == "hello"
    return ws, hello


def _claim(ws: WebSocketTestSession, **extra: object) -> None:
    ws.send_text(json.dumps({"type": "claim", **extra}))
    receive_until(ws, lambda m: m["type"] == "driver" and m["you"])


def _request(client: TestClient, method: str, path: str, body: object, **headers: str):
    kw: dict = {"headers": headers}
    if body is not None:
        kw["json"] = body
    return client.request(method, path, **kw)


def test_a_watcher_changes_nothing_while_someone_drives(client: TestClient) -> None:
    driver, hello = _join(client)
    watcher, theirs = _join(client)
    try:
        _claim(driver)
        driver.send_text(json.dumps({"type": "mode", "mode": "kinesthetic"}))
        session = client.app.state.bm.session  # type: ignore[attr-defined]
        wait_for(lambda: session.latest().mode == "kinesthetic", 10)
        for method, path, body in GATED:
            for headers in (
                {},
                {SEAT_HEADER: theirs["view_key"]},
                {SEAT_HEADER: hello["client_id"]},
            ):
                r = _request(client, method, path, body, **headers)
                assert r.status_code == 409, (method, path, headers, r.text)
                assert r.json()["driver"] == hello["client_id"]
                assert hello["client_id"] in r.json()["detail"]
        time.sleep(0.2)  # anything enqueued would have reached the sim by now
        f = session.latest()
        assert (f.mode, f.recording, session.world.obstruction) == ("kinesthetic", False, False)
        assert f.driver == hello["client_id"]
        # the watcher's websocket commands are refused too
        watcher.send_text(json.dumps({"type": "mode", "mode": "idle"}))
        err = receive_until(watcher, lambda m: m["type"] == "error")
        assert "not the driver" in err["message"]
        # reads stay open to everyone, and so does the export (a POST that changes nothing)
        assert client.get("/api/demos").status_code == 200
        for fmt in ("robomimic", "lerobot"):
            r = client.post("/api/dataset/export", json={"demo_ids": [987654], "format": fmt})
            assert r.status_code == 404, r.text  # past the seat: the unknown id is what fails
    finally:
        driver.__exit__(None, None, None)
        watcher.__exit__(None, None, None)


def test_the_driver_and_the_override_pass(client: TestClient) -> None:
    driver, hello = _join(client)
    try:
        _claim(driver)
        key = {SEAT_HEADER: hello["view_key"]}
        assert (
            _request(
                client, "POST", "/api/disturbance/obstruction", {"enabled": True}, **key
            ).status_code
            == 200
        )
        assert _request(client, "POST", "/api/recording/start", {}, **key).status_code == 200
        r = _request(
            client, "POST", "/api/recording/discard", None, **{OVERRIDE_HEADER: "experimenter"}
        )
        assert r.status_code == 200, r.text
        r = _request(client, "POST", "/api/disturbance/obstruction", {"enabled": False}, **key)
        assert r.status_code == 200
    finally:
        driver.__exit__(None, None, None)
    # nobody drives: scripts without a seat act as before
    wait_for(lambda: client.app.state.bm.session.driver is None, 5)  # type: ignore[attr-defined]
    assert client.post("/api/disturbance/obstruction", json={"enabled": False}).status_code == 200


def test_a_forced_claim_takes_the_seat(client: TestClient) -> None:
    a, _ = _join(client)
    b, hello_b = _join(client)
    try:
        _claim(a)
        b.send_text(json.dumps({"type": "claim"}))
        assert "taken" in receive_until(b, lambda m: m["type"] == "error")["message"]
        b.send_text(json.dumps({"type": "claim", "force": 1}))
        assert "force" in receive_until(b, lambda m: m["type"] == "error")["message"]
        _claim(b, force=True)
        lost = receive_until(a, lambda m: m["type"] == "driver" and not m["you"])
        assert lost["driver"] == hello_b["client_id"]
    finally:
        a.__exit__(None, None, None)
        b.__exit__(None, None, None)


def test_a_silent_heartbeating_driver_loses_the_seat(client: TestClient) -> None:
    """Timeout 1 s (the module's setting): beating every 0.1 s keeps the seat, silence frees
    it; the connection itself stays open."""
    session = client.app.state.bm.session  # type: ignore[attr-defined]
    ws, hello = _join(client)
    try:
        _claim(ws)
        for _ in range(25):  # 2.5 timeouts of heartbeats
            ws.send_text(json.dumps({"type": "heartbeat"}))
            time.sleep(0.1)
        assert session.driver == hello["client_id"]
        t0 = time.monotonic()
        got = [receive_until(ws, lambda m: m["type"] in ("driver", "error")) for _ in range(2)]
        silent = time.monotonic() - t0
        by_type = {m["type"]: m for m in got}  # the notice and the seat change, either order
        assert by_type["driver"] == {"type": "driver", "driver": None, "you": False}
        assert "no heartbeat" in by_type["error"]["message"] and session.driver is None
        assert silent < 10.0  # 1 s + a watchdog period; was never (until the socket closed)
        _claim(ws)  # still connected: it may drive again
    finally:
        ws.__exit__(None, None, None)


FROZEN_CLIENT = """
import asyncio, json, sys, websockets
async def main():
    async with websockets.connect(sys.argv[1]) as ws:
        await ws.recv()
        await ws.send(json.dumps({"type": "claim"}))
        print(json.loads(await ws.recv())["driver"], flush=True)
        await asyncio.sleep(3600)
asyncio.run(main())
"""


def test_a_frozen_driver_process_loses_the_seat_in_seconds(tmp_path: Path) -> None:
    """A client process stopped by SIGSTOP keeps its TCP connection; the websocket ping
    (``ServerSettings.ws_ping_s``) notices it. Before: ≈40 s (uvicorn's 20 s + 20 s)."""
    with ServeProcess(tmp_path / "data") as server:
        ws_url = server.url.replace("http", "ws") + "/ws/control"
        proc = subprocess.Popen(
            [sys.executable, "-c", FROZEN_CLIENT, ws_url], stdout=subprocess.PIPE, text=True
        )
        try:
            holder = proc.stdout.readline().strip()  # type: ignore[union-attr]
            assert holder and holder != "None"
            assert httpx.post(f"{server.url}/api/reset", json={}).status_code == 409
            os.kill(proc.pid, signal.SIGSTOP)
            t0 = time.monotonic()

            async def wait_free() -> None:
                import websockets

                async with websockets.connect(ws_url) as ws:
                    hello = json.loads(await ws.recv())
                    driver = hello["driver"]
                    while driver is not None:
                        msg = json.loads(await ws.recv())
                        if msg["type"] == "driver":
                            driver = msg["driver"]

            asyncio.run(asyncio.wait_for(wait_free(), 30))
            assert time.monotonic() - t0 < 20.0  # 2 s ping + 2 s timeout, with room for load
            assert httpx.post(f"{server.url}/api/reset", json={}).status_code == 200
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
