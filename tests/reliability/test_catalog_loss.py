"""Losing the catalogue never loses a demo (issue 12, item 1).

The catalogue is deleted, left zero-length, copied without its ``-wal`` file, or replaced by
garbage; every demo file must survive byte for byte, and (except for garbage, which is refused
with an error naming the file) be listed again under its old id, rebuilt from the file's own
metadata.
"""

from __future__ import annotations

import hashlib
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from server.catalog import CatalogError
from tests.reliability.conftest import make_client

N_DEMOS = 5


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict]]:
    """A data folder with five recorded demos; also a copy of the catalogue without its WAL."""
    data = tmp_path_factory.mktemp("catalog-src")
    no_wal = tmp_path_factory.mktemp("no-wal") / "catalog.sqlite3"
    with make_client(data) as c:
        for i in range(N_DEMOS):  # demo 2 is marked successful: the mark must survive too
            assert c.post("/api/recording/start", json={"operator": f"P{i}"}).status_code == 200
            time.sleep(0.12)
            assert c.post("/api/recording/stop").status_code == 200
        assert c.patch("/api/demos/2", json={"success": True}).status_code == 200
        demos = c.get("/api/demos").json()
        shutil.copyfile(data / "catalog.sqlite3", no_wal)  # while the server holds its WAL
    return data, no_wal, demos


def _deleted(cat: Path, no_wal: Path) -> None:
    cat.unlink()


def _zero_length(cat: Path, no_wal: Path) -> None:
    cat.write_bytes(b"")


def _missing_wal(cat: Path, no_wal: Path) -> None:
    shutil.copyfile(no_wal, cat)


@pytest.mark.parametrize("lose", [_deleted, _zero_length, _missing_wal])
def test_lost_catalogue_keeps_every_demo(
    source: tuple[Path, Path, list[dict]], tmp_path: Path, lose: Callable[[Path, Path], None]
) -> None:
    src, no_wal, before = source
    data = tmp_path / "data"
    shutil.copytree(src / "demos", data / "demos")
    shutil.copyfile(src / "catalog.sqlite3", data / "catalog.sqlite3")
    lose(data / "catalog.sqlite3", no_wal)
    files = sorted((data / "demos").iterdir())
    assert len(files) == N_DEMOS
    sums = {p.name: _sha(p) for p in files}
    with make_client(data) as c:
        after = c.get("/api/demos").json()
        served = {d["id"]: c.get(f"/api/demos/{d['id']}/file").content for d in after}
    assert {p.name: _sha(p) for p in sorted((data / "demos").iterdir())} == sums
    assert [d["id"] for d in after] == [d["id"] for d in before]
    for old, new in zip(before, after, strict=True):
        for key in ("operator", "scene", "mode", "n_samples", "success"):
            assert new[key] == old[key], key
        assert new["duration_s"] == pytest.approx(old["duration_s"])
        name = f"demo_{old['id']:06d}.hdf5"
        assert hashlib.sha256(served[old["id"]]).hexdigest() == sums[name]
    # A second start finds nothing to import and changes nothing.
    with make_client(data) as c:
        assert [d["id"] for d in c.get("/api/demos").json()] == [d["id"] for d in before]
        assert c.app.state.bm.reconciliation.orphan_demo_files == ()
    assert {p.name: _sha(p) for p in sorted((data / "demos").iterdir())} == sums


def test_new_recording_after_rebuild_never_overwrites(
    source: tuple[Path, Path, list[dict]], tmp_path: Path
) -> None:
    src, _, before = source
    data = tmp_path / "data"
    shutil.copytree(src / "demos", data / "demos")
    sums = {p.name: _sha(p) for p in (data / "demos").iterdir()}
    with make_client(data) as c:
        assert c.post("/api/recording/start").status_code == 200
        time.sleep(0.12)
        r = c.post("/api/recording/stop")
        assert r.status_code == 200, r.text
        assert r.json()["id"] > max(d["id"] for d in before)
    for name, digest in sums.items():
        assert _sha(data / "demos" / name) == digest


def test_corrupt_catalogue_is_refused_naming_the_file(
    source: tuple[Path, Path, list[dict]], tmp_path: Path
) -> None:
    src, _, _ = source
    data = tmp_path / "data"
    shutil.copytree(src / "demos", data / "demos")
    garbage = b"this is not a SQLite database " * 200
    (data / "catalog.sqlite3").write_bytes(garbage)
    sums = {p.name: _sha(p) for p in (data / "demos").iterdir()}
    with pytest.raises(CatalogError, match=str(data / "catalog.sqlite3")) as err, make_client(data):
        pass
    assert "move it aside" in str(err.value)
    assert (data / "catalog.sqlite3").read_bytes() == garbage  # left for the operator
    assert {p.name: _sha(p) for p in (data / "demos").iterdir()} == sums


def test_serve_names_a_corrupt_catalogue_and_exits(tmp_path: Path) -> None:
    import subprocess

    from tests.reliability.conftest import bimanual_command, free_port

    data = tmp_path / "data"
    data.mkdir()
    (data / "catalog.sqlite3").write_bytes(b"garbage, not SQLite " * 100)
    done = subprocess.run(
        [*bimanual_command(), "serve", "--port", str(free_port()), "--data", str(data),
         "--no-ui", "--spacemouse", "off"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert str(data / "catalog.sqlite3") in done.stdout and "Traceback" not in done.stderr
