"""``/docs`` works offline: Swagger UI and its assets come from this server, never a CDN."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient


def test_docs_reference_only_same_origin_assets(client: TestClient) -> None:
    r = client.get("/docs")
    assert r.status_code == 200 and "swagger-ui" in r.text
    assert "://" not in r.text.replace("window.location.origin", "")  # no absolute URL at all
    refs = re.findall(r'(?:src|href)="([^"]+)"', r.text)
    spec = re.findall(r"url: '([^']+)'", r.text)
    assert len(refs) >= 4 and spec == ["/docs/openapi.json"]
    for ref in refs + spec:
        assert ref.startswith("/") and not ref.startswith("//"), ref
        asset = client.get(ref)
        assert asset.status_code == 200, ref
        assert len(asset.content) > 100, ref
    assert client.get("/docs/oauth2-redirect").status_code == 200


def test_docs_spec_is_the_app_schema_for_swagger_ui_4(client: TestClient) -> None:
    real = client.get("/openapi.json").json()
    shown = client.get("/docs/openapi.json").json()
    assert real["openapi"].startswith("3.1") and shown["openapi"] == "3.0.3"
    assert shown["paths"] == real["paths"] and "/api/replay" in real["paths"]
    assert "/docs" not in real["paths"] and "/docs/openapi.json" not in real["paths"]
    assert client.get("/redoc").status_code == 404  # ReDoc only exists as a CDN page
