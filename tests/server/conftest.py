"""One app + session per test module (a World is heavy-ish); single-arm scene, no 3D view."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession

from server.app import create_app
from server.settings import ServerSettings


def make_client(data_dir: Path, **overrides: object) -> TestClient:
    options: dict[str, object] = {"scene": "single", "ui": False, **overrides}
    settings = ServerSettings(data_dir=data_dir, **options)  # type: ignore[arg-type]
    return TestClient(create_app(settings))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("data")) as c:
        yield c


def receive_json(ws: WebSocketTestSession) -> dict:
    return json.loads(ws.receive_text())


def receive_until(
    ws: WebSocketTestSession, pred: Callable[[dict], bool], *, limit: int = 500
) -> dict:
    """First message satisfying ``pred`` within ``limit`` messages."""
    for _ in range(limit):
        msg = receive_json(ws)
        if pred(msg):
            return msg
    raise AssertionError(f"no matching message within {limit}")


def wait_for(pred: Callable[[], bool], timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.02)
