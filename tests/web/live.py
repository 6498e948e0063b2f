"""Helpers for browser tests: the real app on a free loopback port, and headless Chromium."""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from unittest import mock

import pytest

CHROMIUM = Path(os.environ.get("BIMANUAL_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


FUNCTIONAL = {"bypass_csp": True}
"""Browser-context options of the functional browser tests: Playwright's ``wait_for_function``
compiles its predicate with ``eval``, which the page's Content-Security-Policy forbids, so these
tests bypass it; ``tests/web/test_csp_browser.py`` checks the pages under the policy."""


_GPU_JS = Path(__file__).resolve().parents[2] / "web" / "static" / "gpu.js"
VIEW3D_KEY = re.search(r'const STORE_KEY = "([^"]+)"', _GPU_JS.read_text()).group(1)  # type: ignore[union-attr]
"""The page's localStorage key of the 3D view's quality, read from ``web/static/gpu.js``."""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def running_app(data_dir: Path, **settings: Any) -> Iterator[tuple[str, object]]:
    """Start ``server.app.create_app`` under uvicorn in a thread; yield (base URL, app)."""
    import uvicorn

    from server.app import create_app
    from server.settings import ServerSettings

    port = free_port()
    opts: dict[str, Any] = {"scene": "single", "data_dir": data_dir, "spacemouse": "off"}
    opts.update(settings)
    with mock.patch("viser._client_autobuild.ensure_client_is_built"):
        app = create_app(ServerSettings(host="127.0.0.1", port=port, **opts))
        config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", ws="auto")
        server = uvicorn.Server(config)
        thread = threading.Thread(target=server.run, name="uvicorn-test", daemon=True)
        thread.start()
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60.0
        while True:
            try:
                with urllib.request.urlopen(base + "/api/health", timeout=2) as resp:
                    if resp.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline or not thread.is_alive():
                server.should_exit = True
                thread.join(timeout=10)
                raise RuntimeError(f"the app did not come up on {base}")
            time.sleep(0.1)
        try:
            yield base, app
        finally:
            server.should_exit = True
            thread.join(timeout=20)


@contextlib.contextmanager
def chromium_browser() -> Iterator[object]:
    """Debian's chromium driven by Playwright; FAILS (never skips) when it is missing."""
    if not CHROMIUM.exists():
        pytest.fail(
            f"browser tests need Chromium at {CHROMIUM} (apt-get install chromium, "
            "or set BIMANUAL_CHROMIUM); `playwright install` cannot download here",
            pytrace=False,
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
        try:
            yield browser
        finally:
            browser.close()


def wait_until(pred: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``pred`` every 50 ms; AssertionError naming ``what`` after ``timeout`` [s]."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@contextlib.contextmanager
def app_page(
    browser: object, base: str, *, height: int = 700, view3d: str | None = "low"
) -> Iterator[object]:
    """The app's page in a fresh context, loaded and live; fails on uncaught page errors.

    ``view3d``: the 3D view's quality the page starts with (as if chosen on an earlier visit;
    None: the page's own default, low with software WebGL as here). Tests of the page's
    controls start it at "low" either way: full-rate software WebGL draws on the page's thread
    and takes a core from the server under test (clicks took 20-60 s, issue 11)."""
    ctx = browser.new_context(  # type: ignore[attr-defined]
        viewport={"width": 1100, "height": height}, **FUNCTIONAL
    )
    if view3d is not None:  # only before the first choice: a test's own choice then persists
        ctx.add_init_script(
            f"if (!localStorage.getItem({VIEW3D_KEY!r})) "
            f"localStorage.setItem({VIEW3D_KEY!r}, {view3d!r});"
        )
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(base + "/")
    pg.wait_for_function("window.bimanual && window.bimanual.state.frames > 0", timeout=30000)
    yield pg
    ctx.close()
    assert errors == [], f"uncaught page errors: {errors}"


SHOTS = Path(os.environ.get("BIMANUAL_SCREENSHOTS", tempfile.gettempdir())) / "bimanual-web-shots"
"""Where browser tests save screenshots for a human to look at (outside the source tree unless
``BIMANUAL_SCREENSHOTS`` says otherwise)."""


def screenshot(pg: Any, name: str, selector: str | None = None) -> Path:
    """Save the page (or the element ``selector``) as ``SHOTS/name.png``; returns the path.

    Generous timeout: with software WebGL one page frame can take seconds on a busy machine."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    path = SHOTS / f"{name}.png"
    (pg if selector is None else pg.locator(selector)).screenshot(path=str(path), timeout=120000)
    return path


def session_of(live: tuple[str, Any]) -> Any:
    """The running app's session (``live`` is a (base URL, app) fixture value)."""
    return live[1].state.bm.session


def get_json(base: str, path: str) -> Any:
    """GET ``base + path`` and decode its JSON body."""
    with urllib.request.urlopen(base + path, timeout=10) as resp:
        return json.loads(resp.read())


def claim_seat(pg: Any) -> None:
    """Take the driver seat from the page (the Claim button) unless it already holds it."""
    if not pg.evaluate("window.bimanual.state.you"):
        pg.click("#claim")
    pg.wait_for_function("window.bimanual.state.you === true", timeout=10000)
