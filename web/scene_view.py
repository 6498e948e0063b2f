"""The 3D scene: MuJoCo geometry in viser, posed from body transforms, plus wrench arrows.

Geometry comes from ``mjviser`` (one batched mesh handle per unique body geometry, static
bodies sent once). Each update is sent inside ``server.atomic()`` so a whole frame reaches the
browser as one batch, never one websocket message per geom.
"""

from __future__ import annotations

import copy
import dataclasses
import threading

import mujoco
import numpy as np
import viser
import viser.transforms as vtf
from mjviser import ViserMujocoScene

_ARM_COLORS: tuple[tuple[int, int, int], ...] = ((230, 80, 60), (60, 120, 230), (60, 180, 90))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ViewConfig:
    """How the 3D view looks and how often it is refreshed."""

    max_rate_hz: float = 60.0
    """Upper bound on pose updates sent to the browser per second (frames arrive faster)."""

    force_scale_m_per_n: float = 0.01
    """Length of a wrench arrow per newton of force [m/N]."""

    max_arrow_m: float = 0.4
    """Arrows are clipped to this length so a contact spike cannot fill the view [m]."""

    geom_groups: tuple[int, ...] = (0, 1, 2, 3)
    """MuJoCo geom groups that are drawn (collision meshes often live in group 3)."""

    camera_look_at: tuple[float, float, float] | None = None
    """Initial look-at point; None: between the bodies named ``bracket`` and ``fixture``
    (whichever exist, else the model centre), 10 cm up."""

    camera_offset: tuple[float, float, float] = (0.3, -1.45, 0.8)
    """Initial camera position relative to the look-at point [m]."""


class SceneView:
    """Owns the viser scene handles for one MjModel and poses them from body transforms."""

    def __init__(
        self, server: viser.ViserServer, model: mujoco.MjModel, *, config: ViewConfig
    ) -> None:
        self._server = server
        self._config = config
        # mjviser tunes model.vis for its overlays: give it a private copy so the session's
        # model stays read-only for us.
        self._model = copy.copy(model)
        self._data = mujoco.MjData(self._model)
        self._lock = threading.Lock()
        self._scene = ViserMujocoScene(server, self._model, num_envs=1)
        self._scene.camera_tracking_enabled = False
        self._scene.geom_groups_visible = [g in config.geom_groups for g in range(6)]
        self._scene.site_groups_visible = [False] * 6
        # The convex-hull setter re-synchronises every handle's visibility with the lists above.
        self._scene.show_convex_hull = False
        self._arrows: viser.ArrowsHandle | None = None
        # mjviser poses mocap bodies from mocap arrays: map them back from body transforms.
        self._mocap_bodies = np.flatnonzero(self._model.body_mocapid >= 0)
        self._mocap_ids = self._model.body_mocapid[self._mocap_bodies]
        self._set_initial_camera()

    @property
    def server(self) -> viser.ViserServer:
        return self._server

    @property
    def model(self) -> mujoco.MjModel:
        """The renderer's private copy of the model."""
        return self._model

    def _set_initial_camera(self) -> None:
        if self._config.camera_look_at is not None:
            look_at = np.asarray(self._config.camera_look_at, dtype=float)
        else:
            mujoco.mj_kinematics(self._model, self._data)
            ids = [
                mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, name)
                for name in ("bracket", "fixture")
            ]
            found = [self._data.xpos[i] for i in ids if i >= 0]
            center = np.mean(found, axis=0) if found else np.asarray(self._model.stat.center)
            look_at = center + np.array([0.0, 0.0, 0.1])
        self.look_at = look_at
        """The start view's look-at point (3,) [m]."""
        position = look_at + np.asarray(self._config.camera_offset, dtype=float)
        self._server.initial_camera.position = _xyz(position)
        self._server.initial_camera.look_at = _xyz(look_at)
        self._server.initial_camera.up = (0.0, 0.0, 1.0)

    def show_bodies(self, xpos: np.ndarray, xquat: np.ndarray) -> None:
        """Pose every moving body; ``xpos`` (nbody, 3), ``xquat`` (nbody, 4) wxyz."""
        xpos = np.asarray(xpos, dtype=float)
        xquat = np.asarray(xquat, dtype=float)
        nbody = self._model.nbody
        if xpos.shape != (nbody, 3) or xquat.shape != (nbody, 4):
            raise ValueError(
                f"expected xpos ({nbody}, 3) and xquat ({nbody}, 4), "
                f"got {xpos.shape} and {xquat.shape}"
            )
        xmat = vtf.SO3(xquat).as_matrix()
        mocap_pos = np.zeros((1, self._model.nmocap, 3))
        mocap_quat = np.zeros((1, self._model.nmocap, 4))
        mocap_pos[0, self._mocap_ids] = xpos[self._mocap_bodies]
        mocap_quat[0, self._mocap_ids] = xquat[self._mocap_bodies]
        with self._lock:
            self._scene.update_from_arrays(xpos[None], xmat[None], mocap_pos, mocap_quat)

    def show_qpos(self, qpos: np.ndarray) -> None:
        """Pose the scene from a joint configuration (used for demo replay)."""
        with self._lock:
            self._data.qpos[:] = qpos
            mujoco.mj_kinematics(self._model, self._data)
            xpos = self._data.xpos.copy()
            xquat = self._data.xquat.copy()
        self.show_bodies(xpos, xquat)

    def show_wrenches(self, tcp: np.ndarray | None, wrench: np.ndarray | None) -> None:
        """Draw one arrow per arm from its TCP along the measured force; None hides them."""
        if tcp is None or wrench is None or len(tcp) == 0:
            if self._arrows is not None:
                self._arrows.visible = False
            return
        tcp = np.asarray(tcp, dtype=float)
        force = np.asarray(wrench, dtype=float)[:, :3]
        force = np.where(np.isfinite(force), force, 0.0)
        vec = force * self._config.force_scale_m_per_n
        length = np.linalg.norm(vec, axis=1, keepdims=True)
        # Shrink only arrows longer than the cap; the floor keeps 0 N from dividing by zero.
        vec = vec * np.minimum(1.0, self._config.max_arrow_m / np.maximum(length, 1e-12))
        # A zero-length arrow still shows its head: keep a tiny stub so the colour is visible.
        vec = np.where(length < 1e-4, np.array([0.0, 0.0, 1e-4]), vec)
        points = np.stack([tcp[:, :3], tcp[:, :3] + vec], axis=1).astype(np.float32)
        with self._lock:
            if self._arrows is None or len(self._arrows.points) != len(points):
                colors = np.array(
                    [_ARM_COLORS[i % len(_ARM_COLORS)] for i in range(len(points))],
                    dtype=np.uint8,
                )
                self._arrows = self._server.scene.add_arrows(
                    "/wrenches",
                    points=points,
                    colors=colors,
                    shaft_radius=0.006,
                    head_radius=0.014,
                    head_length=0.03,
                )
            else:
                self._arrows.points = points
                self._arrows.visible = True

    def body_positions(self) -> dict[int, np.ndarray]:
        """Body id → position last sent to viser (read back from the batched handles)."""
        out: dict[int, np.ndarray] = {}
        with self._lock:
            for group in self._scene._mesh_groups:
                positions = np.asarray(group.handle.batched_positions).reshape(-1, 3)
                for body_id, pos in zip(group.body_ids, positions, strict=False):
                    out[int(body_id)] = pos.copy()
        return out


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    """A 3-vector as the plain float triple viser's camera takes."""
    return float(v[0]), float(v[1]), float(v[2])
