"""The page's polling reads answered without FastAPI's per-request machinery.

``GET /api/health``, ``/api/scene``, ``/api/disturbance``, ``/api/demos``, ``/api/models`` and
``/api/runs`` are what every open page asks for again and again. A FastAPI route costs per request
its routing (a walk over every route of every router), dependency solving, response-model
validation and the exception middleware; under a burst of 200 concurrent reads that was most of
the event loop's time, taken from the same GIL the sim thread needs (``python -m bench.load``).

:class:`HotReads` keeps, per path, a coroutine building the response body from the
``AppState``. :meth:`HotReads.route` registers that as an ordinary FastAPI route (the OpenAPI
document, ``HEAD``, the docs and in-process tests see no difference) and :class:`HotReadMiddleware`
answers a ``GET`` of exactly that path with the same body before the router. The middleware is
the innermost one (``create_app`` installs it first): body limit, host/origin/token checks,
the seat gate and the Content-Security-Policy all run as for any request.
"""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from server.security import ASGIApp, Receive, Scope, Send
from server.state import AppState, app_state

if TYPE_CHECKING:
    from fastapi import FastAPI

BodyFn = Callable[[AppState], Awaitable[bytes]]
"""Builds a read's JSON body (UTF-8) from the app state, on the event loop, without waiting."""
JSON = "application/json"
_HEADERS = [(b"content-type", JSON.encode())]


def json_bytes(value: object) -> bytes:
    """Compact JSON as FastAPI sends it (no NaN: a body must be valid JSON)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False).encode()


async def _state_on_loop(conn: Request) -> AppState:
    """``app_state`` as a coroutine: FastAPI runs sync dependencies on the thread pool."""
    return app_state(conn)


LoopState = Annotated[AppState, Depends(_state_on_loop)]
"""The app state for ``async def`` handlers, resolved on the event loop."""


class HotReads:
    """The hot reads of one app: full path → body builder."""

    def __init__(self) -> None:
        self.bodies: dict[str, BodyFn] = {}

    def route(
        self, router: APIRouter, path: str, **route_options: Any
    ) -> Callable[[BodyFn], BodyFn]:
        """Decorator: ``body`` answers ``GET router.prefix + path`` (a route with
        ``route_options``, e.g. ``response_model``, and the fast path)."""

        def register(body: BodyFn) -> BodyFn:
            async def endpoint(st: LoopState) -> Response:
                return Response(await body(st), media_type=JSON)

            endpoint.__doc__ = body.__doc__
            router.add_api_route(
                path, endpoint, methods=["GET"], name=body.__name__, **route_options
            )
            self.bodies[router.prefix + path] = body
            return body

        return register


class HotReadMiddleware:
    """Pure ASGI middleware answering the registered ``GET``s (HTTP only)."""

    def __init__(
        self, app: ASGIApp, *, reads: HotReads, state_of: Callable[[], AppState | None]
    ) -> None:
        self.app = app
        self.reads = reads
        self.state_of = state_of

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        body_fn = (
            self.reads.bodies.get(scope.get("path", ""))
            if scope["type"] == "http" and scope.get("method") == "GET"
            else None
        )
        state = None if body_fn is None else self.state_of()
        if body_fn is None or state is None:
            await self.app(scope, receive, send)
            return
        body = await body_fn(state)
        headers = [*_HEADERS, (b"content-length", b"%d" % len(body))]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": body})


def install_hot_reads(
    app: FastAPI, reads: HotReads, *, state_of: Callable[[], AppState | None]
) -> None:
    """Answer ``reads`` before the router; call before any other ``add_middleware`` so that
    every other middleware runs around it."""
    app.add_middleware(HotReadMiddleware, reads=reads, state_of=state_of)
