"""Issue 12 (low items): study forms refuse coerced types and implausible time stamps, and
store nothing when they do."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.study import tlx
from server.study.store import StudyStore
from server.study.timestamps import EARLIEST_S, ImplausibleTimestampError, check_form
from tests.study.conftest import make_app

BASE = "/api/studies"
T0 = 1.7e9  # a plausible "form shown" stamp [s since epoch]


@pytest.fixture
def tlx_step(store: StudyStore) -> tuple[TestClient, str, list[dict]]:
    """A participant whose next step is the per-condition TLX form (weights included)."""
    client = TestClient(make_app(store))
    body = {"name": "pilot", "trials_per_condition": 1, "seed": 2, "weights_mode": "per_condition"}
    sid = client.post(BASE, json=body).json()["id"]
    p = f"{BASE}/{sid}/participants/P01"
    client.post(f"{BASE}/{sid}/participants", json={"code": "P01"})
    client.post(f"{p}/blocks", json={})
    client.post(f"{p}/practice")
    assert client.post(f"{p}/demos", json={"demo_id": 4}).status_code == 201
    view = client.get(f"{p}/view").json()
    assert view["step"] == "tlx"
    comps = [{"left": a, "right": b, "winner": a} for a, b in view["pairs"]]
    return client, p, comps


@pytest.mark.parametrize("bad", ["50", False, True, [50]])
def test_ratings_are_not_coerced(tlx_step, bad: object) -> None:
    client, p, comps = tlx_step
    ratings = dict(dict.fromkeys(tlx.SUBSCALES, 40), mental=bad)
    r = client.post(f"{p}/tlx", json={"ratings": ratings, "comparisons": comps})
    assert r.status_code == 422, r.text
    assert client.get(f"{p}/view").json()["step"] == "tlx"  # nothing stored


@pytest.mark.parametrize(
    ("started", "answered", "what"),
    [
        (-5.0, None, "started_at"),
        (1e308, None, "started_at"),
        (0.0, None, "started_at"),
        (T0, -5.0, "answered_at"),
        (T0, 1e308, "answered_at"),
        (T0, T0 - 60.0, "before the form was shown"),
    ],
)
def test_implausible_time_stamps_are_refused(tlx_step, started, answered, what) -> None:
    client, p, comps = tlx_step
    comps = [dict(c, answered_at=answered if i == 3 else T0 + 1) for i, c in enumerate(comps)]
    ratings = dict.fromkeys(tlx.SUBSCALES, 40)
    r = client.post(
        f"{p}/tlx", json={"ratings": ratings, "comparisons": comps, "started_at": started}
    )
    assert r.status_code == 422, r.text
    assert what in r.json()["detail"]
    assert client.get(f"{p}/view").json()["step"] == "tlx"  # nothing stored
    ok = [dict(c, answered_at=T0 + 1) for c in comps]
    r = client.post(f"{p}/tlx", json={"ratings": ratings, "comparisons": ok, "started_at": T0})
    assert r.status_code == 200, r.text


def test_the_plausible_window() -> None:
    now = 1.8e9
    check_form(EARLIEST_S, [EARLIEST_S, None, now], now_s=now)
    with pytest.raises(ImplausibleTimestampError, match="comparison 2"):
        check_form(None, [now, now + 2 * 86_400], now_s=now)
    with pytest.raises(ImplausibleTimestampError, match="started_at"):
        check_form(float("nan"), [], now_s=now)
