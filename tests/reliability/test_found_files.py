"""Files found in the data folder at start-up (issue 12, items 4 and 6).

Malformed or unsafe demo files are quarantined with a warning, never fatal, never followed out
of the file, never read into unbounded memory; the server starts and serves the good ones.
"""

from __future__ import annotations

import logging
from pathlib import Path

import h5py
import numpy as np
import pytest

from sim.dataset import save_demos
from tests.reliability.conftest import make_client
from tests.sim.test_dataset import make_demo

SECRET = np.full((30, 6), 4242.0, dtype=np.float32)


def _huge(path: Path) -> None:
    with h5py.File(path, "a") as f:
        del f["data/demo_0/states"]
        f.create_dataset("data/demo_0/states", shape=(2**40, 11), dtype=np.float64, chunks=(1, 11))


def _sparse(path: Path) -> None:
    with h5py.File(path, "a") as f:
        del f["data/demo_0/states"]
        f.create_dataset("data/demo_0/states", shape=(3_000_000, 11), chunks=(4096, 11))


def _external_link(path: Path) -> None:
    secret = path.parent.parent / "secret.h5"
    with h5py.File(secret, "w") as f:
        f["ft"] = SECRET
    with h5py.File(path, "a") as f:
        for sub in ("obs", "next_obs"):
            del f[f"data/demo_0/{sub}/ft"]
            f[f"data/demo_0/{sub}/ft"] = h5py.ExternalLink(str(secret), "/ft")


def _external_raw(path: Path) -> None:
    raw = path.parent.parent / "secret.raw"
    raw.write_bytes(SECRET.tobytes())
    with h5py.File(path, "a") as f:
        for sub in ("obs", "next_obs"):
            del f[f"data/demo_0/{sub}/ft"]
            f.create_dataset(
                f"data/demo_0/{sub}/ft", shape=SECRET.shape, dtype=np.float32,
                external=[(str(raw), 0, SECRET.nbytes)],
            )  # fmt: skip


@pytest.mark.parametrize("damage", [_huge, _sparse, _external_link, _external_raw])
def test_bad_file_found_at_start_is_quarantined_not_fatal(
    tmp_path: Path, damage, caplog: pytest.LogCaptureFixture
) -> None:
    data = tmp_path / "data"
    (data / "demos").mkdir(parents=True)
    good = save_demos(data / "demos" / "demo_000001.hdf5", [make_demo(30, n_arms=1)])
    bad = save_demos(data / "demos" / "demo_000002.hdf5", [make_demo(30, n_arms=1, seed=1)])
    damage(bad)
    with caplog.at_level(logging.WARNING), make_client(data) as c:
        demos = c.get("/api/demos").json()
        served = c.get("/api/demos/1/file").content
        assert c.get("/api/demos/2/file").status_code == 404
    assert [d["id"] for d in demos] == [1]
    assert served == good.read_bytes()
    assert not bad.exists() and (data / "quarantine" / bad.name).exists()
    assert any("demo_000002.hdf5" in r.getMessage() for r in caplog.records)
    assert SECRET.tobytes()[:24] not in served


def test_file_of_several_demos_is_split_and_kept(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "demos").mkdir(parents=True)
    many = save_demos(
        data / "demos" / "generated.hdf5", [make_demo(20, n_arms=1, seed=i) for i in range(3)]
    )
    content = many.read_bytes()
    with make_client(data) as c:
        demos = c.get("/api/demos").json()
    assert [d["n_samples"] for d in demos] == [20, 20, 20]
    assert (data / "quarantine" / "generated.hdf5").read_bytes() == content  # original kept
