"""The internal viser port answers only the ``/viser/`` relay, which carries a per-process secret.

viser serves its client and its websocket on one TCP port of 127.0.0.1 and accepts anyone. Any
local process (or a page on another localhost origin) reaching that port directly would bypass
the access token and the driver seat that ``server.proxy`` enforces. So every HTTP request and
websocket handshake on the internal port must carry ``SECRET_HEADER`` with this process's secret
(random, never written anywhere, never sent to browsers); the relay adds it on its upstream
connections, everyone else gets ``403 Forbidden`` before viser sees the request.

viser has no hook for this: while a view starts, ``guarded_viser_port(secret)`` wraps
``websockets.asyncio.server.serve`` (which viser calls to bind its port) so that viser's own
``process_request`` runs only after the secret check.
"""

from __future__ import annotations

import hmac
import http
import secrets
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import websockets.asyncio.server as ws_server

SECRET_HEADER = "X-Bimanual-View-Secret"
"""Header the relay sends upstream; never forwarded from or to browsers."""
_patch_lock = threading.Lock()


def new_secret() -> str:
    """A fresh per-process secret (256 bits, URL-safe)."""
    return secrets.token_urlsafe(32)


def _checked(secret: str, inner: Callable[..., Any] | None) -> Callable[..., Any]:
    expected = secret.encode()

    def process_request(connection: ws_server.ServerConnection, request: Any) -> Any:
        given = request.headers.get(SECRET_HEADER, "").encode()
        if not hmac.compare_digest(given, expected):
            return connection.respond(
                http.HTTPStatus.FORBIDDEN,
                "the 3D view is served only through /viser/ on the app's own port\n",
            )
        return None if inner is None else inner(connection, request)

    return process_request


@contextmanager
def guarded_viser_port(secret: str) -> Iterator[None]:
    """While active, websocket servers started (viser's) require ``SECRET_HEADER: secret``.

    Hold it around ``viser.ViserServer(...)``, which returns once its port is bound.
    """
    with _patch_lock:
        original = ws_server.serve

        def serve(*args: Any, process_request: Callable[..., Any] | None = None, **kw: Any) -> Any:
            return original(*args, process_request=_checked(secret, process_request), **kw)

        ws_server.serve = serve  # type: ignore[misc, assignment]
        try:
            yield
        finally:
            ws_server.serve = original  # type: ignore[misc]
