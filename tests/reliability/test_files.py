"""Bad files on disk: truncated, corrupt or wrong-schema demos and models.

Each gives a clear error naming the file and the problem; the rest of the catalogue keeps
working (listing, downloads, training and runs on the good files). Model files never execute
code: a pickled object array in an ``.npz`` is refused, and the payload does not run.
"""

from __future__ import annotations

import io
import os
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from fastapi.testclient import TestClient

from learning.errors import ModelFileError
from learning.registry import load_model
from sim.dataset import DemoFileError, load_demos
from tests.reliability.conftest import make_client, wait_for

SEED = 7


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    # pick_up: the bracket is grasped while recording, which training needs
    with make_client(tmp_path_factory.mktemp("files"), pick_up=True) as c:
        yield c


def _record(client: TestClient, seconds: float = 0.4) -> int:
    assert client.post("/api/recording/start", json={"operator": "P01"}).status_code == 200
    time.sleep(seconds)
    r = client.post("/api/recording/stop")
    assert r.status_code == 200, r.text
    return int(r.json()["id"])


def _path(client: TestClient, demo_id: int) -> Path:
    cat = client.app.state.bm.catalog
    return cat.path_of(cat.get_demo(demo_id).file)


def _model_path(client: TestClient, model_id: int) -> Path:
    cat = client.app.state.bm.catalog
    return cat.path_of(cat.get_model(model_id).file)


def _train(client: TestClient, demo_ids: list[int]) -> dict:
    r = client.post("/api/models", json={"kind": "promp", "demo_ids": demo_ids, "observe": ["ft"]})
    assert r.status_code == 202, r.text
    job = r.json()["job_id"]
    wait_for(
        lambda: client.get(f"/api/jobs/{job}").json()["status"] in ("done", "failed"), 60, "job"
    )
    return client.get(f"/api/jobs/{job}").json()


@pytest.fixture(scope="module")
def demos(client: TestClient) -> list[int]:
    return [_record(client) for _ in range(3)]


# ------------------------------------------------------------------------------ demos
def _truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _flip_middle(p: Path) -> None:
    data = bytearray(p.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 256] = bytes(b ^ 0xFF for b in data[mid : mid + 256])  # invert a block
    p.write_bytes(bytes(data))


def _random_bytes(p: Path) -> None:
    p.write_bytes(np.random.default_rng(SEED).bytes(4096))


def _empty(p: Path) -> None:
    p.write_bytes(b"")


def _wrong_schema(p: Path) -> None:
    with h5py.File(p, "w") as f:
        f.create_group("data").create_group("demo_0").create_dataset("actions", data=np.zeros(3))


def _wrong_dtype(p: Path) -> None:
    with h5py.File(p, "r+") as f:
        obs = f["data/demo_0/obs"]
        ft = obs["ft"][()]
        del obs["ft"]
        obs.create_dataset("ft", data=ft.astype(np.float64))


DEMO_DAMAGE: dict[str, Callable[[Path], None]] = {
    "truncated": _truncate,
    "inverted-block": _flip_middle,
    "random-bytes": _random_bytes,
    "empty": _empty,
    "wrong-schema": _wrong_schema,
    "wrong-dtype": _wrong_dtype,
}


@pytest.mark.parametrize("damage", DEMO_DAMAGE)
def test_damaged_demo_is_named_and_isolated(
    client: TestClient, demos: list[int], damage: str
) -> None:
    good, bad, other = demos
    path = _path(client, bad)
    original = path.read_bytes()
    good_bytes = _path(client, good).read_bytes()
    try:
        DEMO_DAMAGE[damage](path)
        with pytest.raises(DemoFileError) as info:
            load_demos(path)
        assert str(path) in str(info.value) and info.value.problem
        # the catalogue and the other demos are unaffected
        listed = [d["id"] for d in client.get("/api/demos").json()]
        assert set(demos) <= set(listed)
        assert client.get(f"/api/demos/{good}/file").content == good_bytes
        assert client.get(f"/api/demos/{bad}").status_code == 200
        job = _train(client, [good, bad])  # one demo alone is refused up front (422)
        assert job["status"] == "failed" and path.name in job["error"], job
        r = client.get("/api/health")
        assert r.status_code == 200 and r.json()["sim_running"]
    finally:
        path.write_bytes(original)
    assert load_demos(path).demos[0].n_samples > 0
    assert load_demos(_path(client, other)).demos[0].n_samples > 0


def test_training_on_good_demos_still_works(client: TestClient, demos: list[int]) -> None:
    job = _train(client, [demos[0], demos[2]])
    assert job["status"] == "done", job


# ----------------------------------------------------------------------------- models
class _Payload:
    """Unpickling this would create the marker file (it must never happen)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {self.marker}",))


def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # np.savez pickles object arrays
    return buf.getvalue()


@pytest.fixture(scope="module")
def model_ids(client: TestClient, demos: list[int]) -> list[int]:
    ids = []
    for _ in range(2):
        job = _train(client, [demos[0], demos[2]])
        assert job["status"] == "done", job
        ids.append(int(job["model_id"]))
    return ids


def _meta_of(path: Path) -> np.ndarray:
    with np.load(path, allow_pickle=False) as z:
        return z["__meta__"]


def test_pickled_model_file_cannot_execute_code(
    client: TestClient, model_ids: list[int], tmp_path: Path
) -> None:
    marker = tmp_path / "pwned"
    path = _model_path(client, model_ids[1])
    original = path.read_bytes()
    evil = np.empty(1, dtype=object)
    evil[0] = _Payload(marker)
    variants = {
        "object-array": _npz({"__meta__": _meta_of(path), "weights": evil}),
        "object-meta": _npz({"__meta__": evil}),
    }
    try:
        for name, blob in variants.items():
            path.write_bytes(blob)
            with pytest.raises(ModelFileError) as info:
                load_model(path)
            assert str(path) in str(info.value), name
            r = client.post("/api/runs", json={"model_id": model_ids[1]})
            assert r.status_code in (409, 422), (name, r.status_code, r.text)
            assert path.name in r.json()["detail"].__str__()
            assert not marker.exists(), f"{name}: unpickling ran code"
    finally:
        path.write_bytes(original)
    assert not marker.exists()


def _model_damage(path: Path) -> dict[str, bytes]:
    data = path.read_bytes()
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        arrays = {n.removesuffix(".npy"): np.load(z.open(n)) for n in z.namelist()}
    wrong_schema = {**arrays, "__meta__": np.frombuffer(b'{"schema": "other"}', dtype=np.uint8)}
    not_json = {**arrays, "__meta__": np.frombuffer(b"\xff\xfe{", dtype=np.uint8)}
    nan_arrays = {
        k: (np.full_like(v, np.nan) if v.dtype.kind == "f" else v) for k, v in arrays.items()
    }
    no_arrays = {"__meta__": arrays["__meta__"]}
    return {
        "truncated": data[: len(data) // 2],
        "random": np.random.default_rng(SEED).bytes(2048),
        "empty": b"",
        "wrong-schema": _npz(wrong_schema),
        "header-not-json": _npz(not_json),
        "nan-arrays": _npz(nan_arrays),
        "arrays-missing": _npz(no_arrays),
    }


def test_damaged_model_files_are_named_and_isolated(
    client: TestClient, model_ids: list[int]
) -> None:
    good, bad = model_ids
    path = _model_path(client, bad)
    original = path.read_bytes()
    try:
        for name, blob in _model_damage(path).items():
            path.write_bytes(blob)
            with pytest.raises(ModelFileError) as info:
                load_model(path)
            assert str(path) in str(info.value), name
            r = client.post("/api/runs", json={"model_id": bad})
            assert r.status_code == 409, (name, r.status_code, r.text)
            assert path.name in r.json()["detail"], (name, r.json())
            assert len(client.get("/api/models").json()) >= 2
    finally:
        path.write_bytes(original)
    r = client.post("/api/runs", json={"model_id": good})  # the good model still runs
    assert r.status_code == 200, r.text
    assert client.post("/api/runs/stop").status_code == 200
