"""Participant data stays pseudonymous: codes only, and exports carry no free-text identifiers
unless the experimenter typed them (study name/description)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from server.seat_gate import OVERRIDE_HEADER
from server.study.api import study_wiring
from server.study.export import export_study
from tests.reliability.conftest import make_client

EXPERIMENTER = {OVERRIDE_HEADER: "experimenter"}
"""REST from the test client while the session's driver seat is held (server/seat_gate.py)."""

OPERATOR = "Jane Doe"  # free text typed at recording time; must not reach the study export


@pytest.mark.parametrize(
    "code", ["jane.doe@example.org", "Jane Doe", "P01 (Jane)", "x" * 33, "", "../P01", "P01\n"]
)
def test_participant_codes_must_be_pseudonyms(tmp_path: Path, code: str) -> None:
    with make_client(tmp_path) as c:
        sid = c.post("/api/studies", json={"name": "pilot"}).json()["id"]
        r = c.post(f"/api/studies/{sid}/participants", json={"code": code})
        assert r.status_code == 422, (code, r.status_code, r.text)
        assert c.get(f"/api/studies/{sid}").json()["participants"] == []


def test_export_holds_codes_not_names(tmp_path: Path) -> None:
    with make_client(tmp_path / "data") as c:
        session = c.app.state.bm.session
        session.claim_driver("experimenter")
        session.set_mode("experimenter", "kinesthetic")  # the trial's method (checked)
        c.post("/api/recording/start", json={"operator": OPERATOR}, headers=EXPERIMENTER)
        time.sleep(0.3)
        demo = c.post("/api/recording/stop", headers=EXPERIMENTER).json()
        assert demo["operator"] == OPERATOR  # kept in the demo catalogue (experimenter's field)
        r = c.post(
            "/api/studies",
            json={"name": "pilot-2026", "conditions": [{"method": "kinesthetic"}],
                  "practice_per_method": False, "trials_per_condition": 1},
        )  # fmt: skip
        sid = r.json()["id"]
        assert c.post(f"/api/studies/{sid}/participants", json={"code": "P01"}).status_code == 201
        p = f"/api/studies/{sid}/participants/P01"
        assert c.post(f"{p}/blocks", json={}).status_code == 200
        r = c.post(f"{p}/demos", json={"demo_id": demo["id"]})
        assert r.status_code == 201, r.text
        wiring = study_wiring(c.app)
        assert wiring is not None
        store = wiring.store
        files = export_study(store, sid, tmp_path / "export")
    text = "\n".join(f.read_text(encoding="utf-8") for f in files)
    assert "P01" in text and "pilot-2026" in text
    for needle in ("Jane", "Doe", "@", "operator", "testclient", "127.0.0.1"):
        assert needle not in text, f"export contains {needle!r}"
