"""The page's polling reads (``server.hot_reads``, ``server.listings``): no thread-pool hop, the
catalogue read once per change and never stale, the same JSON as the routes' response models, and
every guard (token, Host, CSP, security headers) still in front of them."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import anyio.to_thread
import pytest
from fastapi.testclient import TestClient
from pydantic import TypeAdapter

from bench.rest_burst import READ_PATHS
from server import schemas as s
from server.state import AppState
from tests.reliability.conftest import TOKEN, make_client

MODELS: dict[str, TypeAdapter[Any]] = {
    "/api/health": TypeAdapter(s.Health),
    "/api/scene": TypeAdapter(s.Scene),
    "/api/disturbance": TypeAdapter(s.Disturbances),
    "/api/demos": TypeAdapter(list[s.Demo]),
    "/api/runs": TypeAdapter(list[s.Run]),
    "/api/models": TypeAdapter(list[s.Model]),
}


@pytest.fixture()
def client(tmp_path: Path) -> Iterator[TestClient]:
    with make_client(tmp_path / "data") as c:
        yield c


def _state(client: TestClient) -> AppState:
    st = client.app.state.bm  # type: ignore[attr-defined]
    assert isinstance(st, AppState)
    return st


def _add_demo(st: AppState, operator: str | None) -> int:
    record = st.catalog.add_demo(
        operator=operator,
        scene="single",
        tolerance_mm=None,
        mode="space_mouse",
        n_samples=10,
        duration_s=1.5,
        success=False,
    )
    return record.id


def test_polling_reads_take_no_thread(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """Before: the catalogue lists were sync routes, each read a hop (three, with the sync
    dependency and the response validation) through the 40-thread pool."""
    hops: list[Callable[..., object]] = []
    real = anyio.to_thread.run_sync

    async def counting(func: Callable[..., object], *args: object, **kw: Any) -> object:
        hops.append(func)
        return await real(func, *args, **kw)

    for path in READ_PATHS:  # the lists are read (on a thread) once
        assert client.get(path).status_code == 200
    monkeypatch.setattr(anyio.to_thread, "run_sync", counting)
    for path in itertools.islice(itertools.cycle(READ_PATHS), 60):
        assert client.get(path).status_code == 200
    assert hops == [], f"{len(hops)} thread-pool hops for 60 polling reads"


def test_lists_follow_every_catalogue_write(client: TestClient) -> None:
    st = _state(client)
    assert client.get("/api/demos").json() == []
    first = _add_demo(st, "ann")
    assert [d["id"] for d in client.get("/api/demos").json()] == [first]
    reads = st.listings.reads
    for _ in range(20):  # served from the cache: no catalogue read
        assert [d["operator"] for d in client.get("/api/demos").json()] == ["ann"]
    assert st.listings.reads == reads
    st.catalog.set_demo_success(first, True)
    assert client.get("/api/demos").json()[0]["success"] is True  # never the cached list
    second = _add_demo(st, "bob")
    st.catalog.forget_demo(first)
    assert [d["id"] for d in client.get("/api/demos").json()] == [second]
    assert st.listings.reads == reads + 2  # once per change that was asked for


def test_hot_reads_are_what_the_response_models_send(client: TestClient) -> None:
    st = _state(client)
    _add_demo(st, None)  # null fields too
    for path, model in MODELS.items():
        r = client.get(path)
        assert r.status_code == 200 and r.headers["content-type"] == "application/json", path
        body = r.json()
        # validation changes nothing: no coercion, no missing or extra field
        assert model.dump_python(model.validate_python(body), mode="json") == body, path
        assert int(r.headers["content-length"]) == len(r.content)


def test_hot_reads_keep_every_guard(tmp_path: Path) -> None:
    with make_client(tmp_path / "data", token=TOKEN) as c:
        for path in READ_PATHS:
            assert c.get(path).status_code == 401, path  # token still required
            assert c.get(path, headers={"host": "evil.example"}).status_code == 421, path
            r = c.get(path, headers={"authorization": f"Bearer {TOKEN}"})
            assert r.status_code == 200, path
            assert "script-src 'self'" in r.headers["content-security-policy"], path
            assert r.headers["x-content-type-options"] == "nosniff", path
