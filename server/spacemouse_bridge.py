"""The hardware SpaceMouse as a driver: claims the seat while moved, forwards its twist.

Runs as a frame subscriber of the session, i.e. on the sim thread once per publish; it only
does what ``Session`` allows any client (claim, set_mode, command_twist, release), none of which
waits for the world lock.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from server.frames import Frame, InvalidCommandError, NotDriverError
from server.spacemouse import (
    SPACEMOUSE_CLIENT,
    OpenDevice,
    SpaceMouseConfig,
    SpaceMouseReader,
    open_first_device,
    scale_twist,
)

if TYPE_CHECKING:
    from server.session import Session
    from server.settings import ServerSettings

log = logging.getLogger(__name__)


class SpaceMouseBridge:
    """Each publish: while the device is deflected and the seat is free (or ours), drive with it;
    zero twist when idle and give the seat back after ``release_after_s`` of idleness."""

    def __init__(self, session: Session, reader: SpaceMouseReader, *, speed: float = 1.0) -> None:
        self.session = session
        self.reader = reader
        self.speed = speed
        self._last_motion = -np.inf
        self._mode_sent = False
        self._unsubscribe = session.subscribe(self._on_frame)

    def close(self) -> None:
        """Stop listening and give the seat back."""
        self._unsubscribe()
        self.session.release_driver(SPACEMOUSE_CLIENT)

    def _on_frame(self, frame: Frame) -> None:
        try:
            self.step(frame, time.monotonic())
        except (InvalidCommandError, NotDriverError) as exc:  # e.g. a run started meanwhile
            log.debug("SpaceMouse command refused: %s", exc)

    def step(self, frame: Frame, now: float) -> None:
        """One publish worth of driving (public for tests with a chosen ``now``)."""
        s, cfg = self.session, self.reader.config
        state = self.reader.latest() if self.reader.available else None
        moving = state is not None and bool(np.any(state.twist))
        holder = s.driver
        if moving and state is not None:
            self._last_motion = now
            if holder is None and s.run_id is None and s.claim_driver(SPACEMOUSE_CLIENT):
                holder = SPACEMOUSE_CLIENT
                self._mode_sent = False
            if holder != SPACEMOUSE_CLIENT:
                return  # somebody else drives
            if frame.mode != "space_mouse" and not self._mode_sent:
                s.set_mode(SPACEMOUSE_CLIENT, "space_mouse")
                self._mode_sent = True
            s.command_twist(SPACEMOUSE_CLIENT, scale_twist(state.twist, cfg, self.speed).tolist())
        elif holder == SPACEMOUSE_CLIENT:
            s.command_twist(SPACEMOUSE_CLIENT, [0.0] * 6)
            if now - self._last_motion >= cfg.release_after_s:
                s.release_driver(SPACEMOUSE_CLIENT)


@dataclass
class SpaceMouseService:
    """The reader and its bridge as the app runs them; ``status()`` feeds ``/api/health``."""

    reader: SpaceMouseReader | None
    bridge: SpaceMouseBridge | None
    reason: str | None

    def status(self) -> dict[str, object]:
        """``{"available": bool, "reason": str | None}``."""
        if self.reader is None:
            return {"available": False, "reason": self.reason}
        available = self.reader.available
        return {"available": available, "reason": None if available else self.reader.reason}

    def stop(self) -> None:
        """Release the seat and stop the reader thread."""
        if self.bridge is not None:
            self.bridge.close()
        if self.reader is not None:
            self.reader.stop()


def start_spacemouse(
    session: Session, settings: ServerSettings, open_device: OpenDevice | None = None
) -> SpaceMouseService:
    """With ``settings.spacemouse == "auto"``: open the device and bridge it to the session."""
    if settings.spacemouse == "off":
        return SpaceMouseService(None, None, "disabled (--spacemouse off)")
    reader = SpaceMouseReader(open_device or open_first_device, SpaceMouseConfig())
    if not reader.start():
        return SpaceMouseService(reader, None, reader.reason)
    bridge = SpaceMouseBridge(session, reader, speed=settings.spacemouse_speed)
    return SpaceMouseService(reader, bridge, None)
