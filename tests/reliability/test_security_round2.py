"""Issue 12 (low items), against a real ``bimanual serve``: a query-string token never reaches
the log, and ``Host: testserver`` is only the in-process test client's."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from server.log_redaction import REDACTED, redact
from tests.reliability.conftest import TOKEN, ServeProcess


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory):
    """Loopback, no token set: uvicorn logs the query all the same (redaction does not depend
    on the token check; a token server only adds the 401 for the wrong guess)."""
    with ServeProcess(tmp_path_factory.mktemp("r2") / "data") as s:
        yield s


def test_query_token_is_never_logged(served: ServeProcess) -> None:
    import websockets.sync.client as wsc

    r = httpx.get(f"{served.url}/api/health?token={TOKEN}")
    assert r.status_code == 200
    ws_url = served.url.replace("http", "ws") + f"/ws/control?x=1&token={TOKEN}"
    with wsc.connect(ws_url) as ws:
        assert json.loads(ws.recv())["type"] == "hello"
    httpx.get(f"{served.url}/api/demos?token=wrong-{TOKEN}")  # a failed guess is not logged either
    log = Path(served.log_path).read_text(errors="replace")
    assert "/api/health?token=" + REDACTED in log, log[-2000:]
    assert "/ws/control?x=1&token=" + REDACTED in log, log[-2000:]
    assert TOKEN not in log


def test_testserver_host_is_refused_from_the_network(served: ServeProcess) -> None:
    auth: dict[str, str] = {}
    ok = httpx.get(f"{served.url}/api/health", headers=auth)
    assert ok.status_code == 200
    for extra in ({}, {"X-Forwarded-For": "testclient"}):
        r = httpx.get(f"{served.url}/api/health", headers={**auth, "Host": "testserver", **extra})
        assert r.status_code == 421 and "loopback" in r.json()["detail"], (extra, r.text)


def test_testserver_host_still_serves_the_test_client(client: TestClient) -> None:
    assert client.get("/api/health").status_code == 200  # Host: testserver, client testclient


def test_redact_masks_every_token_parameter() -> None:
    assert redact("GET /a?token=abc&b=1&TOKEN=def") == "GET /a?token=***&b=1&TOKEN=***"
    assert redact("/x?notatoken=1") == "/x?notatoken=1"
