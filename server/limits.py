"""Request-body limit: a body over ``ServerSettings.max_body_bytes`` is answered 413 JSON.

A declared ``Content-Length`` over the limit is refused before anything is read; a body without
one (chunked) is counted as it streams in and refused as soon as it passes the limit, so a client
can never make the server hold more than the limit in memory for one request.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from server.security import ASGIApp, Message, Receive, Scope, Send

if TYPE_CHECKING:
    from fastapi import FastAPI


class BodyLimitMiddleware:
    """Pure ASGI middleware (HTTP only; websockets have their own message limits)."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        max_bytes: int,
        upload_bytes: int | None = None,
        upload_paths: tuple[str, ...] = (),
    ) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)
        self.upload_bytes = self.max_bytes if upload_bytes is None else int(upload_bytes)
        """The limit of file uploads: requests whose path is one of ``upload_paths``."""
        self.upload_paths = frozenset(upload_paths)

    def _detail(self, limit: int) -> bytes:
        msg = f"request body too large: at most {limit} bytes are accepted"
        return json.dumps({"detail": msg}).encode()

    async def _reject(self, send: Send, limit: int) -> None:
        body = self._detail(limit)
        headers = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(body))]
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.upload_bytes if scope.get("path") in self.upload_paths else self.max_bytes
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = limit + 1
                if declared > limit:
                    await self._reject(send, limit)
                    return
        seen = 0
        exceeded = False
        forwarded = False

        async def limited_receive() -> Message:
            nonlocal seen, exceeded
            if exceeded:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:  # stop reading; the app sees the client leave
                    exceeded = True
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal forwarded
            if exceeded:
                return  # whatever the app answers to a cut-off body is replaced by the 413
            forwarded = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not exceeded:
                raise
        if exceeded and not forwarded:
            await self._reject(send, limit)


def install_body_limit(
    app: FastAPI,
    max_bytes: int,
    *,
    upload_bytes: int | None = None,
    upload_paths: tuple[str, ...] = (),
) -> None:
    """Add the limit as the outermost middleware (before anything reads a body); requests to
    ``upload_paths`` (file imports) may carry up to ``upload_bytes``."""
    app.add_middleware(
        BodyLimitMiddleware,
        max_bytes=max_bytes,
        upload_bytes=upload_bytes,
        upload_paths=upload_paths,
    )
