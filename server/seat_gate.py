"""The driver seat gates REST: while someone drives, only the driver changes the session.

Every state-changing request (POST, PUT, PATCH, DELETE) under ``/api/`` — recording start, stop
and discard, pushes, the obstruction, reset, the scene, runs, replay, the catalogue — is answered
**409** ``{"detail": ..., "driver": <client id>}`` while a client other than the sender holds
the seat. The sender proves it is the driver with its secret per-connection key (the ``view_key``
of its ``/ws/control`` ``hello``) in the ``X-Bimanual-Seat`` header; client ids are public, so
never the id itself. The page sends the header on every request (``web/static/api.js``).

Exceptions:

- nobody drives: everyone may act (scripts that never claim the seat keep working);
- the hardware SpaceMouse drives (``server.spacemouse_bridge``): the device is at the machine and
  whoever uses it uses one of the pages there, so the seat does not gate REST;
- ``/api/studies`` (the user-study API has its own participants and flows);
- ``/api/dataset/export`` (a POST only because the demo ids are a body; it changes nothing);
- an experimenter override: ``X-Bimanual-Override: <who/why>`` lets one request through anyway
  and is logged at warning level with what it did. The page never sends it; taking the seat
  outright (``{"type": "claim", "force": true}`` on ``/ws/control``) is the visible alternative.

The websocket commands (twist, mode, drag, gripper) check the seat themselves
(``DriverSeat.require``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

from server.security import UNSAFE_METHODS, ASGIApp, Receive, Scope, Send
from server.spacemouse import SPACEMOUSE_CLIENT

if TYPE_CHECKING:
    from fastapi import FastAPI

log = logging.getLogger(__name__)
SEAT_HEADER = "x-bimanual-seat"
"""Request header carrying the sender's secret seat key (its control ``hello``'s ``view_key``)."""
OVERRIDE_HEADER = "x-bimanual-override"
"""Request header of the experimenter override; its value (who/why) is logged."""
GATED_PREFIX = "/api/"
UNGATED_PREFIXES = ("/api/studies", "/api/dataset/export")
SEAT_CONFLICT = 409

DriverOf = Callable[[], str | None]
"""The current seat holder's client id (None: the seat is free)."""
KeyDrives = Callable[[str | None], bool]
"""Does this seat key belong to the current driver?"""


def gated(method: str, path: str) -> bool:
    """True if a ``method`` request to ``path`` changes state the seat protects."""
    return (
        method in UNSAFE_METHODS
        and path.startswith(GATED_PREFIX)
        and not path.startswith(UNGATED_PREFIXES)
    )


class SeatGateMiddleware:
    """Pure ASGI middleware (HTTP only) answering 409 to non-drivers while someone drives."""

    def __init__(self, app: ASGIApp, *, driver_of: DriverOf, key_drives: KeyDrives) -> None:
        self.app = app
        self.driver_of = driver_of
        self.key_drives = key_drives

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not gated(scope.get("method", ""), scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        driver = self.driver_of()
        if driver is None or driver == SPACEMOUSE_CLIENT:
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if self.key_drives(headers.get(SEAT_HEADER)):
            await self.app(scope, receive, send)
            return
        override = headers.get(OVERRIDE_HEADER, "").strip()
        if override:
            log.warning(
                "seat override by %r: %s %s while %r drives",
                override[:80],
                scope["method"],
                scope["path"],
                driver,
            )
            await self.app(scope, receive, send)
            return
        await _refuse(send, driver)


async def _refuse(send: Send, driver: str) -> None:
    message = (
        f"the driver seat is held by {driver!r}: only the driver may change the session now "
        f"(claim the seat when it is free, or send {OVERRIDE_HEADER!r} as the experimenter)"
    )
    body = json.dumps({"detail": message, "driver": driver}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(body))]
    await send({"type": "http.response.start", "status": SEAT_CONFLICT, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def install_seat_gate(app: FastAPI, *, driver_of: DriverOf, key_drives: KeyDrives) -> None:
    """Gate ``app``'s state-changing ``/api/`` requests by the driver seat."""
    app.add_middleware(SeatGateMiddleware, driver_of=driver_of, key_drives=key_drives)
