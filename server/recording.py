"""Demo storage for the session: write a recorded `Demo` atomically and catalogue it; read states
back for replay. File names come from the catalogue, never from clients."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim.dataset import Demo, load_demos, save_demos, state_qpos

if TYPE_CHECKING:
    import mujoco

    from server.catalog import Catalog, DemoRecord
    from sim.scene import SceneConfig


class DemoStateError(ValueError):
    """A demo's states do not fit the current model (e.g. recorded in another scene)."""


def scene_attrs(scene: SceneConfig) -> dict[str, object]:
    """Attrs every recorded demo carries about its scene."""
    return {
        "scene": scene.scene,
        "tolerance_mm": scene.resolved_tolerance_mm(),
        "start_margin_m": float(scene.start_margin_m),
        "seed": int(scene.seed),
    }


def store_demo(catalog: Catalog, demo: Demo, *, success: bool | None = None) -> DemoRecord:
    """Catalogue ``demo`` and write it to ``DATA/demos/demo_<id>.hdf5`` (row removed on failure)."""
    if success is not None:
        demo.attrs["success"] = bool(success)
    time_col = np.asarray(demo.obs["time"]).ravel()
    operator = demo.attrs.get("operator") or None
    tolerance = demo.attrs.get("tolerance_mm")
    record = catalog.add_demo(
        operator=None if operator is None else str(operator),
        scene=str(demo.attrs.get("scene", "bimanual")),
        tolerance_mm=None if tolerance is None else float(tolerance),  # type: ignore[arg-type]
        mode=str(demo.attrs.get("mode", "idle")),
        n_samples=demo.n_samples,
        duration_s=float(time_col[-1] - time_col[0]) if time_col.size else 0.0,
        success=bool(demo.attrs.get("success", False)),
    )
    try:
        save_demos(catalog.path_of(record.file), [demo])
    except BaseException:
        catalog.delete_demo(record.id)
        raise
    return record


_mark_lock = threading.Lock()


def mark_demo_success(catalog: Catalog, demo_id: int, success: bool) -> DemoRecord:
    """Set a demo's ok mark in its file (attrs, last reward, ``mask/successful``), then in the
    catalogue. The file is rewritten whole and atomically (``save_demos``); if that fails the
    catalogue keeps the old mark."""
    with _mark_lock:
        path = catalog.path_of(catalog.get_demo(demo_id).file)
        file = load_demos(path)
        for demo in file.demos:
            demo.attrs["success"] = bool(success)
        index = {name: i for i, name in enumerate(file.names)}
        masks = {
            key: [index[n] for n in names]
            for key, names in file.masks.items()
            if key != "successful"
        }
        save_demos(path, file.demos, env_kwargs=file.env_args["env_kwargs"], masks=masks)
        return catalog.set_demo_success(demo_id, success)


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
