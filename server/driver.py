"""The driver seat: one client drives at a time, the others watch."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from server.frames import NotDriverError

log = logging.getLogger(__name__)


class DriverSeat:
    """First claimant drives until it releases (or disconnects, which releases for it)."""

    def __init__(self) -> None:
        self._holder: str | None = None
        self._lock = threading.Lock()
        self.on_change: list[Callable[[str | None], None]] = []
        """Called with the new driver (or None) after every change, on the caller's thread."""

    @property
    def holder(self) -> str | None:
        """Client id of the driver, None when the seat is free."""
        return self._holder

    def claim(self, client_id: str) -> bool:
        """True if ``client_id`` drives now (it may already have)."""
        with self._lock:
            if self._holder not in (None, client_id):
                return False
            changed = self._holder != client_id
            self._holder = client_id
        if changed:
            self._notify()
        return True

    def take(self, client_id: str) -> str | None:
        """Take the seat whoever holds it (the experimenter's forced claim); returns the
        client that lost it (None: it was free or already ``client_id``'s)."""
        with self._lock:
            before = self._holder
            self._holder = client_id
        if before == client_id:
            return None
        if before is not None:
            log.warning("driver seat taken from %r by %r (forced claim)", before, client_id)
        self._notify()
        return before

    def release(self, client_id: str) -> bool:
        """Free the seat if ``client_id`` holds it; True if it did."""
        with self._lock:
            if self._holder != client_id:
                return False
            self._holder = None
        self._notify()
        return True

    def require(self, client_id: str) -> None:
        """Raise ``NotDriverError`` unless ``client_id`` drives."""
        holder = self._holder
        if holder != client_id:
            raise NotDriverError(
                f"client {client_id!r} is not the driver (driver: {holder!r}); claim first"
            )

    def _notify(self) -> None:
        holder = self._holder
        for cb in list(self.on_change):
            try:
                cb(holder)
            except Exception:  # a broken listener must not break the seat
                log.exception("driver-change callback failed")
