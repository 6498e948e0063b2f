"""A websocket handler that fails with an OSError (uvicorn raises ``ClientDisconnected``, an
OSError, when the page goes away mid-send) or an SQLite error is closed with 1011 and logged;
the app's HTTP error handlers never treat the socket as a request (they did: AttributeError)."""

from __future__ import annotations

import logging
import sqlite3

import pytest
from fastapi import FastAPI, WebSocket
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from server.storage import install_storage_errors


def _app() -> FastAPI:
    app = FastAPI()
    install_storage_errors(app)

    @app.websocket("/after-accept/{kind}")
    async def after_accept(ws: WebSocket, kind: str) -> None:
        await ws.accept()
        await ws.send_text("hello")
        raise {
            "os": OSError("peer gone"),
            "db": sqlite3.OperationalError("locked"),
        }[kind]

    @app.websocket("/before-accept")
    async def before_accept(ws: WebSocket) -> None:
        raise OSError("no upstream")

    @app.get("/http")
    async def http() -> None:
        raise OSError("disk gone")

    return app


@pytest.mark.parametrize(("kind", "name"), [("os", "OSError"), ("db", "OperationalError")])
def test_failed_socket_is_closed_with_1011_and_logged(
    kind: str, name: str, caplog: pytest.LogCaptureFixture
) -> None:
    client = TestClient(_app())
    with (
        caplog.at_level(logging.WARNING, logger="server.storage"),
        client.websocket_connect(f"/after-accept/{kind}") as ws,
    ):
        assert ws.receive_text() == "hello"
        with pytest.raises(WebSocketDisconnect) as info:
            ws.receive_text()
    assert info.value.code == 1011
    assert info.value.reason == name
    assert f"websocket /after-accept/{kind} ended by {name}" in caplog.text


def test_socket_failing_before_accept_is_refused() -> None:
    client = TestClient(_app())
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/before-accept"):
        pass
    assert info.value.code == 1011


def test_http_storage_error_still_answers_json_500() -> None:
    resp = TestClient(_app(), raise_server_exceptions=False).get("/http")
    assert resp.status_code == 500
    assert resp.json() == {"detail": "file error in the data folder: OSError: disk gone"}
