"""``bimanual demos export --format lerobot``: LeRobot's v3.0 folder, read back with pyarrow and
loaded by LeRobot's own ``LeRobotDataset`` (the ``[lerobot]`` extra), values as in the HDF5."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from server.cli import main
from sim.dataset import load_demos, save_demos
from sim.lerobot_export import ExportError, export_lerobot, frame_arrays, state_names
from tests.extras import require
from tests.sim.test_dataset import make_demo


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def hdf5(tmp_path_factory: pytest.TempPathFactory) -> Path:
    demos = [make_demo(40, seed=1), make_demo(25, seed=2, success=False), make_demo(33, seed=3)]
    return save_demos(tmp_path_factory.mktemp("h5") / "demos.hdf5", demos)


def test_export_writes_the_v3_layout_with_the_hdf5_values(hdf5: Path, tmp_path: Path) -> None:
    pq = require("pyarrow.parquet", extra="export")
    pd = require("pandas", extra="export")
    rc, out, _ = _cli("demos", "export", "--demos", str(hdf5), "--out", str(tmp_path / "ds"))
    assert rc == 0 and "2 episodes, 73 frames at 100 Hz" in out
    root = tmp_path / "ds"
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 100
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, 73, 1)
    assert info["features"]["observation.state"]["shape"] == [50]
    assert info["features"]["observation.state"]["names"] == state_names(["ur5", "ur10"])
    frames = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pydict()
    assert frames["episode_index"] == [0] * 40 + [1] * 33
    assert frames["index"] == list(range(73))
    assert frames["frame_index"] == list(range(40)) + list(range(33))
    np.testing.assert_allclose(frames["timestamp"][:3], [0.0, 0.01, 0.02], atol=1e-7)
    successful = load_demos(hdf5).subset("successful")
    want = [frame_arrays(d) for d in successful]
    for key in ("observation.state", "observation.environment_state", "action"):
        np.testing.assert_array_equal(
            np.array(frames[key], np.float32), np.concatenate([w[key] for w in want])
        )
    np.testing.assert_array_equal(want[1]["action"], successful[1].actions)
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert episodes["length"] == [40, 33]
    assert episodes["dataset_from_index"] == [0, 40] and episodes["dataset_to_index"] == [40, 73]
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.loc[episodes["tasks"][0][0], "task_index"] == 0
    stats = json.loads((root / "meta/stats.json").read_text())
    action = np.concatenate([w["action"] for w in want]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], action.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats["action"]["q50"], np.median(action, 0), rtol=1e-6)
    assert stats["index"]["max"] == [72] and stats["action"]["count"] == [73]


def test_export_refuses_an_existing_folder_and_mixed_rates(hdf5: Path, tmp_path: Path) -> None:
    require("pyarrow", extra="export")
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep.txt").write_text("mine")
    rc, _, err = _cli("demos", "export", "--demos", str(hdf5), "--out", str(tmp_path / "taken"))
    assert rc == 2 and "expected a new folder" in err
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["keep.txt"]
    slow = make_demo(20, seed=4)
    slow.obs["time"] = (np.arange(20) / 50.0).astype(np.float32)[:, None]
    with pytest.raises(ExportError, match="one integral recording rate"):
        export_lerobot([make_demo(20), slow], tmp_path / "mixed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]  # no temporary left behind


@pytest.fixture(scope="module")
def sim_export(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two short scripted single-arm demos and their export with the overhead camera."""
    tmp = tmp_path_factory.mktemp("sim")
    rc, _, _ = _cli("demos", "generate", "--scene", "single", "--n", "2", "--duration", "4",
                    "--seed", "5", "--workers", "2", "--out", str(tmp))  # fmt: skip
    assert rc == 0
    rc, _, err = _cli("demos", "export", "--demos", str(tmp / "demos.hdf5"), "--camera",
                      "--workers", "2", "--out", str(tmp / "lerobot"))  # fmt: skip
    assert rc == 0, err
    return tmp / "demos.hdf5", tmp / "lerobot"


def test_lerobot_loads_the_export_with_the_hdf5_values_and_camera_frames(sim_export) -> None:
    lerobot_dataset = require("lerobot.datasets.lerobot_dataset", extra="lerobot")
    path, root = sim_export
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HF_HUB_OFFLINE", "1")  # a local folder: nothing may come from the hub
        ds = lerobot_dataset.LeRobotDataset("bimanual/scripted", root=root)
    demos = list(load_demos(path))
    assert ds.num_episodes == len(demos) == 2 and ds.fps == 100
    assert len(ds) == sum(d.n_samples for d in demos)
    start = 0
    for e, demo in enumerate(demos):
        want = frame_arrays(demo)
        for i in (0, demo.n_samples // 2, demo.n_samples - 1):
            item = ds[start + i]
            assert int(item["episode_index"]) == e and int(item["frame_index"]) == i
            assert float(item["timestamp"]) == pytest.approx(i / 100, abs=1e-6)
            assert item["task"] == "insert the bracket onto the pegs with one arm (1 mm clearance)"
            for key in ("observation.state", "observation.environment_state", "action"):
                assert tuple(item[key].shape) == want[key].shape[1:]
                np.testing.assert_array_equal(item[key].numpy(), want[key][i])
            image = item["observation.images.overhead"]
            assert tuple(image.shape) == (3, 96, 128) and 0.0 <= float(image.min()) < 1.0
        first = ds[start]["observation.images.overhead"].numpy()
        last = ds[start + demo.n_samples - 1]["observation.images.overhead"].numpy()
        assert np.abs(first - last).mean() > 1e-3  # the arm moved in view
        start += demo.n_samples
    assert set(ds.meta.stats) >= {"observation.state", "action", "observation.images.overhead"}
    action_min = np.concatenate([d.actions for d in demos]).min(0)
    np.testing.assert_allclose(ds.meta.stats["action"]["min"], action_min, rtol=1e-6)
