"""Content-Security-Policy on every HTTP response: scripts only from this origin.

Three policies, by what a response serves:

- ``APP_POLICY`` (the page, ``/static``, ``/study``, the API): scripts, styles sheets,
  connections (REST, websockets) and frames from this origin only; no inline script, no
  plugins, no foreign framing.
- ``VISER_POLICY`` (``/viser/``, the 3D view in the page's iframe): viser's prebuilt client is
  one HTML page whose inline script unpacks its code with WebAssembly and runs it as an inline
  module, and its bundle calls ``eval`` (Chromium reports it), so it needs
  ``'unsafe-inline'``, ``'unsafe-eval'`` and ``'wasm-unsafe-eval'`` for scripts; connections
  still go to this origin only (and its own ``data:``/``blob:`` URLs). Checked in Chromium
  (``tests/web/test_csp_browser.py``).
- ``/docs``: Swagger UI's inline start-up scripts are allowed by their SHA-256 hashes
  (:func:`with_script_hashes`), nothing else inline.

A response that already carries a policy (``/docs``) keeps it.
"""

from __future__ import annotations

import base64
import hashlib
import re
from typing import TYPE_CHECKING

from server.security import ASGIApp, Message, Receive, Scope, Send

if TYPE_CHECKING:
    from fastapi import FastAPI

HEADER = b"content-security-policy"
_COMMON = {
    "default-src": "'self'",
    "img-src": "'self' data: blob:",
    "font-src": "'self' data:",
    "connect-src": "'self'",
    "frame-src": "'self'",
    "worker-src": "'self' blob:",
    "style-src": "'self' 'unsafe-inline'",
    "object-src": "'none'",
    "base-uri": "'self'",
    "form-action": "'self'",
    "frame-ancestors": "'self'",
}


def _policy(**directives: str) -> str:
    merged = {**_COMMON, **{k.replace("_", "-"): v for k, v in directives.items()}}
    return "; ".join(f"{k} {v}" for k, v in merged.items())


APP_POLICY = _policy(script_src="'self'")
"""The page, the study pages, static files and the API."""
VISER_POLICY = _policy(
    script_src="'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval' blob:",
    connect_src="'self' data: blob:",  # the client fetches its own data: and blob: URLs
)
"""The proxied viser client (``/viser/``)."""
VISER_PREFIX = "/viser"
_INLINE_SCRIPT = re.compile(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", re.DOTALL)


def policy_for(path: str) -> str:
    """The policy a response to ``path`` gets (unless it set its own)."""
    return VISER_POLICY if path.startswith(VISER_PREFIX) else APP_POLICY


def with_script_hashes(html: str) -> str:
    """``APP_POLICY`` that also allows exactly the inline scripts of ``html`` (by hash)."""
    hashes = [
        "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"
        for body in _INLINE_SCRIPT.findall(html)
    ]
    return APP_POLICY.replace("script-src 'self'", " ".join(["script-src 'self'", *hashes]))


class CspMiddleware:
    """Pure ASGI middleware adding the path's policy to HTTP responses without one."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        policy = policy_for(scope.get("path", "")).encode()

        async def send_with_policy(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                if not any(k.lower() == HEADER for k, _ in headers):
                    message["headers"] = [*headers, (HEADER, policy)]
            await send(message)

        await self.app(scope, receive, send_with_policy)


def install_csp(app: FastAPI) -> None:
    """Add the policies to every response of ``app``."""
    app.add_middleware(CspMiddleware)
