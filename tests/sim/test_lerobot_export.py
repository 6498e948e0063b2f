"""``bimanual demos export --format lerobot``: LeRobot's v3.0 folder, read back with pyarrow and
loaded by LeRobot's own ``LeRobotDataset`` (the ``[lerobot]`` extra), values as in the HDF5."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from server.cli import main
from sim.dataset import load_demos, save_demos
from sim.lerobot_export import (
    CAMERA_KEY,
    ExportError,
    export_lerobot,
    frame_arrays,
    state_names,
    stats_frames,
)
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
    require("pyarrow", extra="export")
    tmp = tmp_path_factory.mktemp("sim")
    rc, _, _ = _cli("demos", "generate", "--scene", "single", "--n", "2", "--duration", "4",
                    "--seed", "5", "--workers", "2", "--out", str(tmp))  # fmt: skip
    assert rc == 0
    rc, _, err = _cli("demos", "export", "--demos", str(tmp / "demos.hdf5"), "--camera",
                      "--workers", "2", "--out", str(tmp / "lerobot"))  # fmt: skip
    assert rc == 0, err
    return tmp / "demos.hdf5", tmp / "lerobot"


_LOADER = """
import json, sys
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root, out, *picks = sys.argv[1:]
ds = LeRobotDataset("bimanual/scripted", root=root)
arrays, items = {}, []
for i in map(int, picks):
    item = ds[i]
    items.append({k: (v if isinstance(v, str) else v.numpy().tolist() if v.ndim == 0 else None)
                  for k, v in item.items()})
    for k, v in item.items():
        if not isinstance(v, str) and v.ndim > 0:
            arrays[f"{i}/{k}"] = v.numpy()
arrays["stats/action/min"] = np.asarray(ds.meta.stats["action"]["min"])
np.savez(out + ".npz", **arrays)
meta = {"num_episodes": ds.num_episodes, "fps": ds.fps, "len": len(ds), "items": items,
        "stats": sorted(ds.meta.stats)}
open(out + ".json", "w").write(json.dumps(meta))
"""


def _lerobot_python() -> str:
    """The interpreter that has LeRobot: ``BIMANUAL_LEROBOT_PYTHON`` (scripts/test.sh keeps it
    in its own virtualenv: its pins downgrade numpy), else this one if it has LeRobot."""
    python = os.environ.get("BIMANUAL_LEROBOT_PYTHON")
    if python:
        return python
    require("lerobot.datasets.lerobot_dataset", extra="lerobot")
    return sys.executable


def test_lerobot_loads_the_export_with_the_hdf5_values_and_camera_frames(
    sim_export, tmp_path: Path
) -> None:
    python = _lerobot_python()
    path, root = sim_export
    demos = list(load_demos(path))
    starts = np.cumsum([0] + [d.n_samples for d in demos])
    picks = [(e, int(starts[e]) + i) for e, d in enumerate(demos)
             for i in (0, d.n_samples // 2, d.n_samples - 1)]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}  # a local folder: nothing may come from the hub
    script = tmp_path / "load.py"
    script.write_text(_LOADER)
    done = subprocess.run([python, str(script), str(root), str(tmp_path / "loaded"),
                           *(str(g) for _, g in picks)], env=env, capture_output=True, text=True,
                          timeout=900)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    meta = json.loads((tmp_path / "loaded.json").read_text())
    arrays = np.load(tmp_path / "loaded.npz")
    assert meta["num_episodes"] == len(demos) == 2 and meta["fps"] == 100
    assert meta["len"] == sum(d.n_samples for d in demos)
    for (e, g), item in zip(picks, meta["items"], strict=True):
        i = g - int(starts[e])
        want = frame_arrays(demos[e])
        assert item["episode_index"] == e and item["frame_index"] == i and item["index"] == g
        assert item["timestamp"] == pytest.approx(i / 100, abs=1e-6)
        assert item["task"] == "insert the bracket onto the pegs with one arm (1 mm clearance)"
        for key in ("observation.state", "observation.environment_state", "action"):
            np.testing.assert_array_equal(arrays[f"{g}/{key}"], want[key][i])
        image = arrays[f"{g}/observation.images.overhead"]
        assert image.shape == (3, 96, 128) and 0.0 <= image.min() < 1.0
    for e in range(len(demos)):  # the arm moved in view between an episode's first and last frame
        first, _, last = (arrays[f"{g}/observation.images.overhead"] for ee, g in picks if ee == e)
        assert np.abs(first - last).mean() > 1e-3
    assert set(meta["stats"]) >= {"observation.state", "action", "observation.images.overhead"}
    action_min = np.concatenate([d.actions for d in demos]).min(0)
    np.testing.assert_allclose(arrays["stats/action/min"], action_min, rtol=1e-6)
    image_stats = json.loads((root / "meta/stats.json").read_text())[CAMERA_KEY]
    assert image_stats["count"] == [sum(len(stats_frames(d.n_samples)) for d in demos)]


def test_image_statistics_sample_frames_as_lerobot_does() -> None:
    assert stats_frames(50).tolist() == list(range(50))  # fewer than 100: every frame
    few = stats_frames(401)
    assert len(few) == 100 and few[0] == 0 and few[-1] == 400 and np.all(np.diff(few) > 0)
    assert len(stats_frames(10_000)) == 1000 and len(stats_frames(10**7)) == 10_000
