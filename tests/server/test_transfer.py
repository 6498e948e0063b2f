"""Import and export of demo files through the API (server.transfer)."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import ServerSettings
from sim.dataset import load_demos


def _client(data: Path, **kw: object) -> TestClient:
    opts: dict[str, object] = {
        "scene": "single",
        "ui": False,
        "spacemouse": "off",
        "pick_up": False,
    }
    return TestClient(create_app(ServerSettings(data_dir=data, **(opts | kw))))


def _record(c: TestClient) -> int:
    assert c.post("/api/recording/start").status_code == 200
    time.sleep(0.15)
    return int(c.post("/api/recording/stop").json()["id"])


def test_export_then_import_round_trip_past_the_body_limit(tmp_path: Path) -> None:
    with _client(tmp_path / "a", max_body_bytes=1024) as c:
        ids = [_record(c), _record(c)]
        c.patch(f"/api/demos/{ids[1]}", json={"success": True})
        r = c.post("/api/dataset/export", json={"demo_ids": ids})
        assert r.status_code == 200, r.text
        image = r.content
        assert len(image) > 1024  # an upload may be larger than any other request body
        r = c.post("/api/dataset/import?name=export.hdf5", content=image)
        assert r.status_code == 201, r.text
        new = r.json()["demo_ids"]
        assert len(new) == 2 and not set(new) & set(ids)
        assert [c.get(f"/api/demos/{i}").json()["success"] for i in new] == [False, True]
        assert not any((tmp_path / "a" / "imports").iterdir())  # the spooled upload is gone
    (tmp_path / "export.hdf5").write_bytes(image)
    assert load_demos(tmp_path / "export.hdf5").masks["successful"] == ("demo_1",)


def test_bad_uploads_are_refused_and_leave_the_catalogue_alone(tmp_path: Path) -> None:
    with _client(tmp_path / "b", max_body_bytes=1024, max_upload_bytes=4096) as c:
        before = c.get("/api/demos").json()
        r = c.post("/api/dataset/import?name=notes.hdf5", content=b"not hdf5")
        assert r.status_code == 422 and r.json()["detail"][0]["msg"].startswith(
            "notes.hdf5: not a usable"
        )
        assert ".import-" not in r.text and str(tmp_path) not in r.text
        assert c.post("/api/dataset/import", content=b"").status_code == 422
        assert c.post("/api/dataset/import", content=b"x" * 5000).status_code == 413
        r = c.post("/api/models/import?name=m.npz", content=b"PK junk")
        assert r.status_code == 422 and "m.npz: not a usable model file" in r.text
        assert c.get("/api/demos").json() == before and c.get("/api/models").json() == []
