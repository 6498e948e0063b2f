"""Demos as a LeRobot dataset (``bimanual demos export --format lerobot``), on-disk format v3.0
as LeRobot 0.4.x writes and ``LeRobotDataset(repo_id, root=DIR)`` reads it::

    meta/info.json                         codebase_version, fps, features, totals, paths
    meta/stats.json                        per feature: min, max, mean, std, count, q01…q99
    meta/tasks.parquet                     task string (index) → task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, tasks, frame range,
                                           data file, per-episode stats
    data/chunk-000/file-000.parquet        one row per frame

Frame features: ``observation.state`` (joint positions, joint velocities, F/T, TCP pose of every
arm, arms in ``attrs["arms"]`` order), ``observation.environment_state`` (bracket pose),
``action`` (the demo's normalised reference deltas, as in the HDF5; ``action_scale`` and
``action_offset`` per episode in ``meta/info.json`` → ``bimanual.action_maps``), optionally
``observation.images.overhead`` (PNG frames, ``sim.overhead_camera``), and LeRobot's own
``timestamp`` [s], ``frame_index``, ``episode_index``, ``index``, ``task_index``.

Written with pyarrow and pandas (the ``[export]`` extra), not through LeRobot itself (which
pulls torch): into a sibling temporary folder first, renamed onto ``out`` when complete.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.dataset import PER_ARM_DIMS, Demo
from sim.errors import SimError

CODEBASE_VERSION = "v3.0"
"""LeRobot's on-disk format version this module writes (LeRobot 0.4.x)."""
QUANTILES: tuple[float, ...] = (0.01, 0.10, 0.50, 0.90, 0.99)
"""Quantiles in the stats, as LeRobot computes them (keys q01, q10, q50, q90, q99)."""
STATE_KEYS: tuple[str, ...] = ("joint_pos", "joint_vel", "ft", "tcp_pose")
"""Per-arm observation keys concatenated into ``observation.state``."""
CAMERA_KEY = "observation.images.overhead"
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"


class ExportError(SimError, ValueError):
    """Demos that cannot become a LeRobot dataset (none, mixed rates, an existing target)."""


@dataclass(frozen=True, kw_only=True)
class LeRobotExport:
    """What ``export_lerobot`` wrote."""

    root: Path
    """Dataset folder (``LeRobotDataset(repo_id, root=root)``)."""
    episodes: int
    """Episodes written."""
    frames: int
    """Frames written, all episodes."""
    fps: int
    """Frame rate [Hz]."""


def _pyarrow() -> tuple[Any, Any, Any]:
    try:
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError(
            "LeRobot export needs pyarrow and pandas: pip install -e '.[export]'"
        ) from None
    return pa, pq, pd


def state_names(arms: Sequence[str]) -> list[str]:
    """Column names of ``observation.state``, e.g. ``ur5.joint_pos.0``."""
    return [
        f"{arm}.{key}.{j}" for key in STATE_KEYS for arm in arms for j in range(PER_ARM_DIMS[key])
    ]


def frame_rate(demos: Sequence[Demo]) -> int:
    """The demos' common recording rate [Hz], from ``attrs["rate_hz"]`` or else their ``time``
    column (LeRobot needs one integral fps)."""

    def rate(d: Demo) -> float:
        if "rate_hz" in d.attrs:
            return float(d.attrs["rate_hz"])  # type: ignore[arg-type]
        dt = np.diff(np.asarray(d.obs["time"], np.float64)[:, 0])
        return 1.0 / float(np.median(dt)) if dt.size and np.median(dt) > 0 else 0.0

    rates = [rate(d) for d in demos]
    fps = round(rates[0])
    if fps <= 0 or any(abs(r - fps) > 1e-3 * fps for r in rates):
        raise ExportError(f"expected demos of one integral recording rate > 0 Hz, got {rates}")
    return fps


def task_of(demo: Demo) -> str:
    """The natural-language task of a demo (one LeRobot task per scene and clearance)."""
    scene = str(demo.attrs.get("scene", "bimanual"))
    tol = float(np.asarray(demo.attrs.get("tolerance_mm", 0.0)))
    carry = "with both arms" if scene == "bimanual" else "with one arm"
    return f"insert the bracket onto the pegs {carry} ({tol:g} mm clearance)"


def frame_arrays(demo: Demo) -> dict[str, np.ndarray]:
    """Per-frame feature arrays of one demo, each shape (N, D)."""
    obs = demo.obs
    return {
        "observation.state": np.concatenate([obs[k] for k in STATE_KEYS], axis=1).astype(
            np.float32
        ),
        "observation.environment_state": np.asarray(obs["bracket_pose"], np.float32),
        "action": np.asarray(demo.actions, np.float32),
    }


def stats_frames(n: int) -> np.ndarray:
    """Indices of the frames an episode's image statistics are taken over, shape (K,).

    LeRobot's rule (``lerobot.datasets.compute_stats``, 0.4): K = n**0.75 evenly spaced frames,
    at least min(n, 100), at most 10,000 (a 4 s demo at 100 Hz: 100 of 401; 40 s: 1,000).
    """
    k = max(min(n, 100), min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, k)).astype(int)


def feature_stats(x: np.ndarray, count: int | None = None) -> dict[str, np.ndarray]:
    """LeRobot's statistics of one feature over frames, ``x`` shape (N, D) → each (D,);
    ``count``: the number of samples to report (None: N)."""
    x = np.asarray(x, dtype=np.float64)
    stats = {
        "min": x.min(0),
        "max": x.max(0),
        "mean": x.mean(0),
        "std": x.std(0),
        "count": np.array([x.shape[0] if count is None else count]),
    }
    for q, v in zip(QUANTILES, np.quantile(x, QUANTILES, axis=0), strict=True):
        stats[f"q{round(q * 100):02d}"] = v
    return stats


Feature = dict[str, Any]
"""One entry of ``info.json``'s ``features``: dtype, shape, names."""


def _features(
    arms: Sequence[str], dims: dict[str, int], image_hw: tuple[int, ...] | None
) -> dict[str, Feature]:
    def vector(d: int, names: list[str] | None = None) -> Feature:
        return {"dtype": "float32", "shape": [d], "names": names}

    features = {
        "observation.state": vector(dims["observation.state"], state_names(arms)),
        "observation.environment_state": vector(
            7,
            [
                "bracket.x",
                "bracket.y",
                "bracket.z",
                "bracket.qw",
                "bracket.qx",
                "bracket.qy",
                "bracket.qz",
            ],
        ),
        "action": vector(dims["action"]),
    }
    if image_hw is not None:
        features[CAMERA_KEY] = {
            "dtype": "image",
            "shape": [*image_hw, 3],
            "names": ["height", "width", "channels"],
        }
    indices = ("frame_index", "episode_index", "index", "task_index")
    for key, dtype in (("timestamp", "float32"), *((k, "int64") for k in indices)):
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _png(frame: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG", compress_level=1)  # PIL's 6: 2× the time
    return buf.getvalue()


def export_lerobot(
    demos: Sequence[Demo],
    out: str | Path,
    *,
    images: Sequence[np.ndarray] | None = None,
) -> LeRobotExport:
    """Write ``demos`` (one episode each, in order) as a LeRobot v3.0 dataset at ``out``.

    ``images``: per demo, overhead frames shape (N, H, W, 3) uint8 (``sim.overhead_camera``).
    Raises `ExportError` when ``out`` exists, there are no demos, or they mix rates or arms.
    """
    pa, pq, pd = _pyarrow()
    out = Path(out)
    if out.exists():
        raise ExportError(f"{out}: expected a new folder, it exists (nothing was written)")
    if not demos:
        raise ExportError("expected at least one demo to export, got none")
    arms_set = {tuple(str(a) for a in np.asarray(d.attrs.get("arms", ()))) for d in demos}
    if len(arms_set) != 1 or not next(iter(arms_set)):
        raise ExportError(f"expected demos of one arm set (attrs['arms']), got {arms_set}")
    arms = next(iter(arms_set))
    if images is not None and len(images) != len(demos):
        raise ExportError(f"expected one image stack per demo, got {len(images)} for {len(demos)}")
    fps = frame_rate(demos)
    tasks: dict[str, int] = {}
    columns: dict[str, list[Any]] = {}
    episode_rows: list[dict[str, Any]] = []
    per_feature: dict[str, list[np.ndarray]] = {}
    image_pixels: list[np.ndarray] = []  # per episode: its sampled frames' pixels, (K·H·W, 3)
    image_frames = 0  # frames sampled over all episodes (the images' stats count)
    start = 0
    for e, demo in enumerate(demos):
        n = demo.n_samples
        task = task_of(demo)
        task_index = tasks.setdefault(task, len(tasks))
        frames = frame_arrays(demo)
        frame_index = np.arange(n)
        scalars: dict[str, np.ndarray] = {
            "timestamp": (frame_index / fps).astype(np.float32),
            "frame_index": frame_index,
            "episode_index": np.full(n, e),
            "index": start + frame_index,
            "task_index": np.full(n, task_index),
        }
        row: dict[str, Any] = {
            "episode_index": e,
            "tasks": [task],
            "length": n,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + n,
        }
        numeric: dict[str, np.ndarray] = {**frames}
        numeric |= {k: np.asarray(v).reshape(n, 1) for k, v in scalars.items()}
        if images is not None:
            stack = np.asarray(images[e])
            if stack.shape[0] != n or stack.dtype != np.uint8 or stack.ndim != 4:
                raise ExportError(
                    f"demo {e}: expected frames shape ({n}, H, W, 3) uint8, "
                    f"got {stack.shape} {stack.dtype}"
                )
            columns.setdefault(CAMERA_KEY, []).extend(
                {"bytes": _png(f), "path": None} for f in stack
            )
            # LeRobot's image stats: per channel in [0, 1], shape (3, 1, 1), over sampled frames
            picks = stats_frames(n)
            numeric[CAMERA_KEY] = stack[picks].reshape(-1, 3) / 255.0
            image_pixels.append(numeric[CAMERA_KEY])
            image_frames += len(picks)
        for key, x in numeric.items():
            st = feature_stats(x, len(picks) if key == CAMERA_KEY else None)
            if key == CAMERA_KEY:
                st = {k: (v.reshape(3, 1, 1) if k != "count" else v) for k, v in st.items()}
            for stat, v in st.items():
                row[f"stats/{key}/{stat}"] = np.asarray(v).tolist()
            if key != CAMERA_KEY:
                per_feature.setdefault(key, []).append(x)
        for key, x in frames.items():
            columns.setdefault(key, []).append(x)
        for key, v in scalars.items():
            columns.setdefault(key, []).append(v)
        row["meta/episodes/chunk_index"] = 0
        row["meta/episodes/file_index"] = 0
        episode_rows.append(row)
        start += n
    image_hw = None if images is None else tuple(np.asarray(images[0]).shape[1:3])
    dims = {k: int(v[0].shape[1]) for k, v in columns.items() if k in frames}
    features = _features(arms, dims, image_hw)

    tmp = Path(
        tempfile.mkdtemp(
            prefix=f".{out.name}.", dir=out.parent if out.parent.exists() else _mkdir(out.parent)
        )
    )
    try:
        arrays = {}
        for key, ft in features.items():
            if key == CAMERA_KEY:
                image_type = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
                arrays[key] = pa.array(columns[key], type=image_type)
            elif ft["shape"] == [1]:
                arrays[key] = pa.array(np.concatenate(columns[key]).astype(ft["dtype"]))
            else:
                flat = np.concatenate(columns[key]).astype(np.float32)
                arrays[key] = pa.FixedSizeListArray.from_arrays(flat.reshape(-1), flat.shape[1])
        (tmp / DATA_FILE).parent.mkdir(parents=True)
        pq.write_table(pa.table(arrays), tmp / DATA_FILE, compression="snappy")
        (tmp / EPISODES_FILE).parent.mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(episode_rows), tmp / EPISODES_FILE)
        pd.DataFrame({"task_index": list(tasks.values())}, index=list(tasks)).to_parquet(
            tmp / "meta/tasks.parquet"
        )
        stats = {
            k: {s: np.asarray(v).tolist() for s, v in feature_stats(np.concatenate(x)).items()}
            for k, x in per_feature.items()
        }
        if images is not None:
            stats[CAMERA_KEY] = {
                k: np.asarray(v).reshape(-1, 1, 1).tolist()
                if k != "count"
                else np.asarray(v).tolist()
                for k, v in feature_stats(np.concatenate(image_pixels), image_frames).items()
            }
        _write_json(tmp / "meta/stats.json", stats)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": "+".join(arms),
            "total_episodes": len(demos),
            "total_frames": start,
            "total_tasks": len(tasks),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": fps,
            "splits": {"train": f"0:{len(demos)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": None,
            "features": features,
            "bimanual": {
                "action_maps": [
                    {
                        "action_scale": np.asarray(d.attrs["action_scale"]).tolist(),
                        "action_offset": np.asarray(d.attrs["action_offset"]).tolist(),
                    }
                    for d in demos
                ],
                "operators": [str(d.attrs.get("operator", "")) for d in demos],
            },
        }
        _write_json(tmp / "meta/info.json", info)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return LeRobotExport(root=out, episodes=len(demos), frames=start, fps=fps)


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def _write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
