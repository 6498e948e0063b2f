"""Camera presets of the 3D view and the screen axes the page maps its inputs into.

Presets (``CAMERA_PRESETS``): the start view, top (looking down, world +x to the right), front
(from −y), side (from +x) and follow-bracket (the start view's direction, closer, its look-at
point moving with the bracket). ``CameraDirector`` applies a preset to every connected 3D view
and tracks the last view a person moved, so the page can send "screen right" as a world
direction: ``screen_right_xy`` is the unit world-xy vector (2,) that points right on screen.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Literal, get_args

import numpy as np
import numpy.typing as npt
import viser
import viser.transforms as vtf

CameraPreset = Literal["start", "top", "front", "side", "follow"]
"""Named views: the start view, top, front (from −y), side (from +x), follow-bracket."""
CAMERA_PRESETS: tuple[str, ...] = get_args(CameraPreset)
FOLLOW_RATE_HZ = 10.0
"""How often the follow-bracket view moves its look-at point with the bracket [Hz]."""
_UP = np.array([0.0, 0.0, 1.0])


class CameraPresetError(ValueError):
    """An unknown camera preset name."""


def preset_offset(preset: str, start_offset: npt.ArrayLike) -> np.ndarray:
    """Camera position minus look-at point (3,) [m] of ``preset``; ``start_offset`` is the
    start view's (``ViewConfig.camera_offset``)."""
    start = np.asarray(start_offset, dtype=float)
    offsets = {
        "start": start,
        "top": np.array([0.0, -1e-3, 0.75]),  # a hair off vertical: screen-up is world +y
        "front": np.array([0.0, -0.8, 0.25]),
        "side": np.array([0.8, 0.0, 0.25]),
        "follow": 0.45 * start,
    }
    if preset not in offsets:
        raise CameraPresetError(
            f"camera preset must be one of {list(CAMERA_PRESETS)}, got {preset!r}"
        )
    return offsets[preset]


def screen_right_of_offset(offset: npt.ArrayLike) -> np.ndarray:
    """Unit world-xy (2,) of screen-right for a camera at look-at + ``offset`` with up = +z."""
    forward = -np.asarray(offset, dtype=float)
    right: np.ndarray = np.cross(forward, _UP)[:2]
    return right / float(np.linalg.norm(right))


def screen_right_of_wxyz(wxyz: npt.ArrayLike) -> np.ndarray | None:
    """Unit world-xy (2,) of screen-right for a viser camera orientation (OpenCV axes: x right),
    None when the camera's x axis is (nearly) vertical."""
    right = vtf.SO3(np.asarray(wxyz, dtype=float)).as_matrix()[:2, 0]
    n = float(np.linalg.norm(right))
    return None if n < 1e-6 else right / n


class CameraDirector:
    """Applies presets to the 3D views of one viser server and remembers the screen axes.

    ``look_at`` is the static presets' target (3,) [m]; ``bracket_xyz()`` the follow view's.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        look_at: npt.ArrayLike,
        start_offset: npt.ArrayLike,
        bracket_xyz: Callable[[], np.ndarray | None],
    ) -> None:
        self._server = server
        self.look_at = np.asarray(look_at, dtype=float)
        """Target (3,) of the static presets [m] (the scene view's; replaced with the scene)."""
        self._start_offset = np.asarray(start_offset, dtype=float)
        self._bracket_xyz = bracket_xyz
        self._lock = threading.Lock()
        self.preset: str = "start"
        """The last preset applied (a person may have orbited since)."""
        self._right = screen_right_of_offset(self._start_offset)
        self._next_follow = 0.0
        server.on_client_connect(self._on_connect)

    def screen_right_xy(self) -> np.ndarray:
        """Unit world-xy (2,) of screen-right in the view that moved last."""
        with self._lock:
            return self._right.copy()

    def apply(self, preset: str) -> None:
        """Move every connected view to ``preset`` (``CameraPresetError`` for unknown ones)."""
        offset = preset_offset(preset, self._start_offset)
        with self._lock:
            self.preset = preset
            self._right = screen_right_of_offset(offset)
        target = self._target(preset)
        for client in self._server.get_clients().values():
            self._place(client, target, offset)

    def follow(self) -> None:
        """Move follow-bracket views with the bracket, ≤ ``FOLLOW_RATE_HZ`` (render thread)."""
        now = time.monotonic()
        if self.preset != "follow" or now < self._next_follow:
            return
        self._next_follow = now + 1.0 / FOLLOW_RATE_HZ
        offset = preset_offset("follow", self._start_offset)
        target = self._target("follow")
        for client in self._server.get_clients().values():
            self._place(client, target, offset)

    def _target(self, preset: str) -> np.ndarray:
        if preset == "follow":
            p = self._bracket_xyz()
            if p is not None and np.shape(p) == (3,) and np.all(np.isfinite(p)):
                return np.asarray(p, dtype=float)
        return self.look_at

    @staticmethod
    def _place(client: viser.ClientHandle, target: np.ndarray, offset: np.ndarray) -> None:
        with client.atomic():
            client.camera.up_direction = tuple(_UP)
            x, y, z = (float(v) for v in target + offset)
            client.camera.position = (x, y, z)
            tx, ty, tz = (float(v) for v in target)
            client.camera.look_at = (tx, ty, tz)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        client.camera.on_update(self._on_camera)
        if self.preset != "start":
            offset = preset_offset(self.preset, self._start_offset)
            self._place(client, self._target(self.preset), offset)

    def _on_camera(self, camera: viser.CameraHandle) -> None:
        right = screen_right_of_wxyz(camera.wxyz)
        if right is not None:
            with self._lock:
                self._right = right
