"""The /viser/ reverse proxy relays viser's HTML and its websocket (subprotocol included)."""

from __future__ import annotations

from collections.abc import Iterator
from unittest import mock

import msgspec
import pytest
import viser
import zstandard
from fastapi import FastAPI
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from server.proxy import viser_proxy_router


def decode_viser(raw: bytes) -> dict:
    """viser's wire format: two little-endian u64 sizes, zstd-compressed msgpack, binary tail."""
    size = int.from_bytes(raw[:8], "little")
    compressed = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], max_output_size=size)
    return msgspec.msgpack.decode(inner)


@pytest.fixture(scope="module")
def viser_server() -> Iterator[viser.ViserServer]:
    with mock.patch("viser._client_autobuild.ensure_client_is_built"):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    server.scene.add_frame("/proxy_probe")
    yield server
    server.stop()


@pytest.fixture(scope="module")
def client(viser_server: viser.ViserServer) -> Iterator[TestClient]:
    app = FastAPI()
    app.include_router(viser_proxy_router(viser_server.get_port))
    with TestClient(app) as c:
        yield c


def test_html_is_relayed(client: TestClient) -> None:
    r = client.get("/viser/")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert "<html" in r.text.lower()
    assert len(r.content) > 10_000  # the packaged, built client, not an error page


def test_bare_prefix_redirects(client: TestClient) -> None:
    r = client.get("/viser", follow_redirects=False)
    assert r.status_code == 307
    assert r.headers["location"] == "/viser/"


def test_missing_file_is_404(client: TestClient) -> None:
    assert client.get("/viser/no-such-file.js").status_code == 404


@pytest.mark.parametrize("path", ["/viser", "/viser/"])
def test_websocket_relays_first_message(client: TestClient, path: str) -> None:
    protocol = f"viser-v{viser.__version__}"
    with client.websocket_connect(path, subprotocols=[protocol]) as ws:
        assert ws.accepted_subprotocol == protocol
        first = decode_viser(ws.receive_bytes())
    types = [m.get("type") for m in first["messages"]]
    assert types  # viser opens with a non-empty batch of typed messages
    # the scene node added on the server reaches the proxied client
    names = [m.get("name") for m in first["messages"]]
    for _ in range(20):
        if "/proxy_probe" in names:
            break
        names += [m.get("name") for m in decode_viser(ws.receive_bytes())["messages"]]
    assert "/proxy_probe" in names


def test_websocket_version_mismatch_is_relayed(client: TestClient) -> None:
    with (
        client.websocket_connect("/viser/", subprotocols=["viser-v0.0.0"]) as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_bytes()
    assert exc.value.code in (1002, 1011)


def test_proxy_without_viser_is_503() -> None:
    app = FastAPI()
    app.include_router(viser_proxy_router(lambda: None))
    with TestClient(app) as c:
        assert c.get("/viser/").status_code == 503
