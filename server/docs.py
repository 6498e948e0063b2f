"""Offline API docs: Swagger UI served from the ``swagger-ui-bundle`` wheel, never from a CDN.

``install_docs(app)`` mounts the bundle's assets under ``/docs-assets`` and serves ``/docs`` and
its OAuth2 redirect page. Build the app with ``docs_url=None, redoc_url=None`` (ReDoc is CDN-only,
so it is not offered).
"""

from __future__ import annotations

import logging
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from server.csp import with_script_hashes
from server.errors import ServerError

log = logging.getLogger(__name__)
DOCS_URL = "/docs"
ASSETS_URL = "/docs-assets"
SPEC_URL = "/docs/openapi.json"
SWAGGER_UI_SPEC_VERSION = "3.0.3"
"""The packaged Swagger UI (4.15) refuses ``openapi: 3.1.x``; the docs page reads the app's
schema relabelled 3.0.3 (it renders the 3.1 keywords it does not know as plain schema). The real
schema stays at ``/openapi.json``."""
ASSET_FILES: tuple[str, ...] = (
    "swagger-ui-bundle.js",
    "swagger-ui-standalone-preset.js",
    "swagger-ui.css",
    "favicon-32x32.png",
)


class SwaggerAssetsMissingError(ServerError, RuntimeError):
    """The ``swagger-ui-bundle`` package or one of its asset files is not installed."""


def swagger_assets_dir() -> Path:
    """Folder of the packaged Swagger UI assets; raises `SwaggerAssetsMissingError`."""
    import swagger_ui_bundle  # a dependency: always installed; its files may still be missing

    folder = Path(swagger_ui_bundle.swagger_ui_path)
    missing = [name for name in ASSET_FILES if not (folder / name).is_file()]
    if missing:
        raise SwaggerAssetsMissingError(f"swagger-ui-bundle at {folder} lacks {missing}")
    return folder


def install_docs(app: FastAPI) -> None:
    """Serve ``/docs`` from local assets; without them ``/docs`` says what is missing (503)."""
    oauth_url = f"{DOCS_URL}/oauth2-redirect"
    try:
        folder = swagger_assets_dir()
    except SwaggerAssetsMissingError as exc:
        log.warning("API docs disabled: %s", exc)
        message = str(exc)

        @app.get(DOCS_URL, include_in_schema=False)
        def docs_missing() -> Response:
            return Response(f"API docs unavailable: {message}", status_code=503)

        return
    app.mount(ASSETS_URL, StaticFiles(directory=folder), name="docs-assets")

    @app.get(SPEC_URL, include_in_schema=False)
    def docs_spec() -> JSONResponse:
        return JSONResponse({**app.openapi(), "openapi": SWAGGER_UI_SPEC_VERSION})

    @app.get(DOCS_URL, include_in_schema=False)
    def docs() -> HTMLResponse:
        js_url = f"{ASSETS_URL}/swagger-ui-bundle.js"
        page = get_swagger_ui_html(
            openapi_url=SPEC_URL,
            title=f"{app.title} – API docs",
            swagger_js_url=js_url,
            swagger_css_url=f"{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS_URL}/favicon-32x32.png",
            oauth2_redirect_url=oauth_url,
        )
        html = _with_standalone_preset(bytes(page.body).decode(), js_url)
        return HTMLResponse(html, headers={"Content-Security-Policy": with_script_hashes(html)})

    @app.get(oauth_url, include_in_schema=False)
    def oauth2_redirect() -> HTMLResponse:
        html = bytes(get_swagger_ui_oauth2_redirect_html().body).decode()
        return HTMLResponse(html, headers={"Content-Security-Policy": with_script_hashes(html)})


def _with_standalone_preset(html: str, js_url: str) -> str:
    """FastAPI's page uses ``SwaggerUIBundle.SwaggerUIStandalonePreset``, which Swagger UI 5
    bundles but the packaged 4.x does not: load the preset file and attach it."""
    tag = f'<script src="{js_url}"></script>'
    if tag not in html:
        raise SwaggerAssetsMissingError(f"unexpected Swagger UI page: no {tag}")
    preset = (
        f'<script src="{ASSETS_URL}/swagger-ui-standalone-preset.js"></script>\n'
        "<script>SwaggerUIBundle.SwaggerUIStandalonePreset ??= SwaggerUIStandalonePreset;</script>"
    )
    return html.replace(tag, f"{tag}\n{preset}", 1)
