"""Catalogue rows vs files: start-up reconciliation, ids not paths, WAL."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from server.catalog import Catalog, NotFoundError


def _demo(cat: Catalog, **kw: object):
    args = dict(
        operator="bob", scene="single", tolerance_mm=5.0, mode="space_mouse",
        n_samples=3, duration_s=0.04, success=False,
    )  # fmt: skip
    args.update(kw)
    return cat.add_demo(**args)  # type: ignore[arg-type]


def test_wal_and_names_from_ids(tmp_path: Path) -> None:
    cat = Catalog(tmp_path)
    d = _demo(cat)
    assert d.file == f"demos/demo_{d.id:06d}.hdf5"
    m = cat.add_model(kind="enbip", observe=("ft",), demo_ids=(d.id,), suffix=".npz")
    assert m.file == f"models/model_{m.id:06d}.npz"
    assert "file" not in d.to_json() and "file" not in m.to_json()
    cat.close()
    with sqlite3.connect(tmp_path / "catalog.sqlite3") as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_reconcile_drops_missing_and_lists_orphans(tmp_path: Path) -> None:
    cat = Catalog(tmp_path)
    kept = _demo(cat)
    cat.path_of(kept.file).write_bytes(b"x")
    gone = _demo(cat)  # no file written
    model = cat.add_model(kind="bc", observe=("joints",), demo_ids=(kept.id,), suffix=".npz")
    (tmp_path / "demos" / "stray.hdf5").write_bytes(b"y")
    (tmp_path / "demos" / ".tmp-partial").write_bytes(b"z")  # temp files are not orphans
    rec = cat.reconcile()
    assert rec.dropped_demos == (gone.id,)
    assert rec.dropped_models == (model.id,)
    assert rec.orphan_demo_files == ("demos/stray.hdf5",)
    assert [d.id for d in cat.list_demos()] == [kept.id]
    with pytest.raises(NotFoundError, match=str(gone.id)):
        cat.get_demo(gone.id)
    assert cat.reconcile().dropped_demos == ()  # idempotent


def test_delete_removes_file_and_row(tmp_path: Path) -> None:
    cat = Catalog(tmp_path)
    d = _demo(cat)
    cat.path_of(d.file).write_bytes(b"x")
    cat.delete_demo(d.id)
    assert not cat.path_of(d.file).exists()
    with pytest.raises(NotFoundError):
        cat.delete_demo(d.id)
    with pytest.raises(NotFoundError):
        cat.set_demo_success(d.id, True)


def test_runs_open_and_close_once(tmp_path: Path) -> None:
    cat = Catalog(tmp_path)
    run = cat.add_run(model_id=3)
    assert run.stopped is None
    closed = cat.finish_run(run.id, "stopped")
    assert closed.outcome == "stopped" and closed.stopped is not None
    assert cat.finish_run(run.id, "again").outcome == "stopped"  # first outcome wins
