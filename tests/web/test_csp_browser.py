"""Issue 12 (low item): the Content-Security-Policy holds and breaks nothing in Chromium: the
page with its 3D view (viser in an iframe, through /viser/) and the Swagger UI at /docs."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.web.live import chromium_browser, running_app, wait_until

pytestmark = pytest.mark.browser
WATCH_CSP = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI}`));
"""


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data")) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def context(live) -> Iterator[object]:
    with chromium_browser() as b:
        ctx = b.new_context(viewport={"width": 1000, "height": 650})
        ctx.add_init_script(WATCH_CSP)  # in every frame, before its own scripts
        yield ctx
        ctx.close()


def test_page_and_3d_view_run_under_the_policy(context, live) -> None:
    base, _ = live
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    r = pg.goto(base + "/")
    assert "script-src 'self'" in r.headers["content-security-policy"]
    # polled with evaluate (CDP, not subject to the page's CSP); wait_for_function would eval
    wait_until(lambda: pg.evaluate("window.bimanual?.state.frames > 0"), 30, "telemetry")
    viewer = pg.locator("#viser").element_handle().content_frame()
    viewer.wait_for_url(lambda url: "/viser/" in url, timeout=15000)
    canvas = "[...document.querySelectorAll('canvas')].some(c => c.width > 100 && c.height > 100)"
    wait_until(lambda: viewer.evaluate(canvas), 60, "the 3D view's canvas")
    assert pg.evaluate("window.__csp") == []
    assert viewer.evaluate("window.__csp") == []
    assert errors == []
    # an injected inline script is refused on the page
    pg.evaluate(
        "() => { const s = document.createElement('script'); s.textContent = 'window.__pwned = 1';"
        " document.head.appendChild(s); }"
    )
    wait_until(lambda: pg.evaluate("window.__csp.length > 0"), 30, "the violation report")
    assert pg.evaluate("window.__pwned") is None
    pg.close()


def test_swagger_ui_runs_under_the_policy(context, live) -> None:
    base, _ = live
    pg = context.new_page()
    r = pg.goto(base + "/docs")
    assert "'sha256-" in r.headers["content-security-policy"]
    pg.wait_for_selector(".swagger-ui .opblock", timeout=30000)
    assert pg.evaluate("window.__csp") == []
    pg.close()
