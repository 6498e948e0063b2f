"""``kill -9`` of a real ``bimanual serve`` mid-recording (and mid-save), then a restart.

Every earlier demo loads bit-for-bit (file hashes and arrays), the interrupted demo is absent
(or catalogued, complete and loadable), and catalogue rows and files agree after start-up.
"""

from __future__ import annotations

import contextlib
import hashlib
import signal
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from sim.dataset import load_demos
from tests.reliability.conftest import ServeProcess


def _record(url: str, seconds: float) -> int:
    assert httpx.post(f"{url}/api/recording/start", json={"operator": "P07"}).status_code == 200
    time.sleep(seconds)
    r = httpx.post(f"{url}/api/recording/stop", timeout=30)
    assert r.status_code == 200, r.text
    return int(r.json()["id"])


def _file(data: Path, demo_id: int) -> Path:
    return data / "demos" / f"demo_{demo_id:06d}.hdf5"


def _snapshot(path: Path) -> tuple[str, dict[str, np.ndarray]]:
    demo = load_demos(path).demos[0]
    arrays = {f"obs/{k}": v for k, v in demo.obs.items()}
    arrays |= {"actions": demo.actions, "states": demo.states}
    return hashlib.sha256(path.read_bytes()).hexdigest(), arrays


def _assert_catalogue_matches_files(url: str, data: Path) -> list[int]:
    """Every row has a loadable file; every (non-temporary) file has a row."""
    listed = httpx.get(f"{url}/api/demos").json()
    ids = [d["id"] for d in listed]
    for d in listed:
        path = _file(data, d["id"])
        assert path.is_file(), f"row {d['id']} has no file"
        demo = load_demos(path).demos[0]
        assert demo.n_samples == d["n_samples"], d
    files = {p.name for p in (data / "demos").iterdir() if not p.name.startswith(".")}
    assert files == {_file(data, i).name for i in ids}, (files, ids)
    with sqlite3.connect(data / "catalog.sqlite3") as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    return ids


def test_kill_9_mid_recording_and_mid_save_loses_no_earlier_demo(tmp_path: Path) -> None:
    data = tmp_path / "data"
    srv = ServeProcess(data).start()
    try:
        kept = [_record(srv.url, 0.4) for _ in range(3)]
        before = {i: _snapshot(_file(data, i)) for i in kept}
        assert httpx.post(f"{srv.url}/api/recording/start").status_code == 200
        time.sleep(0.6)  # samples are being recorded now
        srv.kill(signal.SIGKILL)
        assert srv.proc is not None and srv.proc.returncode == -signal.SIGKILL
    finally:
        srv.kill()

    srv = ServeProcess(data).start()
    try:
        ids = _assert_catalogue_matches_files(srv.url, data)
        assert ids[: len(kept)] == kept
        extra = [i for i in ids if i not in kept]
        assert extra == [], f"interrupted recording catalogued as {extra} but was never stopped"
        for i in kept:
            digest, arrays = _snapshot(_file(data, i))
            assert digest == before[i][0], f"demo {i} changed on disk"
            for key, value in before[i][1].items():
                np.testing.assert_array_equal(arrays[key], value, err_msg=f"demo {i} {key}")
            assert httpx.get(f"{srv.url}/api/demos/{i}/file").content == _file(data, i).read_bytes()

        # Now kill while the demo is being written (stop in flight).
        assert httpx.post(f"{srv.url}/api/recording/start").status_code == 200
        time.sleep(1.5)
        stopper = threading.Thread(
            target=lambda: _swallow(lambda: httpx.post(f"{srv.url}/api/recording/stop"))
        )
        stopper.start()
        time.sleep(0.01)
        srv.kill(signal.SIGKILL)
        stopper.join(timeout=10)
    finally:
        srv.kill()

    srv = ServeProcess(data).start()
    try:
        ids = _assert_catalogue_matches_files(srv.url, data)
        assert ids[: len(kept)] == kept and len(ids) <= len(kept) + 1
        for i in kept:
            assert _snapshot(_file(data, i))[0] == before[i][0]
        assert _record(srv.url, 0.3) > max(ids)  # recording works after two crashes
    finally:
        srv.kill(signal.SIGTERM)
        srv.kill()


def _swallow(fn: object) -> None:
    with contextlib.suppress(httpx.HTTPError):  # the server died under the request: expected
        fn()  # type: ignore[operator]
