"""When a recording stops by itself: its driver left the seat, or it reached its maximum length.

A recording is bound to the first page client that drives while it runs (the hardware SpaceMouse
bridge, which takes and gives back the seat as it is moved, never binds it). When that client
stops driving — it closed the page, lost its connection or released the seat — nobody is
teaching any more, and the recording stops and is saved. A recording also stops at
``SessionConfig.max_recording_s`` of sim time. ``notice`` says what happened, for the page.
"""

from __future__ import annotations

from server.spacemouse import SPACEMOUSE_CLIENT


class RecordingGuard:
    """Decides when the session's recording stops by itself (no world access of its own)."""

    def __init__(self, max_s: float) -> None:
        self.max_s = float(max_s)
        """Longest recording [s of sim time]."""
        self.driver: str | None = None
        """The page client the current recording is bound to, or None."""
        self.notice: str | None = None
        """How the last recording stopped by itself (and where it went), or None."""

    def started(self, driver: str | None) -> None:
        """A recording starts while ``driver`` drives."""
        self.driver = None
        self.bind(driver)

    def bind(self, driver: str | None) -> None:
        """Bind the recording to ``driver`` if it has no driver yet."""
        if self.driver is None and driver not in (None, SPACEMOUSE_CLIENT):
            self.driver = driver

    def driver_changed(self, holder: str | None) -> str | None:
        """Why the recording must stop now that ``holder`` drives (None: it goes on)."""
        if self.driver is not None and holder != self.driver:
            return f"its driver {self.driver!r} left the driver seat (page closed or released)"
        self.bind(holder)
        return None

    def too_long(self, duration_s: float) -> str | None:
        """Why the recording must stop at ``duration_s`` [s] (None: it goes on)."""
        if duration_s >= self.max_s:
            return f"it reached the maximum recording length of {self.max_s:g} s"
        return None
