"""What the 3D view reads from the session that hosts it, declared here so ``web`` imports
nothing of ``server`` (``server.session.Session`` and ``server.frames.Frame`` satisfy these
protocols structurally; ``tests/test_imports.py`` keeps the arrow one way).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np

__all__ = ["SessionLike", "ViewFrame"]


class ViewFrame(Protocol):
    """The fields of one published telemetry frame the view draws."""

    @property
    def mode(self) -> str:
        """Input mode of the world (``"kinesthetic"`` shows the drag gizmo)."""
        ...

    @property
    def driver(self) -> str | None:
        """Client id holding the driver seat; None when nobody drives."""
        ...

    @property
    def wrench(self) -> np.ndarray:
        """Wrist wrenches, shape (n_arms, 6), world frame [N, N m]."""
        ...

    @property
    def tcp(self) -> np.ndarray:
        """Measured TCP poses, shape (n_arms, 7) [m, unit quaternion wxyz]."""
        ...

    @property
    def bracket(self) -> np.ndarray:
        """Bracket pose, shape (7,)."""
        ...

    @property
    def xpos(self) -> np.ndarray:
        """Body positions, shape (nbody, 3) [m]."""
        ...

    @property
    def xquat(self) -> np.ndarray:
        """Body orientations, shape (nbody, 4), unit quaternions wxyz."""
        ...


class SessionLike(Protocol):
    """The part of the hosting session the 3D view uses."""

    @property
    def model(self) -> mujoco.MjModel:
        """The scene's model; replaced (a new object) when the scene changes."""
        ...

    def latest(self) -> ViewFrame: ...
    def subscribe(self, cb: Callable[[ViewFrame], None]) -> Callable[[], None]: ...
    def set_drag_target(self, client_id: str, pose: Sequence[float] | None) -> None: ...
    def load_demo_states(self, demo_id: int) -> tuple[np.ndarray, np.ndarray]: ...
    def load_run_states(self, run_id: int) -> tuple[np.ndarray, np.ndarray]: ...
