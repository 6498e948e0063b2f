"""The uvicorn options of ``bimanual serve`` (``bench.load`` serves with the same ones).

- **No ``permessage-deflate`` on websockets**: telemetry is 60 frames/s to every viewer and each
  connection has its own compressor, so compression cost one zlib pass per frame per viewer on
  the event loop (the loop that answers REST) for a stream that stays on the machine or its LAN.
- **No proxy headers**: the peer's address is the socket's, never ``X-Forwarded-For``
  (``server.security``: only the in-process test client may call itself ``testclient``).
- **Websocket pings** every ``ServerSettings.ws_ping_s`` and the same timeout (a frozen peer's
  connection ends; ``server.heartbeat`` frees its driver seat sooner).
- ``http`` and ``loop`` stay uvicorn's ``auto``: its C parser (``httptools``) and ``uvloop``
  when installed, pure Python (``h11``, ``asyncio``) otherwise.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from server.settings import ServerSettings


def uvicorn_options(settings: ServerSettings, *, log_level: str = "info") -> dict[str, Any]:
    """Keyword arguments of ``uvicorn.run(app, **uvicorn_options(settings))``."""
    return {
        "host": settings.host,
        "port": settings.port,
        "log_level": log_level,
        "ws_ping_interval": settings.ws_ping_s,
        "ws_ping_timeout": settings.ws_ping_s,
        "ws_per_message_deflate": False,
        "proxy_headers": False,
    }
