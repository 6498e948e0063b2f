"""Who gets in: loopback by default, a token everywhere else; ids not paths; CORS closed."""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from pathlib import Path
from unittest import mock
from urllib.parse import unquote

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from server.bind import InsecureBindError, InvalidTokenError
from server.cli import build_parser
from server.security import COOKIE_NAME, SecurityPolicy, judge
from server.settings import ServerSettings, SettingsError
from tests.reliability.conftest import TOKEN, make_client, receive_json

PROTECTED_HTTP = (
    "/", "/api/health", "/api/demos", "/api/demos/1/file", "/openapi.json", "/docs",
    "/viser/", "/study/", "/api/studies", "/static/app.js",
)  # fmt: skip
PROTECTED_WS = ("/ws/telemetry", "/ws/control", "/viser")


# ----------------------------------------------------------------------------- binding
def test_defaults_bind_loopback() -> None:
    assert ServerSettings().host == "127.0.0.1"
    assert build_parser().parse_args(["serve"]).host == "127.0.0.1"


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "::", "example.org"])
def test_non_loopback_without_token_is_refused(host: str) -> None:
    with pytest.raises(InsecureBindError, match="--token") as info:
        ServerSettings(host=host)
    assert "BIMANUAL_TOKEN" in str(info.value) and host in str(info.value)


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "localhost", "::1"])
def test_loopback_needs_no_token(host: str) -> None:
    assert ServerSettings(host=host).token is None


@pytest.mark.parametrize("token", ["short", "x" * 15, "has space in it!!", "semi;colon-0123456789"])
def test_weak_or_unsafe_token_is_refused(token: str) -> None:
    with pytest.raises(InvalidTokenError, match=r"16\.\.256"):
        ServerSettings(host="0.0.0.0", token=token)


def _serve_args(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["serve", *argv])


def test_cli_refuses_public_bind_without_token(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.delenv("BIMANUAL_TOKEN", raising=False)
    args = _serve_args(["--host", "0.0.0.0", "--data", str(tmp_path), "--no-ui"])
    with mock.patch("uvicorn.run") as run:
        assert args.func(args) == 2
    run.assert_not_called()
    out = capsys.readouterr().out
    assert "not a loopback address" in out and "--token" in out


@pytest.mark.parametrize("source", ["flag", "env"])
def test_cli_token_from_flag_or_env_allows_public_bind(
    source: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    argv = ["--host", "0.0.0.0", "--data", str(tmp_path), "--no-ui", "--port", "8765"]
    if source == "flag":
        monkeypatch.delenv("BIMANUAL_TOKEN", raising=False)
        argv += ["--token", TOKEN]
    else:
        monkeypatch.setenv("BIMANUAL_TOKEN", TOKEN)
    args = _serve_args(argv)
    with mock.patch("uvicorn.run") as run, mock.patch("server.app.create_app") as create:
        assert args.func(args) == 0
    settings = create.call_args.args[0]
    assert settings.token == TOKEN and settings.host == "0.0.0.0"
    assert run.call_args.kwargs["host"] == "0.0.0.0"
    assert TOKEN not in repr(settings)  # never logged through a repr


def test_public_bind_with_token_skips_host_check_but_not_token() -> None:
    policy = SecurityPolicy.from_settings(ServerSettings(host="0.0.0.0", token=TOKEN))
    assert not policy.loopback_only

    def scope(**headers: str) -> dict:
        raw = [(k.encode(), v.encode()) for k, v in {"host": "lab-pc:8000", **headers}.items()]
        return {"type": "http", "method": "GET", "headers": raw, "query_string": b""}

    assert judge(policy, scope()).refusal.status == 401  # type: ignore[union-attr]
    assert judge(policy, scope(authorization=f"Bearer {TOKEN}")).refusal is None


# ------------------------------------------------------------------------------ token
@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("guarded"), token=TOKEN) as c:
        yield c


@pytest.mark.parametrize("path", PROTECTED_HTTP)
def test_every_http_path_needs_the_token(guarded: TestClient, path: str) -> None:
    guarded.cookies.clear()
    bad: list[dict[str, str]] = [
        {}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Bearer {TOKEN}x"},
        {"Authorization": f"Basic {TOKEN}"}, {"Cookie": f"{COOKIE_NAME}=nope"},
    ]  # fmt: skip
    for headers in bad:
        r = guarded.get(path, headers=headers, follow_redirects=False)
        assert r.status_code == 401, (path, headers, r.status_code)
        assert "token" in r.json()["detail"]
        assert r.headers["www-authenticate"].startswith("Bearer")
    r = guarded.get(path, params={"token": "wrong"})
    assert r.status_code == 401


@pytest.mark.parametrize("path", PROTECTED_WS)
def test_every_websocket_needs_the_token(guarded: TestClient, path: str) -> None:
    guarded.cookies.clear()
    with pytest.raises(WebSocketDisconnect) as info, guarded.websocket_connect(path):
        pass
    assert info.value.code == 1008 and "token" in info.value.reason


def test_bearer_header_grants_access(guarded: TestClient) -> None:
    guarded.cookies.clear()
    r = guarded.get("/api/health", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200 and r.json()["status"] == "ok"
    assert "set-cookie" not in r.headers


def test_query_token_sets_cookie_that_then_grants_http_and_websockets(guarded: TestClient) -> None:
    guarded.cookies.clear()
    r = guarded.get("/api/health", params={"token": TOKEN})
    assert r.status_code == 200
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE_NAME}={TOKEN}")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    assert r.headers["referrer-policy"] == "no-referrer"  # the ?token= URL is never sent on
    assert guarded.cookies.get(COOKIE_NAME) == TOKEN
    assert guarded.get("/api/demos").status_code == 200  # cookie only
    with guarded.websocket_connect("/ws/telemetry") as ws:
        assert receive_json(ws)["type"] == "frame"
    guarded.cookies.clear()
    with guarded.websocket_connect(f"/ws/control?token={TOKEN}") as ws:
        assert receive_json(ws)["type"] == "hello"


# ------------------------------------------------------------------ loopback, CORS, ids
@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("local")) as c:
        yield c


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "10.0.0.3:8000"])
def test_loopback_server_refuses_foreign_host_header(local: TestClient, host: str) -> None:
    """A DNS-rebinding page reaches 127.0.0.1 with its own name in Host: refused."""
    r = local.get("/api/health", headers={"Host": host})
    assert r.status_code == 421 and "loopback" in r.json()["detail"]
    with (
        pytest.raises(WebSocketDisconnect) as info,
        local.websocket_connect("/ws/control", headers={"Host": host}),
    ):
        pass
    assert info.value.code == 1008


@pytest.mark.parametrize("host", ["127.0.0.1:8000", "localhost:8000", "[::1]:8000"])
def test_loopback_host_names_are_served(local: TestClient, host: str) -> None:
    assert local.get("/api/health", headers={"Host": host}).status_code == 200


def test_cors_stays_closed(local: TestClient) -> None:
    evil = {"Origin": "http://evil.example"}
    r = local.get("/api/demos", headers=evil)
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    pre = local.options(
        "/api/recording/start",
        headers={**evil, "Access-Control-Request-Method": "POST",
                 "Access-Control-Request-Headers": "content-type"},
    )  # fmt: skip
    assert not any(h.startswith("access-control-allow") for h in pre.headers)
    assert r.headers["x-frame-options"] == "SAMEORIGIN"


def test_cross_origin_writes_and_websockets_are_refused(local: TestClient) -> None:
    """CORS hides responses but does not stop a foreign page *sending*; the origin check does."""
    evil = {"Origin": "http://evil.example"}
    for method, path in [("POST", "/api/recording/start"), ("POST", "/api/reset"),
                         ("DELETE", "/api/demos/1"), ("POST", "/api/runs/stop")]:  # fmt: skip
        r = local.request(method, path, headers=evil)
        assert r.status_code == 403 and "cross-origin" in r.json()["detail"], (method, path)
    assert local.get("/api/health").json()["status"] == "ok"
    assert not local.app.state.bm.session.latest().recording
    for origin in ("http://evil.example", "null", "http://127.0.0.1.evil.example"):
        with (
            pytest.raises(WebSocketDisconnect) as info,
            local.websocket_connect("/ws/control", headers={"Origin": origin}),
        ):
            pass
        assert info.value.code == 1008 and "cross-origin" in info.value.reason
    with local.websocket_connect("/ws/control", headers={"Origin": "http://testserver"}) as ws:
        assert receive_json(ws)["type"] == "hello"  # same origin is fine
    assert local.post("/api/reset", headers={"Origin": "http://testserver"}).status_code == 200


def _raw_get(client: TestClient, raw_path: str) -> tuple[int, bytes]:
    """GET ``raw_path`` exactly as an ASGI server passes it (no client-side ``..`` cleanup)."""
    path, _, query = raw_path.partition("?")
    scope = {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "GET",
        "scheme": "http", "path": unquote(path), "raw_path": path.encode(), "root_path": "",
        "query_string": query.encode(), "headers": [(b"host", b"127.0.0.1")],
        "client": ("127.0.0.1", 5000), "server": ("testserver", 80), "state": {},
    }  # fmt: skip
    out: dict[str, object] = {"body": b""}

    async def call() -> None:
        sent = False

        async def receive() -> dict:
            nonlocal sent
            if sent:
                return {"type": "http.disconnect"}
            sent = True
            return {"type": "http.request", "body": b""}

        async def send(message: dict) -> None:
            if message["type"] == "http.response.start":
                out["status"] = message["status"]
            elif message["type"] == "http.response.body":
                out["body"] = out["body"] + message.get("body", b"")  # type: ignore[operator]

        await client.app(scope, receive, send)

    assert client.portal is not None
    client.portal.call(call)
    return int(out["status"]), out["body"]  # type: ignore[arg-type]


TRAVERSALS = (
    "/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
    "/static/..%2f..%2f..%2fetc%2fpasswd", "/static//etc/passwd", "/static/%2fetc%2fpasswd",
    "/static/../server/app.py", "/static/..%5c..%5cserver%5capp.py",
    "/study/static/..%2fapi.py", "/study/static/%2e%2e%2fapi.py", "/study/static//etc/passwd",
    "/api/demos/..%2f..%2fcatalog.sqlite3/file", "/api/demos/%2fetc%2fpasswd/file",
    "/api/demos/../../catalog.sqlite3", "/api/demos/1%2f..%2f..%2fcatalog.sqlite3/file",
    "/api/demos/-1/file", "/api/demos/1.0/file", "/api/demos/0x1/file",
    "/viser/../../etc/passwd", "/viser/%2e%2e/%2e%2e/etc/passwd",
)  # fmt: skip


@pytest.mark.parametrize("path", TRAVERSALS)
def test_path_traversal_is_refused(local: TestClient, path: str) -> None:
    status, body = _raw_get(local, path)
    assert status in (400, 404, 405, 422, 503), (path, status)
    assert b"root:" not in body and b"SQLite format" not in body and b"create_app" not in body


def test_delete_takes_ids_never_paths(local: TestClient, tmp_path: Path) -> None:
    data_dir = local.app.state.bm.settings.data_dir
    sentinel = Path(data_dir) / "sentinel.txt"
    sentinel.write_text("keep me")
    targets = ["..%2fsentinel.txt", "%2F" + str(sentinel).lstrip("/").replace("/", "%2F"),
               "sentinel.txt", "1;rm", "0", "-3", "9999999999999999999999"]  # fmt: skip
    for t in targets:
        r = local.delete(f"/api/demos/{t}")
        assert r.status_code in (404, 405, 422), (t, r.status_code)
        r = local.delete(f"/api/models/{t}")
        assert r.status_code in (404, 405, 422), (t, r.status_code)
    assert sentinel.read_text() == "keep me"
    assert (Path(data_dir) / "catalog.sqlite3").is_file()
    assert os.path.isdir(Path(data_dir) / "demos")


def test_settings_error_is_the_cli_error_type() -> None:
    assert issubclass(InsecureBindError, SettingsError)
