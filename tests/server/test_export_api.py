"""``POST /api/dataset/export``: recorded demos as one robomimic HDF5 file or a zipped LeRobot
dataset, the format a field of the one route."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.export_routes import EXPORT_PATH as EXPORT
from server.export_routes import MAX_EXPORT_DEMOS
from server.recording import load_demo
from sim.dataset import load_demos
from sim.lerobot_export import frame_arrays
from tests.extras import require
from tests.server.conftest import make_client
from tests.server.test_models import _record_demo


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("export")) as c:
        yield c


def test_export_zips_a_lerobot_dataset_of_the_recorded_demos(client: TestClient,
                                                             tmp_path: Path) -> None:  # fmt: skip
    pq = require("pyarrow.parquet", extra="export")
    ids = [_record_demo(client, [0.0, 0.0, -0.03, 0, 0, 0], 0.6),
           _record_demo(client, [0.02, 0.0, 0.0, 0, 0, 0], 0.5)]  # fmt: skip
    r = client.post(EXPORT, json={"demo_ids": ids[::-1], "format": "lerobot"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    zipfile.ZipFile(io.BytesIO(r.content)).extractall(tmp_path)
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["total_episodes"] == 2 and info["codebase_version"] == "v3.0"
    frames = pq.read_table(tmp_path / "data/chunk-000/file-000.parquet").to_pydict()
    demos = [load_demo(client.app.state.bm.catalog, i) for i in ids[::-1]]  # episode order
    want = np.concatenate([frame_arrays(d)["observation.state"] for d in demos])
    np.testing.assert_array_equal(np.array(frames["observation.state"], np.float32), want)
    assert info["total_frames"] == sum(d.n_samples for d in demos) == len(frames["index"])


def test_the_default_format_is_one_robomimic_file_of_each_demo_once(
    client: TestClient, tmp_path: Path
) -> None:
    ids = [_record_demo(client, [0.0, 0.01, 0.0, 0, 0, 0], 0.4),
           _record_demo(client, [0.0, 0.0, 0.02, 0, 0, 0], 0.4)]  # fmt: skip
    client.patch(f"/api/demos/{ids[0]}", json={"success": True})
    client.patch(f"/api/demos/{ids[1]}", json={"success": False})
    r = client.post(EXPORT, json={"demo_ids": [ids[1], ids[0], ids[1]]})
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-hdf5"
    assert (
        r.headers["content-disposition"] == f'attachment; filename="demos_{ids[1]}-{ids[0]}_2.hdf5"'
    )
    (tmp_path / "x.hdf5").write_bytes(r.content)
    exported = load_demos(tmp_path / "x.hdf5")
    assert len(exported) == 2 and exported.masks["successful"] == ("demo_1",)  # ids[0], second
    originals = [load_demo(client.app.state.bm.catalog, i) for i in (ids[1], ids[0])]
    for got, want in zip(exported, originals, strict=True):
        np.testing.assert_array_equal(got.obs["bracket_pose"], want.obs["bracket_pose"])
    same = client.post(EXPORT, json={"demo_ids": [ids[1], ids[0]], "format": "robomimic"})
    assert same.content == r.content


@pytest.mark.parametrize("fmt", ["robomimic", "lerobot"])
def test_either_format_answers_404_for_an_unknown_demo_and_422_for_bad_bodies(
    client: TestClient, fmt: str
) -> None:
    assert client.post(EXPORT, json={"demo_ids": [987654], "format": fmt}).status_code == 404
    assert client.post(EXPORT, json={"demo_ids": [], "format": fmt}).status_code == 422
    too_many = list(range(1, MAX_EXPORT_DEMOS + 2))
    assert client.post(EXPORT, json={"demo_ids": too_many, "format": fmt}).status_code == 422
    assert client.post(EXPORT, json={"demo_ids": [0], "format": fmt}).status_code == 422
    r = client.post(EXPORT, json={"demo_ids": [1], "format": fmt, "camera": True})
    assert r.status_code == 422  # unknown fields are refused, not ignored


def test_an_unknown_format_and_the_old_lerobot_path_are_refused(client: TestClient) -> None:
    r = client.post(EXPORT, json={"demo_ids": [1], "format": "rlds"})
    assert r.status_code == 422 and "robomimic" in r.text and "lerobot" in r.text
    assert client.post("/api/demos/export", json={"demo_ids": [1]}).status_code in (404, 405)
