"""A full disk never crashes the server or loses a recording (issue 12, item 2).

The data folder lives on a 20 MB tmpfs the test mounts (CI runs as root; a failed mount fails the
test, it never skips). The disk is filled to the last byte, then: SQLite writes, demo saves and
model saves answer 507 with a JSON message, the server stays up, and the recording is kept in
memory and saved by the same stop call once space is freed.
"""

from __future__ import annotations

import errno
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from sim.dataset import load_demos
from tests.reliability.conftest import ServeProcess


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "small"
    mnt.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=20m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.fail(f"cannot mount a 20 MB tmpfs (the test needs root): {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def fill(folder: Path, name: str, *, leave: int = 0) -> Path:
    """Write a filler file until the filesystem has at most ``leave`` bytes left; returns it."""
    filler = folder / name
    with filler.open("wb", buffering=0) as fh:
        for size in (1 << 20, 1 << 16, 1 << 12, 1 << 9, 1):
            while True:
                st = os.statvfs(folder)
                if leave and st.f_bavail * st.f_frsize - size < leave:
                    break
                try:
                    fh.write(b"\xff" * size)
                except OSError as exc:
                    assert exc.errno == errno.ENOSPC
                    break
    return filler


def _json_507(r: httpx.Response) -> str:
    assert r.status_code == 507, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/json")
    return str(r.json()["detail"])


def test_disk_full_answers_507_and_keeps_the_recording(small_fs: Path, tmp_path: Path) -> None:
    data = small_fs / "data"
    srv = ServeProcess(data)
    srv.log_path = tmp_path / "serve.log"  # not on the full disk
    with srv:
        api = httpx.Client(base_url=srv.url, timeout=30)
        assert api.post("/api/recording/start").status_code == 200
        time.sleep(0.3)
        first = api.post("/api/recording/stop")
        assert first.status_code == 200, first.text
        assert api.post("/api/recording/start").status_code == 200  # training needs two
        time.sleep(0.3)
        second = api.post("/api/recording/stop")
        assert second.status_code == 200, second.text
        assert api.post("/api/recording/start").status_code == 200
        time.sleep(2.0)
        # Room for the catalogue row, not for the demo file (this used to segfault in libhdf5).
        fillers = [fill(small_fs, "filler-1.bin", leave=48 << 10)]
        msg = _json_507(api.post("/api/recording/stop"))
        assert "kept in memory" in msg and "/api/recording/stop" in msg
        assert api.get("/api/health").status_code == 200  # still up
        assert srv.proc is not None and srv.proc.poll() is None

        fillers.append(fill(small_fs, "filler-2.bin"))  # not a byte left: SQLite fails too
        demo_url = f"/api/demos/{first.json()['id']}"
        msg = _json_507(api.post("/api/studies", json={"name": "pilot"}))  # SQLite only
        assert "disk" in msg.lower()
        assert "disk" in _json_507(api.patch(demo_url, json={"success": True})).lower()  # + file
        assert api.get(demo_url).json()["success"] is False  # nothing half-changed
        pair = [first.json()["id"], second.json()["id"]]
        train = {"kind": "promp", "demo_ids": pair, "observe": ["ft"]}
        assert "model file" in _json_507(api.post("/api/models", json=train))
        again = api.post("/api/recording/start")  # a pending recording is never overwritten
        assert again.status_code == 409 and "unsaved" in again.json()["detail"]
        _json_507(api.post("/api/recording/stop"))  # still full: still kept

        for filler in fillers:
            filler.unlink()
        saved = api.post("/api/recording/stop")
        assert saved.status_code == 200, saved.text
        demo = saved.json()
        assert demo["n_samples"] > 10
        body = api.get(f"/api/demos/{demo['id']}/file").content
        (small_fs / "back.hdf5").write_bytes(body)
        assert load_demos(small_fs / "back.hdf5")[0].n_samples == demo["n_samples"]
        assert api.post("/api/recording/stop").status_code == 409  # nothing left to save
        ids = [d["id"] for d in api.get("/api/demos").json()]
        assert ids == [*pair, demo["id"]]
        srv.kill(15)
    assert not list((data / "demos").glob(".demo_*.tmp"))  # no half-written temp file left


def test_full_disk_in_the_catalogue_names_it(small_fs: Path) -> None:
    from server.catalog import Catalog
    from server.storage import StorageFullError

    cat = Catalog(small_fs / "data")
    try:
        row = dict(operator=None, scene="single", tolerance_mm=5.0, mode="idle", n_samples=2,
                   duration_s=0.1, success=False)  # fmt: skip
        cat.add_demo(**row)  # type: ignore[arg-type]
        fill(small_fs, "filler.bin")
        with pytest.raises(StorageFullError, match="catalogue") as err:
            for _ in range(200):  # until the WAL needs a new page
                cat.add_demo(**row)  # type: ignore[arg-type]
        assert str(cat.file) in str(err.value)
        n = len(cat.list_demos())
        (small_fs / "filler.bin").unlink()
        cat.add_demo(**row)  # type: ignore[arg-type]
        assert len(cat.list_demos()) == n + 1  # usable again once space is freed
    finally:
        cat.close()
