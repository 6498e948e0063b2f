"""A driver that stops showing signs of life loses the seat within seconds, not ≈40 s.

A frozen page (a suspended tab, a stopped process) keeps its websocket open, so closing is no
sign. The page sends ``{"type": "heartbeat"}`` on ``/ws/control`` every second; a client that
has sent one is from then on held to it: when it holds the seat and none of its messages
arrived for ``ServerSettings.seat_heartbeat_s``, the seat is freed for it (its connection stays
open; it may claim again). Clients that never send a heartbeat (scripts) are judged by the
websocket protocol ping instead (``ServerSettings.ws_ping_s``, set by ``bimanual serve``).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

HEARTBEAT = "heartbeat"
"""Type of the control message a page sends to show it is alive."""
CHECKS_PER_TIMEOUT = 4
"""How often per timeout the watchdog looks: the seat is freed within 1.25 × the timeout."""


class Heartbeat:
    """Last sign of life of one control client (monotonic clock)."""

    def __init__(self, timeout_s: float, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_s = float(timeout_s)
        """Silence after which a heartbeating driver loses the seat [s]."""
        self._clock = clock
        self._last: float | None = None  # None: no heartbeat sent yet, not held to one

    def saw(self, kind: str) -> None:
        """A message of type ``kind`` arrived from the client."""
        if kind == HEARTBEAT or self._last is not None:
            self._last = self._clock()

    def silent_s(self) -> float | None:
        """Seconds since the last message of a heartbeating client (None: not heartbeating)."""
        return None if self._last is None else self._clock() - self._last

    def expired(self) -> bool:
        """True once a heartbeating client has been silent longer than the timeout."""
        silent = self.silent_s()
        return silent is not None and silent > self.timeout_s


async def watch(
    beat: Heartbeat, *, is_driver: Callable[[], bool], free: Callable[[], None]
) -> None:
    """Free the seat (``free()``) whenever the client drives (``is_driver()``) but its
    heartbeat expired; runs until cancelled."""
    while True:
        await asyncio.sleep(beat.timeout_s / CHECKS_PER_TIMEOUT)
        if beat.expired() and is_driver():
            free()
