"""One app + session per test module (a World is heavy-ish); single-arm scene, no 3D view."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import ServerSettings
from tests.wshelpers import receive_json, receive_until, wait_for  # noqa: F401 (re-exported)


def make_client(data_dir: Path, **overrides: object) -> TestClient:
    options: dict[str, object] = {"scene": "single", "ui": False, "spacemouse": "off", **overrides}
    settings = ServerSettings(data_dir=data_dir, **options)  # type: ignore[arg-type]
    return TestClient(create_app(settings))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("data")) as c:
        yield c
