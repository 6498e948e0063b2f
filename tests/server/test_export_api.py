"""``POST /api/demos/export``: recorded demos as a zipped LeRobot dataset."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.recording import load_demo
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
    r = client.post("/api/demos/export", json={"demo_ids": ids[::-1], "format": "lerobot"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    zipfile.ZipFile(io.BytesIO(r.content)).extractall(tmp_path)
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["total_episodes"] == 2 and info["codebase_version"] == "v3.0"
    frames = pq.read_table(tmp_path / "data/chunk-000/file-000.parquet").to_pydict()
    demos = [load_demo(client.app.state.bm.catalog, i) for i in ids[::-1]]  # episode order
    want = np.concatenate([frame_arrays(d)["observation.state"] for d in demos])
    np.testing.assert_array_equal(np.array(frames["observation.state"], np.float32), want)
    assert info["total_frames"] == sum(d.n_samples for d in demos) == len(frames["index"])


def test_export_answers_404_for_an_unknown_demo_and_422_for_no_demos(client: TestClient) -> None:
    assert client.post("/api/demos/export", json={"demo_ids": [987654]}).status_code == 404
    assert client.post("/api/demos/export", json={"demo_ids": []}).status_code == 422
    r = client.post("/api/demos/export", json={"demo_ids": [1], "format": "rlds"})
    assert r.status_code == 422
