"""The study router on a small FastAPI app, through TestClient."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from server.study import tlx
from server.study.api import StudyWiring, get_study_store, install_study, router
from server.study.demo_stats import demo_stats
from server.study.store import StudyStore
from tests.study.conftest import make_app

BASE = "/api/studies"


@pytest.fixture
def client(store: StudyStore) -> TestClient:
    return TestClient(make_app(store))


def _create(client: TestClient, **kw) -> dict:
    body = {"name": "pilot", "trials_per_condition": 1, "seed": 2} | kw
    r = client.post(BASE, json=body)
    assert r.status_code == 201, r.text
    return r.json()


def test_create_study_and_participants(client: TestClient) -> None:
    s = _create(client)
    assert [c["label"] for c in s["conditions"]] == ["space_mouse/standard", "kinesthetic/standard"]
    assert client.get(BASE).json()[0]["name"] == "pilot"
    r = client.post(f"{BASE}/{s['id']}/participants", json={"code": "ann@lab.org"})
    assert r.status_code == 422
    assert r.json() == {
        "detail": "participant code must not contain an e-mail address (studies store "
        "pseudonymous data only)"
    }
    a = client.post(f"{BASE}/{s['id']}/participants", json={"code": "P01"}).json()
    b = client.post(f"{BASE}/{s['id']}/participants", json={"code": "P02"}).json()
    assert a["order_labels"] == ["space_mouse/standard", "kinesthetic/standard"]
    assert b["order_labels"] == ["kinesthetic/standard", "space_mouse/standard"]
    assert a["can_start_block"] and a["steps_total"] == 7
    r = client.post(f"{BASE}/{s['id']}/participants", json={"code": "P01"})
    assert (
        r.status_code == 409 and r.json()["detail"] == "participant 'P01' is already in this study"
    )
    assert client.get(f"{BASE}/999").status_code == 404
    assert client.post(BASE, json={"name": "pilot"}).json() == {
        "detail": "a study named 'pilot' already exists"
    }
    r = client.post(BASE, json={"name": "x", "conditions": [{"method": "joystick"}]})
    assert r.status_code == 422  # not a teaching method (schema)


def test_block_flow_and_tlx_validation(client: TestClient) -> None:
    sid = _create(client, weights_mode="per_condition")["id"]
    p = f"{BASE}/{sid}/participants/P01"
    client.post(f"{BASE}/{sid}/participants", json={"code": "P01"})
    assert client.get(f"{p}/view").json()["step"] == "waiting"
    r = client.post(f"{p}/demos", json={"demo_id": 4})
    assert r.status_code == 409
    assert r.json()["detail"] == (
        "cannot link a demonstration for participant 'P01': next step is waiting for the "
        "experimenter to start block 1"
    )
    assert client.post(f"{p}/blocks", json={}).json()["next"] == (
        "practice run (Space-Mouse, standard start), block 1"
    )
    view = client.get(f"{p}/view").json()
    assert view["step"] == "practice" and "not recorded" in view["instruction"]
    client.post(f"{p}/practice")
    r = client.post(f"{p}/demos", json={"demo_id": 3})
    assert r.status_code == 201 and r.json()["trial"] == 1 and r.json()["stats_computed"] is False
    assert client.delete(f"{p}/demos/3").json()["next"] == (
        "trial 1 of 1 (Space-Mouse, standard start), block 1"
    )
    assert client.delete(f"{p}/demos/3").status_code == 404
    assert client.post(f"{p}/demos", json={"demo_id": 4}).json()["trial"] == 1
    view = client.get(f"{p}/view").json()
    assert view["step"] == "tlx" and len(view["pairs"]) == 15
    perf = next(s for s in view["subscales"] if s["key"] == "performance")
    assert (perf["left"], perf["right"]) == ("Good", "Poor")
    comps = [{"left": a, "right": b, "winner": a} for a, b in view["pairs"]]
    ratings = dict.fromkeys(tlx.SUBSCALES, 40)

    r = client.post(
        f"{p}/tlx", json={"ratings": dict(ratings, temporal=None), "comparisons": comps}
    )
    assert r.status_code == 422
    assert r.json()["detail"] == "missing ratings for: temporal"
    r = client.post(f"{p}/tlx", json={"ratings": dict(ratings, mental=101), "comparisons": comps})
    assert r.json()["detail"] == "rating for mental must be between 0 and 100, got 101"
    r = client.post(f"{p}/tlx", json={"ratings": dict(ratings, mental=12), "comparisons": comps})
    assert r.json()["detail"] == (
        "rating for mental must be a multiple of 5 (21 marks from 0 to 100), got 12"
    )
    r = client.post(f"{p}/tlx", json={"ratings": ratings, "comparisons": comps[:14] + comps[:1]})
    a, b = view["pairs"][0]
    c, d = view["pairs"][14]
    assert r.json()["detail"] == (
        f"comparison 15: pair ({a}, {b}) appears more than once; unanswered pairs: ({c}, {d})"
    )
    assert client.get(f"{p}/view").json()["step"] == "tlx"  # nothing stored

    r = client.post(
        f"{p}/tlx", json={"ratings": ratings, "comparisons": comps, "started_at": 1.7e9}
    )
    assert r.status_code == 200
    res = r.json()
    assert res["weighted"] == 40.0 and res["raw"] == 40.0 and sum(res["weights"].values()) == 15
    r = client.post(f"{p}/tlx", json={"ratings": ratings, "comparisons": comps})
    assert r.status_code == 409
    assert client.get(f"{p}/view").json()["step"] == "waiting"


def test_demo_stats_loader_and_report_endpoints(tmp_path: Path) -> None:
    store = StudyStore(tmp_path / "catalog.sqlite3")
    app = make_app(store)
    t = np.linspace(0, 5, 251)
    path = np.column_stack([np.zeros_like(t), np.zeros_like(t), 0.3 - 0.04 * t])
    install_study(app, StudyWiring(store=store, demo_stats=lambda demo_id: demo_stats(path, t)))
    client = TestClient(app)
    sid = _create(client, conditions=[{"method": "kinesthetic"}], practice_per_method=False)["id"]
    p = f"{BASE}/{sid}/participants/P01"
    client.post(f"{BASE}/{sid}/participants", json={"code": "P01"})
    client.post(f"{p}/blocks", json={})
    r = client.post(f"{p}/demos", json={"demo_id": 12})
    assert r.json()["stats_computed"] is True
    summ = client.get(f"{BASE}/{sid}/summary").json()
    assert summ["n_participants"] == 1
    assert summ["metrics"]["duration_s"]["mean"]["kinesthetic"] == pytest.approx(5.0)
    assert summ["metrics"]["duration_s"]["mean"]["space_mouse"] is None
    png = client.get(f"{BASE}/{sid}/report/demos.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert client.get(f"{BASE}/{sid}/report/other.png").status_code == 422


def test_pages_and_openapi(client: TestClient) -> None:
    page = client.get("/study/")
    assert page.status_code == 200 and "experimenter.js" in page.text
    assert "http" not in page.text.replace('href="/study', "")  # no external resources
    part = client.get("/study/1/participant/P01")
    assert part.status_code == 200 and "participant.js" in part.text
    js = client.get("/study/static/participant.js")
    assert js.headers["content-type"].startswith("text/javascript")
    assert client.get("/study/static/secret.py").status_code == 404
    schema = client.get("/openapi.json").json()
    ratings = schema["components"]["schemas"]["RatingsIn"]["properties"]["mental"]
    assert (ratings["minimum"], ratings["maximum"], ratings["multipleOf"]) == (0, 100, 5)
    assert f"{BASE}/{{study_id}}/participants/{{code}}/tlx" in schema["paths"]


def test_unconfigured_store_and_override(store: StudyStore) -> None:
    app = FastAPI()
    app.include_router(router)
    r = TestClient(app).get(BASE)
    assert r.status_code == 500
    assert r.json()["detail"] == (
        "study store not configured: install_study(app, StudyWiring(store=...))"
    )
    app.dependency_overrides[get_study_store] = lambda: store
    assert TestClient(app).get(BASE).json() == []


def test_unknown_study_or_participant_is_404(client: TestClient) -> None:
    r = client.get(f"{BASE}/41/participants/P01")
    assert r.status_code == 404 and r.json() == {"detail": "no study with id 41"}
    r = client.post(f"{BASE}/41/participants/P01/tlx", json={"ratings": {}})
    assert r.status_code == 404
    sid = _create(client)["id"]
    r = client.get(f"{BASE}/{sid}/participants/P07/view")
    assert r.status_code == 404 and r.json() == {"detail": f"no participant 'P07' in study {sid}"}


def test_hostile_inputs_are_client_errors(client: TestClient) -> None:
    sid = _create(client, conditions=[{"method": "kinesthetic"}], practice_per_method=False)["id"]
    p = f"{BASE}/{sid}/participants/P01"
    client.post(f"{BASE}/{sid}/participants", json={"code": "P01"})
    client.post(f"{p}/blocks", json={})
    assert client.get(f"{BASE}/{2**70}").status_code == 422
    assert client.post(f"{p}/demos", json={"demo_id": 2**64}).status_code == 422
    client.post(f"{p}/demos", json={"demo_id": 1})
    huge = '{"comparisons": [], "started_at": 1e400}'
    r = client.post(f"{p}/weights", content=huge, headers={"content-type": "application/json"})
    detail = r.json()["detail"]
    assert r.status_code == 422 and detail.startswith("started_at must be a time stamp"), detail
    assert detail.endswith("got inf")
    body = '{"ratings": {"mental": ' + "9" * 400 + "}}"
    r = client.post(f"{p}/tlx", content=body, headers={"content-type": "application/json"})
    assert r.status_code in (409, 422)  # weights are due first; never a server error
