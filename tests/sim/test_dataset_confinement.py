"""Demo files are confined to themselves (issue 12, items 4 and 6).

A file must never make ``load_demos`` read another file (external raw storage, external links,
virtual datasets), alias its own members (soft links), or allocate more than it stores (a huge or
sparse declared shape); a symlinked path is never followed.
"""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

from sim.dataset import DemoFileError, load_demos, save_demos
from tests.sim.test_dataset import make_demo

N = 40
SECRET = np.arange(N * 12, dtype=np.float32).reshape(N, 12) + 1234.0
"""What an outside file holds: exactly the shape obs/ft has, so a followed link would load."""


@pytest.fixture
def demo_file(tmp_path: Path) -> Path:
    return save_demos(tmp_path / "demo.hdf5", [make_demo(N, n_arms=2)])


@pytest.fixture
def secret_h5(tmp_path: Path) -> Path:
    path = tmp_path / "secret.h5"
    with h5py.File(path, "w") as f:
        f["ft"] = SECRET
    return path


def _swap(path: Path, key: str, make) -> None:
    with h5py.File(path, "a") as f:
        del f[key]
        make(f, key)


def _external_raw(secret: Path):
    raw = secret.parent / "secret.raw"
    raw.write_bytes(SECRET.tobytes())
    return lambda f, key: f.create_dataset(
        key, shape=SECRET.shape, dtype=np.float32, external=[(str(raw), 0, SECRET.nbytes)]
    )


def _external_link(secret: Path):
    return lambda f, key: f.__setitem__(key, h5py.ExternalLink(str(secret), "/ft"))


def _virtual(secret: Path):
    def make(f: h5py.File, key: str) -> None:
        layout = h5py.VirtualLayout(shape=SECRET.shape, dtype=np.float32)
        layout[:] = h5py.VirtualSource(str(secret), "ft", shape=SECRET.shape)
        f.create_virtual_dataset(key, layout)

    return make


def _soft_link(secret: Path):
    return lambda f, key: f.__setitem__(key, h5py.SoftLink("/data/demo_0/obs/joint_vel"))


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (_external_raw, "external storage"),
        (_external_link, "external link"),
        (_virtual, "virtual dataset"),
        (_soft_link, "soft link"),
    ],
)
def test_links_out_of_the_file_are_refused(
    demo_file: Path, secret_h5: Path, make, message: str
) -> None:
    for key in ("data/demo_0/obs/ft", "data/demo_0/next_obs/ft"):
        _swap(demo_file, key, make(secret_h5))
    with pytest.raises(DemoFileError, match=message) as err:
        load_demos(demo_file)
    assert str(demo_file) in str(err.value) and "data/demo_0/" in str(err.value)


def test_huge_declared_shape_is_refused_before_reading(demo_file: Path) -> None:
    with h5py.File(demo_file, "a") as f:
        del f["data/demo_0/states"]
        f.create_dataset("data/demo_0/states", shape=(2**40, 11), dtype=np.float64, chunks=(1, 11))
    with pytest.raises(DemoFileError, match="declares"):
        load_demos(demo_file)


def test_sparse_dataset_is_refused_with_bounded_memory(demo_file: Path) -> None:
    """A small file declaring 200 MB it does not store never costs 200 MB."""
    with h5py.File(demo_file, "a") as f:
        del f["data/demo_0/states"]
        f.create_dataset(
            "data/demo_0/states", shape=(2_000_000, 11), dtype=np.float64, chunks=(4096, 11)
        )
    assert demo_file.stat().st_size < 1_000_000
    tracemalloc.start()
    try:
        with pytest.raises(DemoFileError, match="stores only"):
            load_demos(demo_file)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20_000_000


def test_symlinked_file_is_not_followed(demo_file: Path, tmp_path: Path) -> None:
    link = tmp_path / "link.hdf5"
    os.symlink(demo_file, link)
    with pytest.raises(DemoFileError, match="symbolic link"):
        load_demos(link)
    assert len(load_demos(demo_file)) == 1  # the target itself is fine
