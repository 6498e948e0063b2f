"""Study trials link only demos that exist in the catalogue (issue 12, item 9)."""

from __future__ import annotations

import time
from pathlib import Path

from server.seat_gate import OVERRIDE_HEADER
from tests.reliability.conftest import make_client

EXPERIMENTER = {OVERRIDE_HEADER: "experimenter"}
"""REST from the test client while the session's driver seat is held (server/seat_gate.py)."""

BASE = "/api/studies"


def test_trial_links_need_a_catalogued_demo(tmp_path: Path) -> None:
    with make_client(tmp_path) as c:
        session = c.app.state.bm.session
        session.claim_driver("experimenter")
        session.set_mode("experimenter", "space_mouse")  # the trial's method (checked)
        assert c.post("/api/recording/start", headers=EXPERIMENTER).status_code == 200
        time.sleep(0.12)
        demo_id = c.post("/api/recording/stop", headers=EXPERIMENTER).json()["id"]
        sid = c.post(BASE, json={"name": "pilot", "trials_per_condition": 2}).json()["id"]
        assert c.post(f"{BASE}/{sid}/participants", json={"code": "P01"}).status_code == 201
        p = f"{BASE}/{sid}/participants/P01"
        assert c.post(f"{p}/blocks", json={}).status_code == 200
        assert c.post(f"{p}/practice").status_code == 200
        r = c.post(f"{p}/demos", json={"demo_id": 999999})
        assert r.status_code == 404 and "999999" in r.json()["detail"], r.text
        r = c.post(f"{p}/demos", json={"demo_id": 0})
        assert r.status_code in (404, 422) and "0" in str(r.json()["detail"]), r.text
        r = c.post(f"{p}/demos", json={"demo_id": demo_id})
        assert r.status_code == 201 and r.json()["trial"] == 1, r.text
