"""Demo storage for the session: write a recorded `Demo` atomically and catalogue it; read states
back for replay. File names come from the catalogue, never from clients."""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from server.errors import ConflictError
from server.storage import StorageFullError, is_disk_full, need_space
from sim.dataset import (
    Demo,
    DemoFile,
    DemoFileError,
    encode_demos,
    load_demos,
    state_qpos,
    write_file_atomic,
)

if TYPE_CHECKING:
    import mujoco

    from server.catalog import Catalog, DemoRecord
    from sim.scene import SceneConfig


log = logging.getLogger(__name__)


class DemoStateError(ConflictError, ValueError):
    """A demo's states do not fit the current model (e.g. recorded in another scene)."""


def scene_attrs(scene: SceneConfig) -> dict[str, object]:
    """Attrs every recorded demo carries about its scene."""
    return {
        "scene": scene.scene,
        "tolerance_mm": scene.resolved_tolerance_mm(),
        "start_margin_m": float(scene.start_margin_m),
        "seed": int(scene.seed),
    }


def demo_fields(demo: Demo) -> dict[str, object]:
    """Catalogue columns of a demo, from its own arrays and attrs (also used to rebuild rows)."""
    time_col = np.asarray(demo.obs["time"]).ravel()
    operator = demo.attrs.get("operator") or None
    tolerance = demo.attrs.get("tolerance_mm")
    return {
        "operator": None if operator is None else str(operator),
        "scene": str(demo.attrs.get("scene", "bimanual")),
        "tolerance_mm": None if tolerance is None else float(tolerance),  # type: ignore[arg-type]
        "mode": str(demo.attrs.get("mode", "idle")),
        "n_samples": demo.n_samples,
        "duration_s": float(time_col[-1] - time_col[0]) if time_col.size else 0.0,
        "success": bool(demo.attrs.get("success", False)),
    }


def store_demo(catalog: Catalog, demo: Demo, *, success: bool | None = None) -> DemoRecord:
    """Catalogue ``demo`` and write it to ``DATA/demos/demo_<id>.hdf5`` (row removed on failure).

    The file is built in memory first and the free space checked before the row is added, so a
    full disk raises ``StorageFullError`` with nothing written; the file is written atomically.
    Never replaces a file already on disk (a file no row knew of is not ours to overwrite).
    """
    if success is not None:
        demo.attrs["success"] = bool(success)
    image = encode_demos([demo])
    need_space(catalog.data_dir / "demos", len(image), f"the demo file ({demo.n_samples} samples)")
    record = catalog.add_demo(**demo_fields(demo))  # type: ignore[arg-type]
    path = catalog.path_of(record.file)
    try:
        if os.path.lexists(path):
            raise FileExistsError(
                f"{path} already exists; refusing to overwrite a demo file (restart the server"
                " to catalogue it)"
            )
        write_file_atomic(path, image)
    except BaseException as exc:
        try:
            catalog.forget_demo(record.id)
        except Exception as forget:  # the row points at no file; start-up drops it
            log.warning("could not remove catalogue row %d: %s", record.id, forget)
        if is_disk_full(exc):
            raise StorageFullError(f"disk full: could not write {path} ({exc})") from exc
        raise
    return record


_mark_lock = threading.Lock()


def mark_demo_success(catalog: Catalog, demo_id: int, success: bool) -> DemoRecord:
    """Set a demo's ok mark in its file (attrs, last reward, ``mask/successful``), then in the
    catalogue, so a catalogue rebuilt from the files keeps it. The file is rebuilt in memory and
    replaced atomically (``write_file_atomic``: a full disk leaves it untouched and raises). A
    file that cannot be read keeps its old mark (the row is still updated; a warning names it)."""
    with _mark_lock:
        path = catalog.path_of(catalog.get_demo(demo_id).file)
        try:
            file = load_demos(path)
        except DemoFileError as exc:
            log.warning("demo %d: ok mark not written to its file (%s)", demo_id, exc)
            return catalog.set_demo_success(demo_id, success)
        for demo in file.demos:
            demo.attrs["success"] = bool(success)
        index = {name: i for i, name in enumerate(file.names)}
        masks = {
            key: [index[n] for n in names]
            for key, names in file.masks.items()
            if key != "successful"
        }
        content = encode_demos(file.demos, env_kwargs=_env(file), masks=masks)
        write_file_atomic(path, content)
        return catalog.set_demo_success(demo_id, success)


def _env(demo_file: DemoFile) -> dict[str, object]:
    kwargs = demo_file.env_args.get("env_kwargs")
    return dict(kwargs) if isinstance(kwargs, dict) else {}


def load_demo(catalog: Catalog, demo_id: int) -> Demo:
    """The (single) demo stored under catalogue id ``demo_id``."""
    record = catalog.get_demo(demo_id)
    demo = load_demos(catalog.path_of(record.file))[0]
    demo.attrs["success"] = record.success  # the catalogue is authoritative for the success mark
    return demo


def demo_states(path: Path, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) [s], qpos (N, nq)) of the demo in ``path``; checked against ``model.nq``."""
    demo = load_demos(path)[0]
    qpos = state_qpos(demo)
    if qpos.shape[1] != model.nq:
        raise DemoStateError(
            f"demo has nq={qpos.shape[1]} but the current scene has nq={model.nq};"
            f" switch to scene {demo.attrs.get('scene')!r} to replay it"
        )
    return np.asarray(demo.obs["time"], dtype=float).ravel(), np.asarray(qpos, dtype=float)
