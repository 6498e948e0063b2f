"""Who may talk to the app: loopback by default, an access token for anything else.

One ASGI middleware guards every HTTP request and websocket handshake (REST, pages, ``/viser/``):

1. **Host** (when bound to loopback): the ``Host`` header must name a loopback host, so a page on
   a foreign domain that rebinds its DNS to 127.0.0.1 cannot reach the app.
2. **Origin**: websockets and state-changing requests (POST, PUT, PATCH, DELETE) sent by a browser
   from another origin are refused (no cross-site driving, recording or deleting). CORS stays
   closed: no ``Access-Control-Allow-*`` header is ever added.
3. **Token** (when one is set): ``Authorization: Bearer <token>``, a ``token`` cookie or a
   ``?token=`` query parameter, compared with ``hmac.compare_digest``. A valid query token sets the
   cookie, so a browser opened on ``http://host:port/?token=...`` keeps access (the 3D view's
   iframe and websockets included) without the token in later URLs.

Binding a non-loopback address without a token is refused before the server starts
(``server.bind.check_bind``, called by ``ServerSettings``).
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qsl, urlsplit

from fastapi import Request, Response
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.bind import (
    check_bind,
    is_loopback,
)

if TYPE_CHECKING:
    from fastapi import FastAPI

    from server.settings import ServerSettings

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

COOKIE_NAME = "token"
"""Cookie (and query parameter) carrying the token."""
TEST_HOST = "testserver"
"""``Host`` of the in-process test clients (Starlette, schemathesis): accepted only from them."""
TEST_CLIENT = "testclient"
"""``scope["client"]`` host of those in-process clients; a real peer's is an IP address (the
server never takes its client address from proxy headers: ``bimanual serve`` turns them off)."""
UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SECURITY_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),  # a ?token= URL never leaks through Referer
    (b"x-frame-options", b"SAMEORIGIN"),  # our page frames /viser/; foreign pages cannot frame us
)
WS_POLICY_VIOLATION = 1008


@dataclass(frozen=True, kw_only=True)
class SecurityPolicy:
    """What the middleware enforces."""

    token: str | None = None
    """Access token; None → no token check (loopback only)."""
    loopback_only: bool = True
    """Bound to loopback: the ``Host`` header must name a loopback host."""

    @classmethod
    def from_settings(cls, settings: ServerSettings) -> SecurityPolicy:
        token = getattr(settings, "token", None)
        check_bind(settings.host, token)
        return cls(token=token, loopback_only=is_loopback(settings.host))


@dataclass(frozen=True)
class Refusal:
    """Why a request was refused: HTTP status (websockets close with 1008) and a message."""

    status: int
    message: str


def _headers(scope: Scope) -> dict[str, str]:
    """Lower-cased header names → last value (latin-1, as ASGI servers deliver them)."""
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def _cookie(header: str, name: str) -> str | None:
    """Value of cookie ``name`` in a ``Cookie`` header (tolerant of malformed pairs)."""
    for part in header.split(";"):
        key, sep, value = part.strip().partition("=")
        if sep and key == name:
            return value.strip().strip('"')
    return None


def _host_name(host_header: str) -> str:
    """Host name of a ``Host`` header value (port and IPv6 brackets removed)."""
    try:
        return (urlsplit(f"//{host_header}").hostname or "").lower()
    except ValueError:
        return ""


def _same_origin(origin: str, host_header: str) -> bool:
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    if parts.scheme not in ("http", "https") or not parts.netloc:
        return False
    default = {"http": ":80", "https": ":443"}[parts.scheme]
    a, b = parts.netloc.lower(), host_header.strip().lower()
    return a == b or a.removesuffix(default) == b or a == b.removesuffix(default)


def _matches(candidate: str | None, token: str) -> bool:
    if candidate is None:
        return False
    return hmac.compare_digest(candidate.encode("utf-8", "replace"), token.encode("utf-8"))


@dataclass(frozen=True)
class Verdict:
    """Outcome of the checks: a refusal, or access (``set_cookie`` when the query carried it)."""

    refusal: Refusal | None = None
    set_cookie: bool = False


def judge(policy: SecurityPolicy, scope: Scope) -> Verdict:
    """Apply host, origin and token checks to an HTTP or websocket scope."""
    headers = _headers(scope)
    host = headers.get("host", "")
    if policy.loopback_only:
        name = _host_name(host)
        if not (is_loopback(name) or (name == TEST_HOST and _in_process(scope))):
            return Verdict(Refusal(421, f"host {host!r} not served: this server is loopback-only"))
    origin = headers.get("origin")
    unsafe = scope["type"] == "websocket" or scope.get("method", "GET") in UNSAFE_METHODS
    if origin is not None and unsafe and not _same_origin(origin, host):
        return Verdict(Refusal(403, f"cross-origin request from {origin!r} refused"))
    token = policy.token
    if token is None:
        return Verdict()
    if _matches(_bearer(headers.get("authorization")), token):
        return Verdict()
    if _matches(_cookie(headers.get("cookie", ""), COOKIE_NAME), token):
        return Verdict()
    query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
    if _matches(query.get(COOKIE_NAME), token):
        return Verdict(set_cookie=scope["type"] == "http")
    return Verdict(
        Refusal(
            401,
            "access token required: send 'Authorization: Bearer <token>', or open the app once "
            "with ?token=<token>",
        )
    )


def _in_process(scope: Scope) -> bool:
    """True for a request of an in-process test client (no network peer)."""
    client = scope.get("client")
    return isinstance(client, tuple | list) and len(client) > 0 and client[0] == TEST_CLIENT


def _bearer(value: str | None) -> str | None:
    if value is None:
        return None
    scheme, _, credentials = value.strip().partition(" ")
    return credentials.strip() if scheme.lower() == "bearer" else None


class SecurityMiddleware:
    """Pure ASGI middleware enforcing a :class:`SecurityPolicy` (HTTP and websocket)."""

    def __init__(self, app: ASGIApp, policy: SecurityPolicy) -> None:
        self.app = app
        self.policy = policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        verdict = judge(self.policy, scope)
        if verdict.refusal is not None:
            if scope["type"] == "websocket":
                await _refuse_websocket(receive, send, verdict.refusal)
            else:
                await _refuse_http(send, verdict.refusal)
            return
        cookie = _cookie_header(self.policy.token) if verdict.set_cookie else None

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                extra = list(SECURITY_HEADERS)
                if cookie is not None:
                    extra.append((b"set-cookie", cookie))
                present = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = [
                    *message.get("headers", []),
                    *((k, v) for k, v in extra if k not in present or k == b"set-cookie"),
                ]
            await send(message)

        await self.app(scope, receive, send_with_headers if scope["type"] == "http" else send)


def _cookie_header(token: str | None) -> bytes:
    assert token is not None
    return f"{COOKIE_NAME}={token}; Path=/; HttpOnly; SameSite=Strict".encode("latin-1")


async def _refuse_http(send: Send, refusal: Refusal) -> None:
    body = json.dumps({"detail": refusal.message}).encode("utf-8")
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        *SECURITY_HEADERS,
    ]
    if refusal.status == 401:
        headers.append((b"www-authenticate", b'Bearer realm="bimanual"'))
    await send({"type": "http.response.start", "status": refusal.status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


async def _refuse_websocket(receive: Receive, send: Send, refusal: Refusal) -> None:
    message = await receive()
    if message["type"] != "websocket.connect":
        return
    reason = f"{refusal.status}: {refusal.message}"[:120]  # close reasons are <= 123 bytes
    await send({"type": "websocket.close", "code": WS_POLICY_VIOLATION, "reason": reason})


BODY_PARSE_DETAIL = "There was an error parsing the body"
"""FastAPI's 400 detail for a body that is not even text (e.g. invalid UTF-8 sent as JSON)."""


async def _http_exception(request: Request, exc: Exception) -> Response:
    """A body FastAPI cannot parse is answered like any invalid body: 422, documented shape."""
    if (
        isinstance(exc, StarletteHTTPException)
        and exc.status_code == 400
        and exc.detail == BODY_PARSE_DETAIL
    ):
        detail = [{"loc": ["body"], "msg": "body is not valid JSON text", "type": "json_invalid"}]
        return JSONResponse({"detail": detail}, status_code=422)
    return await http_exception_handler(request, exc)  # type: ignore[arg-type]


def install_security(app: FastAPI, settings: ServerSettings) -> SecurityPolicy:
    """Guard ``app`` with the policy ``settings`` imply (call before the app starts)."""
    policy = SecurityPolicy.from_settings(settings)
    app.add_middleware(SecurityMiddleware, policy=policy)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    return policy
