"""When a recording stops by itself: its driver left the seat, or it reached its maximum length.

A recording is bound to the first page client that drives while it runs (the hardware SpaceMouse
bridge, which takes and gives back the seat as it is moved, never binds it). When that client
stops driving — it closed the page, lost its connection or released the seat — nobody is
teaching any more, and the recording stops and is saved. A recording also stops at
``SessionConfig.max_recording_s`` of sim time, and, when it was started with ``stop_on_success``,
once the bracket has stayed seated and released for ``SUCCESS_HOLD_S``. ``notice`` says what
happened, for the page.
"""

from __future__ import annotations

from server.spacemouse import SPACEMOUSE_CLIENT

SUCCESS_HOLD_S = 0.5
"""How long the bracket must stay seated and released before ``stop_on_success`` stops [s]."""


class RecordingGuard:
    """Decides when the session's recording stops by itself (no world access of its own)."""

    def __init__(self, max_s: float) -> None:
        self.max_s = float(max_s)
        """Longest recording [s of sim time]."""
        self.driver: str | None = None
        """The page client the current recording is bound to, or None."""
        self.notice: str | None = None
        """How the last recording stopped by itself (and where it went), or None."""
        self.stop_on_success = False
        """Whether the current recording stops by itself once it is a success."""
        self._success_since: float | None = None  # recording time success began [s], or None

    def started(self, driver: str | None, *, stop_on_success: bool = False) -> None:
        """A recording starts while ``driver`` drives; ``stop_on_success``: see ``succeeded``."""
        self.driver = None
        self.stop_on_success = bool(stop_on_success)
        self._success_since = None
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

    def succeeded(self, success: bool, duration_s: float) -> str | None:
        """Why the recording must stop with the world's ``success`` (seated and released) at
        recording time ``duration_s`` [s]: success held ``SUCCESS_HOLD_S`` with
        ``stop_on_success`` on (None: it goes on)."""
        if not (self.stop_on_success and success):
            self._success_since = None
            return None
        if self._success_since is None:
            self._success_since = duration_s
        if duration_s - self._success_since >= SUCCESS_HOLD_S:
            return "the bracket is seated and released (stop on success)"
        return None

    def too_long(self, duration_s: float) -> str | None:
        """Why the recording must stop at ``duration_s`` [s] (None: it goes on)."""
        if duration_s >= self.max_s:
            return f"it reached the maximum recording length of {self.max_s:g} s"
        return None
