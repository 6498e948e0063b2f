"""Issue 12 (low item): a new telemetry viewer gets frames in order from its first frame; an
older frame still in flight when it joined never follows (seq never goes backwards)."""

from __future__ import annotations

import dataclasses
import itertools

from fastapi.testclient import TestClient

from tests.server.conftest import receive_json


def test_frames_in_flight_never_go_backwards(client: TestClient) -> None:
    hub = client.app.state.bm.hub  # type: ignore[attr-defined]
    with client.websocket_connect("/ws/telemetry") as ws:
        first = receive_json(ws)
        stale = dataclasses.replace(hub.session.latest(), seq=first["seq"] - 3)
        hub.loop.call_soon_threadsafe(hub._deliver, stale)  # as if queued before we joined
        seqs = [first["seq"]] + [receive_json(ws)["seq"] for _ in range(12)]
    assert all(b > a for a, b in itertools.pairwise(seqs)), seqs
