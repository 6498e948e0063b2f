"""The predicted-path ghost in the 3D view: a mean line, a translucent ±2σ tube and an end marker.

The session hands the view a path (mean bracket positions, shape (n, 3) [m], and the band
2σ at each point, shape (n,) [m]); :class:`GhostLayer` draws it under ``/ghost`` in one atomic
batch and hides it on None. The tube is a mesh of rings of radius max(band, ``min_radius_m``)
around the mean, translucent and double-sided so the bracket and pegs show through it.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import viser

GHOST_ROOT = "/ghost"
"""Scene-tree name of the ghost's nodes."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class GhostStyle:
    """How the ghost looks."""

    color: tuple[int, int, int] = (150, 90, 230)
    """Line, tube and marker colour (RGB)."""
    tube_opacity: float = 0.22
    """Opacity of the ±2σ tube [0, 1]."""
    line_thickness_m: float = 0.004
    """Thickness of the mean line [m]."""
    min_radius_m: float = 0.002
    """Smallest tube radius drawn, so a very confident band stays visible [m]."""
    ring_sides: int = 14
    """Vertices per tube ring."""


def tube_mesh(mean: np.ndarray, radius: np.ndarray, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """A tube through ``mean`` (n, 3) with ring radii ``radius`` (n,): (vertices (n·sides, 3),
    faces (2·(n−1)·sides, 3)); rings lie in planes normal to the path's tangent."""
    n = len(mean)
    tangent = np.gradient(mean, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    # A normal that never lines up with the tangent: world z, or x where the path runs along z.
    ref = np.where(np.abs(tangent[:, 2:3]) > 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    u = np.cross(tangent, ref)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    v = np.cross(tangent, u)
    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(a)[None, :, None] * u[:, None] + np.sin(a)[None, :, None] * v[:, None]
    verts = mean[:, None] + radius[:, None, None] * ring  # (n, sides, 3)
    i = np.arange(n - 1)[:, None] * sides
    j = np.arange(sides)[None, :]
    a0, a1 = i + j, i + (j + 1) % sides
    b0, b1 = a0 + sides, a1 + sides
    faces = np.concatenate([np.stack([a0, b0, a1], -1), np.stack([a1, b0, b1], -1)], axis=1)
    return verts.reshape(-1, 3).astype(np.float32), faces.reshape(-1, 3).astype(np.uint32)


class GhostLayer:
    """The ghost's viser nodes; ``show`` (re)draws, ``hide`` removes them."""

    def __init__(self, server: viser.ViserServer, *, style: GhostStyle | None = None) -> None:
        self._server = server
        self.style = style or GhostStyle()
        self._lock = threading.Lock()
        self._handles: list[viser.SceneNodeHandle] = []
        self.shown: tuple[np.ndarray, np.ndarray] | None = None
        """The (mean, band) drawn now, None when hidden."""

    @property
    def node_names(self) -> tuple[str, ...]:
        """Names of the ghost's nodes in the viser scene now (empty when hidden)."""
        return tuple(h.name for h in self._handles)

    def show(self, mean: np.ndarray, band: np.ndarray) -> None:
        """Draw the path ``mean`` (n ≥ 2, 3) [m] with the band 2σ ``band`` (n,) [m]."""
        mean = np.asarray(mean, dtype=float)
        band = np.asarray(band, dtype=float)
        if mean.ndim != 2 or mean.shape[1] != 3 or len(mean) < 2 or band.shape != (len(mean),):
            raise ValueError(
                f"ghost: expected mean (n >= 2, 3) and band (n,), got {mean.shape}, {band.shape}"
            )
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(band))):
            raise ValueError("ghost: the path holds NaN or inf")
        s = self.style
        verts, faces = tube_mesh(mean, np.maximum(band, s.min_radius_m), s.ring_sides)
        segments = np.stack([mean[:-1], mean[1:]], axis=1).astype(np.float32)
        scene = self._server.scene
        with self._lock, self._server.atomic():
            self._remove_locked()
            self._handles = [
                scene.add_line_segments(
                    f"{GHOST_ROOT}/mean", points=segments, colors=s.color,
                    thickness=s.line_thickness_m,
                ),
                scene.add_mesh_simple(
                    f"{GHOST_ROOT}/band", vertices=verts, faces=faces, color=s.color,
                    opacity=s.tube_opacity, side="double", cast_shadow=False,
                    receive_shadow=False,
                ),
                scene.add_icosphere(
                    f"{GHOST_ROOT}/end", radius=max(float(band[-1]), 3 * s.min_radius_m),
                    color=s.color, opacity=0.45, position=tuple(mean[-1]),
                    cast_shadow=False, receive_shadow=False,
                ),
            ]  # fmt: skip
            self.shown = (mean, band)

    def hide(self) -> None:
        with self._lock:
            self._remove_locked()

    def _remove_locked(self) -> None:
        for h in self._handles:
            h.remove()
        self._handles = []
        self.shown = None
