"""Issue 12 (low item): payloads are typed strictly, REST and websocket: no "50" → 50 and no
false → 0 (nor 0 → false); an integer still counts as a number."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from tests.reliability.conftest import receive_until

PUSH = {"target": "bracket", "force_n": 5, "duration_s": 0.5}


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/api/disturbance/obstruction", {"enabled": 0}),
        ("/api/disturbance/obstruction", {"enabled": "true"}),
        ("/api/disturbance/push", dict(PUSH, force_n="50")),
        ("/api/disturbance/push", dict(PUSH, duration_s=True)),
        ("/api/reset", {"seed": "3"}),
        ("/api/reset", {"seed": 3.0}),
        ("/api/models", {"kind": "enbip", "demo_ids": ["1", "2"]}),
        ("/api/runs", {"model_id": False}),
    ],
)
def test_coercible_payloads_are_refused(client: TestClient, path: str, body: dict) -> None:
    before = client.app.state.bm.session.world.obstruction  # type: ignore[attr-defined]
    r = client.post(path, json=body)
    assert r.status_code == 422, r.text
    assert client.app.state.bm.session.world.obstruction == before  # type: ignore[attr-defined]


def test_integers_still_count_as_numbers(client: TestClient) -> None:
    assert client.post("/api/disturbance/push", json=PUSH).status_code == 200
    assert client.post("/api/disturbance/obstruction", json={"enabled": False}).status_code == 200


@pytest.mark.parametrize("v", [["1", 0, 0, 0, 0, 0], [True, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, None]])
def test_twists_are_numbers_only(client: TestClient, v: list) -> None:
    with client.websocket_connect("/ws/control") as ws:
        ws.receive_text()
        ws.send_text(json.dumps({"type": "claim"}))
        receive_until(ws, lambda m: m["type"] == "driver" and m["you"])
        ws.send_text(json.dumps({"type": "twist", "v": v}))
        err = receive_until(ws, lambda m: m["type"] == "error")
        assert "twist must contain only numbers" in err["message"], err
        ws.send_text(json.dumps({"type": "twist", "v": [0, 0, 0, 0, 0, 0]}))
        ws.send_text(json.dumps({"type": "claim"}))  # answered directly: the zero twist passed
        assert receive_until(ws, lambda m: m["type"] in ("driver", "error"))["type"] == "driver"
