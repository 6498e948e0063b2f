"""The driver's live inputs (space-mouse twist with a dead-man timeout, kinesthetic drag target),
written by the web layers and applied by the sim thread each control chunk."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from server.settings import SessionConfig
from sim.teleop import DRAG_CHUNK_TICKS, drag_wrench

if TYPE_CHECKING:
    from sim.world import World


class OperatorInputs:
    """Latest twist and drag target; plain attribute swaps, so writers never wait for the lock."""

    def __init__(self) -> None:
        self._twist = np.zeros(6)
        self._twist_wall = -np.inf
        self._drag: np.ndarray | None = None
        self._drag_applied = False

    def clear(self) -> None:
        """Forget twist and drag (mode change, driver release, reset)."""
        self._twist = np.zeros(6)
        self._drag = None

    def set_twist(self, twist: np.ndarray) -> None:
        """(6,) validated twist [m/s, rad/s], held until the dead-man timeout."""
        self._twist_wall = time.monotonic()
        self._twist = twist

    def set_drag(self, pose: np.ndarray | None) -> None:
        """(7,) validated drag target, or None to let go."""
        self._drag = pose

    def apply_twist(self, world: World, cfg: SessionConfig) -> None:
        """Hand the world the twist, or zero once it is older than ``twist_timeout_s``."""
        if time.monotonic() - self._twist_wall > cfg.twist_timeout_s:
            self._twist = np.zeros(6)
        world.command_twist(self._twist)

    def apply_drag(self, world: World, cfg: SessionConfig) -> int | None:
        """Apply the drag spring (or clear it once); returns a tick cap while dragging."""
        target = self._drag
        if target is not None:
            world.apply_user_wrench(drag_wrench(world.observe().bracket, target, cfg))
            self._drag_applied = True
            return DRAG_CHUNK_TICKS
        if self._drag_applied:
            world.apply_user_wrench(np.zeros(6))
            self._drag_applied = False
        return None
