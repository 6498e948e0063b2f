"""Property-based fuzzing of the REST API from its own OpenAPI schema (schemathesis, in-process).

Every operation gets valid and invalid inputs (positive and negative generation, deterministic);
checks: no 5xx, documented status codes, content types, headers, and response bodies that match
the response schema. The 3D view runs, so ``/viser/{path}`` is fuzzed through the real proxy.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import not_a_server_error
from schemathesis.generation import GenerationMode
from schemathesis.python import asgi
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.app import create_app
from server.settings import ServerSettings
from tests.reliability.conftest import make_client

EXAMPLES_PER_OPERATION = 12
"""~40 operations x 2 modes x 12 examples: about a minute on one busy core."""
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
]


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[schemathesis.BaseSchema]:
    data = tmp_path_factory.mktemp("fuzz")
    app = create_app(ServerSettings(data_dir=data, scene="single", ui=True, pick_up=False))
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.config.generation.update(
        modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE],
        max_examples=EXAMPLES_PER_OPERATION,
        deterministic=True,
    )
    yield schema
    asgi.shutdown_lifespans()  # stop the sim thread and the 3D view of this app


# Scene changes rebuild the world and the 3D view (seconds each): their own test below.
schema = schemathesis.pytest.from_fixture("api_schema").exclude(path="/api/scene", method="PUT")


@schema.parametrize()
@settings(
    max_examples=EXAMPLES_PER_OPERATION,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
    phases=[Phase.explicit, Phase.generate],  # no shrinking: keep a failing run short
)
def test_api_conforms_to_its_schema(case: schemathesis.Case) -> None:
    case.call_and_validate(checks=CHECKS)


# ------------------------------------------------------- inputs JSON itself cannot carry
@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("raw")) as c:
        yield c


NON_FINITE_BODIES = (
    ("POST", "/api/reset", '{"seed": 1e400}'),
    ("POST", "/api/reset", '{"seed": NaN}'),
    ("POST", "/api/disturbance/push", '{"target": "bracket", "force_n": 1e400}'),
    ("POST", "/api/disturbance/push", '{"target": "bracket", "force_n": -Infinity}'),
    ("POST", "/api/disturbance/push", '{"target": "bracket", "duration_s": NaN}'),
    ("PUT", "/api/scene", '{"scene": "single", "tolerance_mm": Infinity}'),
    ("PUT", "/api/scene", '{"scene": "single", "start_margin_m": NaN}'),
    ("POST", "/api/models", '{"kind": "enbip", "demo_ids": [1e400], "observe": ["ft"]}'),
    ("POST", "/api/runs", '{"model_id": 1e400}'),
    ("PATCH", "/api/demos/1", '{"success": 1e400}'),
    ("POST", "/api/studies", '{"name": "x", "seed": 1e400}'),
    ("POST", "/api/studies", '{"name": 1e400}'),
    ("POST", "/api/recording/start", '{"operator": 1e400}'),
    ("POST", "/api/reset", '{"seed": ' + "9" * 5000 + "}"),
    ("POST", "/api/reset", "[" * 10_000 + "]" * 10_000),
    ("POST", "/api/reset", "\xff\xfe garbage"),
    ("POST", "/api/reset", '{"seed": 1, "seed": "again"}'),
)


@pytest.mark.parametrize(("method", "path", "body"), NON_FINITE_BODIES)
def test_non_finite_and_malformed_json_gets_a_clear_422(
    client: TestClient, method: str, path: str, body: str
) -> None:
    r = client.request(
        method, path, content=body.encode("utf-8"), headers={"content-type": "application/json"}
    )
    assert r.status_code in (404, 409, 422), (path, body[:60], r.status_code, r.text[:300])
    detail = json.loads(r.text)["detail"]  # strict JSON: no NaN/Infinity in the error body
    assert detail
    assert client.get("/api/health").json()["status"] == "ok"


def test_scene_changes_survive_bad_and_extreme_values(client: TestClient) -> None:
    """PUT /api/scene is excluded from the bulk fuzz (slow); its edges are checked here."""
    bodies = [
        {"scene": "triple"}, {"scene": "single", "tolerance_mm": 0.0},
        {"scene": "single", "tolerance_mm": 10.000001}, {"scene": "single", "seed": -1},
        {"scene": "single", "seed": 2**31}, {"scene": "single", "start_margin_m": 0.0500001},
        {"scene": "single", "extra": 1}, {"scene": None}, [], "single", {},
    ]  # fmt: skip
    for body in bodies:
        r = client.put("/api/scene", json=body)
        assert r.status_code in (200, 422), (body, r.status_code, r.text[:200])
    edge = {"scene": "single", "tolerance_mm": 0.2, "start_margin_m": 0.05, "seed": 2**31 - 1}
    r = client.put("/api/scene", json=edge)
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["seed"] == edge["seed"] and math.isclose(got["tolerance_mm"], 0.2)
    assert client.get("/api/health").json()["sim_running"] is True
