"""Start-up: catalogue and files are made to agree; settings and CLI validate their input."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from server.cli import build_parser
from server.session import SessionConfig
from server.settings import ServerSettings, SettingsError
from server.simloop import RealTimeClock, drag_wrench
from tests.server.conftest import make_client


def test_restart_reconciles_catalogue_with_files(tmp_path: Path) -> None:
    with make_client(tmp_path, pick_up=False) as c:
        for _ in range(2):
            c.post("/api/recording/start")
            time.sleep(0.15)
            assert c.post("/api/recording/stop").status_code == 200
        first, second = (d["id"] for d in c.get("/api/demos").json())
    (tmp_path / "demos" / f"demo_{first:06d}.hdf5").unlink()  # file lost
    orphan = tmp_path / "demos" / f"demo_{second:06d}.hdf5"
    orphan.rename(tmp_path / "demos" / "copied-in.hdf5")  # file without a row
    (tmp_path / "demos" / "junk.hdf5").write_bytes(b"not hdf5")
    with make_client(tmp_path, pick_up=False) as c:
        demos = c.get("/api/demos").json()
        rec = c.app.state.bm.reconciliation
        row = c.app.state.bm.catalog.get_demo(demos[0]["id"])
    assert rec.dropped_demos == (first, second)
    assert len(demos) == 1 and demos[0]["id"] > second  # the orphan was catalogued in place
    files = sorted(p.name for p in (tmp_path / "demos").iterdir())
    assert files == ["copied-in.hdf5"]
    assert row.file == "demos/copied-in.hdf5"
    quarantined = sorted(p.name for p in (tmp_path / "quarantine").iterdir())
    assert quarantined == ["junk.hdf5"]  # unreadable file moved aside, not deleted


def test_startup_deletes_temp_files_of_interrupted_saves(tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    demos.mkdir(parents=True)
    leftovers = [demos / ".demo_000003.hdf5.0a1b2c3d4e5f.tmp", demos / ".demo_000009.hdf5.ff.tmp"]
    for p in leftovers:
        p.write_bytes(b"\x89HDF half-written")  # what a kill -9 during save_demos leaves
    model_tmp = tmp_path / "models" / ".model_000002.0a1b2c.tmp.npz"  # of save_via_temp
    model_tmp.parent.mkdir()
    model_tmp.write_bytes(b"PK half-written")
    kept = [demos / ".tmp-partial", demos / ".model_000001.npz.aa.tmp"]
    for p in kept:
        p.write_bytes(b"not ours to delete")
    (demos / "demo_notes.tmp").write_bytes(b"not ours to delete")
    with make_client(tmp_path, pick_up=False) as c:
        rec = c.app.state.bm.reconciliation
        assert c.get("/api/demos").json() == []
    assert rec.removed_temp_files == (
        *(f"demos/{p.name}" for p in sorted(leftovers)),
        f"models/{model_tmp.name}",
    )
    assert not model_tmp.exists()
    assert not any(p.exists() for p in leftovers)
    assert all(p.exists() for p in kept)
    assert rec.orphan_demo_files == ("demos/demo_notes.tmp",)  # visible, still not deleted
    assert (tmp_path / "quarantine" / "demo_notes.tmp").exists()  # unreadable: moved aside


@pytest.mark.parametrize(
    "kw", [{"port": 70000}, {"tolerance_mm": 0.0}, {"tolerance_mm": float("nan")},
           {"publish_hz": 0.0}, {"publish_hz": 1000.0}, {"start_margin_m": 1.0}],
)  # fmt: skip
def test_settings_reject_bad_values(kw: dict) -> None:
    with pytest.raises(SettingsError, match=next(iter(kw))):
        ServerSettings(**kw)


def test_serve_cli_parses_options() -> None:
    args = build_parser().parse_args(
        ["serve", "--port", "8123", "--data", "/tmp/x", "--scene", "single", "--tolerance", "3"]
    )
    assert (args.host, args.port, args.data, args.scene, args.tolerance) == (
        "127.0.0.1", 8123, Path("/tmp/x"), "single", 3.0,
    )  # fmt: skip
    with pytest.raises(SystemExit):
        build_parser().parse_args(["serve", "--scene", "triple"])


def test_serve_cli_rejects_bad_tolerance(capsys: pytest.CaptureFixture[str]) -> None:
    args = build_parser().parse_args(["serve", "--tolerance", "-1"])
    assert args.func(args) == 2
    out = capsys.readouterr().out
    assert out == "bimanual serve: --tolerance must be in [0.2, 10] mm, got -1.0\n"


def test_clock_drops_backlog_instead_of_bursting() -> None:
    clock = RealTimeClock(control_hz=500.0, max_lag_s=0.1)
    clock.restart(0.0)
    now = time.monotonic()
    assert clock.due_ticks(now + 0.05) == pytest.approx(25, abs=1)
    assert clock.due_ticks(now + 5.0) <= 2  # 5 s behind: skip ahead, do not replay 2500 ticks
    assert clock.dropped_s > 4.0


def test_drag_wrench_points_at_target_and_saturates() -> None:
    from sim.scene import SceneConfig

    cfg = SessionConfig(scene=SceneConfig(scene="single"))
    pose = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    w = drag_wrench(pose_arr(pose), pose_arr([0.01, 0, 0, 1, 0, 0, 0]), cfg)
    assert w[0] == pytest.approx(cfg.drag_stiffness[0] * 0.01) and abs(w[1]) < 1e-12
    far = drag_wrench(pose_arr(pose), pose_arr([5.0, 0, 0, 1, 0, 0, 0]), cfg)
    assert far[0] == pytest.approx(cfg.drag_max[0])
    # 90° about z: torque about +z, saturated
    s = 2**-0.5
    rot = drag_wrench(pose_arr(pose), pose_arr([0, 0, 0, s, 0, 0, s]), cfg)
    assert rot[5] > 0 and rot[5] == pytest.approx(cfg.drag_max[1])


def pose_arr(p: list[float]):
    import numpy as np

    return np.asarray(p, dtype=float)
