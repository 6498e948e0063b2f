"""Websockets: telemetry rate, driver lock, malformed and non-finite commands."""

from __future__ import annotations

import itertools
import json
import time

import numpy as np
from fastapi.testclient import TestClient

from sim.ik import quat_to_mat
from tests.server.conftest import receive_json, receive_until, wait_for


def test_telemetry_rate_at_least_50_hz(client: TestClient) -> None:
    with client.websocket_connect("/ws/telemetry") as ws:
        first = receive_json(ws)
        assert first["type"] == "frame"
        assert {"t", "mode", "driver", "wrench", "tcp", "bracket", "rtf"} <= set(first)
        assert "xpos" not in first
        t0 = time.monotonic()
        seqs, times = [], []
        while time.monotonic() - t0 < 1.0:
            msg = receive_json(ws)
            seqs.append(msg["seq"])
            times.append(msg["t"])
        elapsed = time.monotonic() - t0
    # Counted against sim time, not the wall clock: published frames (seq) per simulated second.
    # A busy machine slows sim and publishing alike; the wall rate is bench.latency's figure.
    per_sim_s = (seqs[-1] - seqs[0]) / (times[-1] - times[0])
    wall = len(seqs) / elapsed
    assert per_sim_s >= 50.0, f"{per_sim_s:.1f} frames per sim second ({wall:.1f} Hz wall)"
    assert all(b > a for a, b in itertools.pairwise(seqs))  # fresh frames, in order
    assert times[-1] > times[0]
    assert len(first["tcp"]) == 1 and len(first["tcp"][0]) == 7  # single-arm scene


def test_driver_lock(client: TestClient) -> None:
    with client.websocket_connect("/ws/control") as a:
        hello_a = receive_json(a)
        assert hello_a["type"] == "hello" and hello_a["driver"] is None
        with client.websocket_connect("/ws/control") as b:
            hello_b = receive_json(b)
            a.send_text(json.dumps({"type": "claim"}))
            got = receive_until(a, lambda m: m["type"] == "driver" and m["you"])
            assert got["driver"] == hello_a["client_id"]
            seen_b = receive_until(b, lambda m: m["type"] == "driver")
            assert seen_b == {"type": "driver", "driver": hello_a["client_id"], "you": False}

            b.send_text(json.dumps({"type": "claim"}))
            err = receive_json(b)
            assert err["type"] == "error" and "taken" in err["message"]
            b.send_text(json.dumps({"type": "twist", "v": [0.01, 0, 0, 0, 0, 0]}))
            err = receive_json(b)
            assert err["type"] == "error" and "not the driver" in err["message"]
            session = client.app.state.bm.session
            wait_for(lambda: session.latest().driver == hello_a["client_id"])  # watchers see it

            a.close()
            released = receive_until(b, lambda m: m["type"] == "driver")
            assert released["driver"] is None
            b.send_text(json.dumps({"type": "claim"}))
            mine = receive_until(b, lambda m: m["type"] == "driver")
            assert mine == {"type": "driver", "driver": hello_b["client_id"], "you": True}
    wait_for(lambda: client.app.state.bm.session.driver is None)  # released on disconnect


BAD = [
    ("not json at all", "malformed JSON"),
    ("[1, 2, 3]", "JSON object"),
    ('{"type": "teleport"}', "unknown type"),
    ('{"type": "twist", "v": [NaN, 0, 0, 0, 0, 0]}', "finite"),
    ('{"type": "twist", "v": [Infinity, 0, 0, 0, 0, 0]}', "finite"),
    ('{"type": "twist", "v": [1e9, 0, 0, 0, 0, 0]}', "linear speed"),
    ('{"type": "twist", "v": [0, 0, 0, 0, 0, 99]}', "angular speed"),
    ('{"type": "twist", "v": [0, 0, 0]}', "6 numbers"),
    ('{"type": "twist", "v": "fast"}', "list of 6"),
    ('{"type": "twist", "v": [0, 0, "x", 0, 0, 0]}', "numbers"),
    ('{"type": "twist"}', '"v"'),
    ('{"type": "mode", "mode": "warp"}', "mode must be one of"),
    ('{"type": "mode", "mode": "policy"}', "mode must be one of"),
    ('{"type": "drag", "pose": [0, 0, 0, 0, 0, 0, 0]}', "quaternion"),
    ('{"type": "drag", "pose": [99, 0, 0, 1, 0, 0, 0]}', "position"),
    ('{"type": "drag"}', '"pose"'),
    ("x" * 5000, "too long"),
]


def test_bad_messages_get_errors_and_connection_survives(client: TestClient) -> None:
    session = client.app.state.bm.session
    with client.websocket_connect("/ws/control") as ws:
        receive_json(ws)
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        for raw, expected in BAD:
            ws.send_text(raw)
            reply = receive_json(ws)
            assert reply["type"] == "error", raw
            assert expected in reply["message"], (raw, reply["message"])
        ws.send_bytes(b"\x00\x01")
        assert "binary" in receive_json(ws)["message"]
        # still connected and still the driver
        ws.send_text(json.dumps({"type": "claim"}))
        assert receive_json(ws) == {"type": "driver", "driver": session.driver, "you": True}
    t0 = session.latest().t
    time.sleep(0.1)
    assert session.latest().t > t0  # the sim kept running
    assert np.all(np.isfinite(session.latest().bracket))


def test_twist_moves_bracket_in_commanded_direction(client: TestClient) -> None:
    session = client.app.state.bm.session
    client.post("/api/reset", json={"seed": 1})
    assert session.latest().grasped, "pick-up should leave the bracket grasped"
    with client.websocket_connect("/ws/control") as ws:
        receive_json(ws)
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        ws.send_text(json.dumps({"type": "mode", "mode": "space_mouse"}))
        time.sleep(0.1)
        before = session.latest().bracket.copy()
        v_b = np.array([0.0, 0.05, 0.0])
        t0, deadline = session.latest().t, time.monotonic() + 60
        while session.latest().t - t0 < 0.6 and time.monotonic() < deadline:  # 0.6 s sim time
            ws.send_text(json.dumps({"type": "twist", "v": [*v_b.tolist(), 0, 0, 0]}))
            time.sleep(0.05)
        after = session.latest().bracket.copy()
        ws.send_text(json.dumps({"type": "mode", "mode": "idle"}))
    moved = after[:3] - before[:3]
    direction = quat_to_mat(before[3:]) @ v_b / np.linalg.norm(v_b)
    assert float(moved @ direction) > 0.01  # >= 1 cm along the commanded world direction
    along = float(moved @ direction)
    assert along > 3 * float(np.linalg.norm(moved - along * direction))  # mostly that direction


def test_mode_change_rejected_for_watcher(client: TestClient) -> None:
    with client.websocket_connect("/ws/control") as ws:
        receive_json(ws)
        ws.send_text(json.dumps({"type": "mode", "mode": "kinesthetic"}))
        reply = receive_json(ws)
        assert reply["type"] == "error" and "claim first" in reply["message"]


def test_stalled_viewer_queue_stays_bounded(client: TestClient) -> None:
    session = client.app.state.bm.session
    hub = client.app.state.bm.hub
    dropped0 = hub.dropped
    t0 = session.latest().t
    q = hub.add_viewer(session.latest())  # a viewer whose socket never drains
    try:
        # counted in frames, not seconds: 1 + 7 fill the queue, 10 more must be dropped
        wait_for(lambda: hub.dropped - dropped0 >= 10, 60, "10 frames dropped")
        assert q.qsize() == hub.queue_size  # bounded
        assert session.latest().t - t0 > 0.1  # the sim went on (>= 18 frames published)
        with client.websocket_connect("/ws/telemetry") as ws:  # other viewers still served
            receive_json(ws)
            seq = receive_json(ws)["seq"]
            assert receive_json(ws)["seq"] > seq
    finally:
        hub.remove_viewer(q)
