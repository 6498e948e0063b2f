"""Symbolic links in the data folder are never followed (issue 12, item 5).

A demo or model path that is a link is refused with a JSON 409 naming it: its target is neither
served, nor read, nor deleted.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.reliability.conftest import make_client


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("links")) as c:
        yield c


def _record(client: TestClient) -> int:
    assert client.post("/api/recording/start").status_code == 200
    time.sleep(0.12)
    r = client.post("/api/recording/stop")
    assert r.status_code == 200, r.text
    return int(r.json()["id"])


def _refused(r, name: str) -> None:
    assert r.status_code == 409, (r.status_code, r.text)
    assert "symbolic link" in r.json()["detail"] and name in r.json()["detail"]


def test_demo_symlink_target_is_not_served(client: TestClient, tmp_path: Path) -> None:
    demo_id = _record(client)
    cat = client.app.state.bm.catalog
    path = cat.data_dir / cat.get_demo(demo_id).file
    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"private key material")
    path.unlink()
    os.symlink(secret, path)
    _refused(client.get(f"/api/demos/{demo_id}/file"), path.name)
    _refused(client.delete(f"/api/demos/{demo_id}"), path.name)
    assert secret.read_bytes() == b"private key material"
    assert client.get(f"/api/demos/{demo_id}").status_code == 200  # the row stays, named


def test_model_symlink_to_a_directory_is_not_deleted_through(
    client: TestClient, tmp_path: Path
) -> None:
    cat = client.app.state.bm.catalog
    record = cat.add_model(kind="promp", observe=("ft",), demo_ids=(), suffix=".npz")
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("keep me")
    os.symlink(victim, cat.data_dir / record.file)
    _refused(client.delete(f"/api/models/{record.id}"), Path(record.file).name)
    _refused(client.post("/api/runs", json={"model_id": record.id}), Path(record.file).name)
    assert (victim / "precious.txt").read_text() == "keep me"
    assert client.get("/api/models").json()[-1]["id"] == record.id


def test_symlinked_demos_folder_is_refused(client: TestClient, tmp_path: Path) -> None:
    demo_id = _record(client)
    cat = client.app.state.bm.catalog
    demos = cat.data_dir / "demos"
    moved = tmp_path / "elsewhere"
    demos.rename(moved)
    os.symlink(moved, demos)
    try:
        _refused(client.get(f"/api/demos/{demo_id}/file"), "demos")
    finally:
        demos.unlink()
        moved.rename(demos)
