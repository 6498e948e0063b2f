"""An overhead camera stream of a recorded demo, rendered offscreen from its MuJoCo states.

The demo's ``states`` (``mjSTATE_FULLPHYSICS``) are set one by one on the scene the demo was
recorded in (``attrs`` scene, tolerance, start margin) and rendered from a fixed camera above the
table, looking down at the fixture. Needs an offscreen OpenGL context: ``MUJOCO_GL=egl``
(headless GPU or Mesa's EGL) or ``osmesa``, chosen when MuJoCo is first imported; so
`render_demos` renders in fresh spawned processes with ``MUJOCO_GL`` set (default ``egl``).
`render_overhead` raises `CameraError` without a context.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from multiprocessing import get_context

import numpy as np

from sim.dataset import Demo
from sim.errors import SimError


class CameraError(SimError, RuntimeError):
    """No offscreen OpenGL context, or a demo whose states do not fit its scene."""


@dataclass(frozen=True, kw_only=True)
class OverheadCamera:
    """Where the overhead camera looks from, and the frame size."""

    height: int = 96
    """Frame height [px]."""
    width: int = 128
    """Frame width [px]."""
    lookat: tuple[float, float, float] = (0.1, 0.0, 0.05)
    """Point looked at, world frame [m] (the fixture, table centre)."""
    distance: float = 1.6
    """Camera distance from ``lookat`` [m]."""
    elevation_deg: float = -75.0
    """Elevation [deg] (−90: straight down)."""
    azimuth_deg: float = 90.0
    """Azimuth [deg] about world z."""
    shadows: bool = False
    """Cast the scene lights' shadows. Off: without a GPU (Mesa's software EGL) each frame
    renders the scene's 4096² shadow map, 205 ms per 128 × 96 frame against 8.5 ms without
    (measured 2026-12-18, single-arm scene, 2-core VM)."""


def render_overhead(demo: Demo, camera: OverheadCamera = OverheadCamera()) -> np.ndarray:
    """Frames of ``demo`` from ``camera``, shape (N, height, width, 3) uint8."""
    import mujoco

    from sim.scene import SceneConfig, build_scene

    a = demo.attrs
    config = SceneConfig(
        scene=str(a.get("scene", "bimanual")),  # type: ignore[arg-type]
        tolerance_mm=float(np.asarray(a["tolerance_mm"])) if "tolerance_mm" in a else None,
        start_margin_m=float(np.asarray(a.get("start_margin_m", 0.01))),
    )
    model = build_scene(config).model
    if not camera.shadows:
        model.light_castshadow[:] = False
    data = mujoco.MjData(model)
    spec = int(np.asarray(a.get("state_spec", int(mujoco.mjtState.mjSTATE_FULLPHYSICS))))
    size = mujoco.mj_stateSize(model, spec)
    if demo.states.shape[1] != size:
        raise CameraError(
            f"demo states: expected {size} columns for its scene, got {demo.states.shape[1]}"
        )
    try:
        renderer = mujoco.Renderer(model, camera.height, camera.width)
    except Exception as exc:  # mujoco raises plain errors for a missing GL context
        raise CameraError(
            f"no offscreen OpenGL (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}): {exc}"
        ) from exc
    cam = mujoco.MjvCamera()
    cam.lookat[:] = camera.lookat
    cam.distance, cam.elevation, cam.azimuth = (
        camera.distance,
        camera.elevation_deg,
        camera.azimuth_deg,
    )
    frames = np.empty((demo.n_samples, camera.height, camera.width, 3), np.uint8)
    try:
        for i, state in enumerate(demo.states):
            mujoco.mj_setState(model, data, np.asarray(state, np.float64), spec)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam)
            frames[i] = renderer.render()
    finally:
        renderer.close()
    return frames


def render_demos(
    demos: Sequence[Demo], camera: OverheadCamera = OverheadCamera(), *, workers: int = 1
) -> list[np.ndarray]:
    """`render_overhead` of every demo, in ``workers`` fresh processes (``MUJOCO_GL`` set)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    with get_context("spawn").Pool(max(1, min(workers, len(demos)))) as pool:
        return pool.map(partial(render_overhead, camera=camera), demos)
