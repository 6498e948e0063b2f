"""Request bodies are bounded (issue 12, item 8): a body over the limit is answered 413 JSON
before it is read into memory, whether it declares its length or streams it in chunks."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from server.settings import ServerSettings
from tests.reliability.conftest import make_client

LIMIT = ServerSettings().max_body_bytes
JSON = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("body")) as c:
        yield c


def _too_large(r) -> None:
    assert r.status_code == 413, (r.status_code, r.text[:200])
    assert r.headers["content-type"].startswith("application/json")
    assert str(LIMIT) in r.json()["detail"]


def test_declared_oversized_body_is_413(client: TestClient) -> None:
    body = b"{" + b" " * (LIMIT + 10) + b"}"
    _too_large(client.post("/api/reset", content=body, headers=JSON))


def test_streamed_oversized_body_is_413(client: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(LIMIT // 65536 + 2):
            yield b" " * 65536

    _too_large(client.post("/api/reset", content=chunks(), headers=JSON))


def test_normal_bodies_pass(client: TestClient) -> None:
    assert client.post("/api/reset", json={"seed": 3}).status_code == 200
    assert LIMIT >= 64 * 1024  # room for every real payload (study forms, scene, commands)
