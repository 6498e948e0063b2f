"""Reverse proxy for the internal viser server under ``/viser/`` (HTTP and websocket).

viser has no ASGI app: it runs its own websocket server (which also serves its built client over
HTTP). The browser only ever talks to the FastAPI origin; this router relays GETs and the
websocket, including the ``Sec-WebSocket-Protocol`` header (``viser-v<version>``) that viser
uses for its version check.

With ``may_drag`` set, the relay also enforces the driver seat on the 3D view: a browser's gizmo
messages (``server.viewer_gate.is_drag_message``) reach viser only while ``may_drag(view_key)``
holds for the ``?view_key=`` its websocket URL carried; everything else passes untouched.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

import httpx
import websockets
import websockets.asyncio.client
from fastapi import APIRouter, Request, WebSocket
from fastapi.responses import RedirectResponse, Response
from starlette.websockets import WebSocketDisconnect
from websockets.typing import Subprotocol

from server.viewer_gate import VIEW_KEY_PARAM, is_drag_message

log = logging.getLogger(__name__)

# Not forwarded: hop-by-hop headers and those the ASGI server recomputes.
_HOP = frozenset(
    {
        "connection",
        "keep-alive",
        "proxy-authenticate",
        "proxy-authorization",
        "te",
        "trailer",
        "transfer-encoding",
        "upgrade",
        "host",
        "content-length",
    }
)


def viser_proxy_router(
    get_port: Callable[[], int | None],
    *,
    prefix: str = "/viser",
    timeout_s: float = 10.0,
    may_drag: Callable[[str | None], bool] | None = None,
    upstream_headers: dict[str, str] | None = None,
) -> APIRouter:
    """Router relaying ``prefix`` + ``/...`` to ``127.0.0.1:get_port()`` (None → 503).

    ``may_drag(view_key)`` decides, per gizmo message, whether a browser's drag reaches viser
    (None: no gate, every message is relayed). ``upstream_headers`` are added to every upstream
    request and handshake (the secret of ``server.viser_guard``); a browser's headers of the same
    names are dropped, and they never come back in responses.
    """
    extra = dict(upstream_headers or {})
    own = {k.lower() for k in extra}
    router = APIRouter(tags=["viser"])

    @router.get(prefix, include_in_schema=False)
    async def viser_root_redirect(request: Request) -> Response:
        query = f"?{request.url.query}" if request.url.query else ""
        return RedirectResponse(f"{prefix}/{query}", status_code=307)

    @router.get(
        prefix + "/{path:path}",
        summary="viser client (proxied)",
        responses={
            404: {"description": "no such file in the viser client"},
            502: {"description": "the internal viser server is unreachable"},
            503: {"description": "the 3D view is not running"},
        },
    )
    async def viser_http(path: str, request: Request) -> Response:
        """Relay a GET to the internal viser server (its built client and assets)."""
        port = get_port()
        if port is None:
            return Response("the 3D view is not running", status_code=503)
        url = f"http://127.0.0.1:{port}/{path}"
        headers = {k: v for k, v in request.headers.items() if k.lower() not in _HOP | own}
        headers.update(extra)
        try:
            async with httpx.AsyncClient(timeout=timeout_s) as client:
                req = client.build_request("GET", url, params=request.query_params, headers=headers)
                upstream = await client.send(req, stream=True)
                try:
                    body = b"".join([chunk async for chunk in upstream.aiter_raw()])
                finally:
                    await upstream.aclose()
        except httpx.InvalidURL:  # e.g. control characters: no such file upstream
            return Response("no such file in the viser client", status_code=404)
        except httpx.HTTPError as exc:
            log.warning(
                "viser proxy: GET /%s failed upstream: %s: %s", path, type(exc).__name__, exc
            )
            return Response(f"viser server unreachable: {exc}", status_code=502)
        out_headers = {k: v for k, v in upstream.headers.items() if k.lower() not in _HOP | own}
        return Response(content=body, status_code=upstream.status_code, headers=out_headers)

    def _allowed(data: bytes, view_key: str | None) -> bool:
        return may_drag is None or not is_drag_message(data) or may_drag(view_key)

    async def relay(websocket: WebSocket) -> None:
        port = get_port()
        if port is None:
            await websocket.close(code=1013, reason="the 3D view is not running")
            return
        offered = [Subprotocol(p) for p in websocket.scope.get("subprotocols", [])]
        try:
            upstream = await websockets.asyncio.client.connect(
                f"ws://127.0.0.1:{port}/",
                subprotocols=offered or None,
                additional_headers=extra or None,
                max_size=None,
                compression=None,
                open_timeout=timeout_s,
            )
        except (OSError, websockets.exceptions.WebSocketException, TimeoutError) as exc:
            await websocket.close(code=1011, reason=f"viser unreachable: {exc}"[:120])
            return
        await websocket.accept(subprotocol=upstream.subprotocol)
        view_key = websocket.query_params.get(VIEW_KEY_PARAM)
        # Note: the key stays here; the upstream URL never carries it to viser.

        async def client_to_upstream() -> None:
            while True:
                msg = await websocket.receive()
                if msg["type"] == "websocket.disconnect":
                    return
                data = msg.get("bytes")
                if data is not None and not _allowed(data, view_key):
                    continue  # a gizmo drag from a view that is not the driver's: dropped
                await upstream.send(data if data is not None else msg.get("text") or "")

        async def upstream_to_client() -> None:
            async for data in upstream:
                if isinstance(data, bytes):
                    await websocket.send_bytes(data)
                else:
                    await websocket.send_text(data)

        tasks = [
            asyncio.ensure_future(client_to_upstream()),
            asyncio.ensure_future(upstream_to_client()),
        ]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(
                    asyncio.CancelledError,
                    WebSocketDisconnect,
                    websockets.exceptions.ConnectionClosed,
                    RuntimeError,
                ):
                    await t
            await upstream.close()
            code = upstream.close_code or 1000
            reason = upstream.close_reason or ""
            with contextlib.suppress(RuntimeError, WebSocketDisconnect):
                await websocket.close(code=code if code != 1006 else 1011, reason=reason[:120])

    router.add_api_websocket_route(prefix, relay)
    router.add_api_websocket_route(prefix + "/", relay)
    return router
