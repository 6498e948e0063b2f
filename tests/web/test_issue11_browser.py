"""Issue 11 regressions where the bug shows in the page: the real app (no 3D view, to spare the
two cores) and headless Chromium. Tests run in file order on one page."""

from __future__ import annotations

import time
import urllib.request
from collections.abc import Iterator

import pytest

from tests.web.live import FUNCTIONAL, claim_seat, running_app, session_of
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data"), ui=False) as (base, app):
        yield base, app


def _open(browser, base: str, path: str = "/"):
    ctx = browser.new_context(viewport={"width": 1100, "height": 700}, **FUNCTIONAL)
    pg = ctx.new_page()
    pg.goto(base + path)
    if path == "/":
        pg.wait_for_function("window.bimanual && window.bimanual.state.frames > 0", timeout=30000)
    return ctx, pg


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    base, _ = live
    for _ in range(2):  # two short demos, both not ok (nothing was inserted)
        _post(base, "/api/recording/start")
        time.sleep(0.3)
        _post(base, "/api/recording/stop")
    ctx, pg = _open(browser, base)
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    yield pg
    ctx.close()
    assert errors == [], f"uncaught page errors: {errors}"


def _post(base: str, path: str) -> None:
    req = urllib.request.Request(base + path, data=b"{}", method="POST")
    req.add_header("Content-Type", "application/json")
    urllib.request.urlopen(req, timeout=10).close()


def _toasts(pg) -> str:
    return pg.locator("#toasts").inner_text()


def test_learn_picker_follows_ok_marks(page) -> None:
    """Bug 4: ticking ok on the Record tab left the Learn tab's demo picker as it was."""
    page.evaluate("window.bimanual.showTab('learn')")
    picks = page.locator("#demoPick input")
    page.wait_for_function("document.querySelectorAll('#demoPick input').length === 2")
    assert [picks.nth(i).is_checked() for i in range(2)] == [False, False]
    page.evaluate("window.bimanual.showTab('record')")
    row = page.locator("#demoTable tbody tr").first
    row.locator("input[data-ok]").check()
    first = row.get_attribute("data-id")
    page.wait_for_function(
        f"document.querySelector('#demoPick input[value=\"{first}\"]').checked === true",
        timeout=5000,
    )
    row.locator("input[data-ok]").uncheck()
    page.wait_for_function(
        f"document.querySelector('#demoPick input[value=\"{first}\"]').checked === false",
        timeout=5000,
    )


def test_release_and_grasp_from_the_teleop_tab_and_key_g(page, live) -> None:
    """Bug 3: no gripper control, so teleop demos could never end released (success)."""
    session = session_of(live)
    page.evaluate("window.bimanual.showTab('teleop')")
    assert page.locator("#grip").is_disabled()  # not the driver yet
    claim_seat(page)
    page.wait_for_function("!document.getElementById('grip').disabled", timeout=5000)
    assert page.locator("#grip").inner_text() == "Release grippers (G)"
    page.click("#grip")
    _wait(lambda: not session.latest().grasped, 30, "the grippers to open")
    page.wait_for_function("document.getElementById('grip').textContent === 'Grasp (G)'")
    page.wait_for_function("document.getElementById('gripState').textContent === 'released'")
    # let go in mid-air, the bracket fell to the table: key G refuses to grasp it there
    _wait(lambda: session.latest().bracket[2] < 0.01, 30, "the released bracket to fall")
    page.locator("h1").click()  # focus the page, not a field
    page.keyboard.press("g")
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('from their grasp on the bracket')",
        timeout=5000,
    )
    assert not session.latest().grasped
    page.click("#reset")  # picks it up again
    _wait(lambda: session.latest().grasped, 30, "the reset to pick the bracket up")
    page.wait_for_function("document.getElementById('gripState').textContent === 'held'")


def test_push_limit_error_names_the_field(page) -> None:
    """Bug 14: "Input should be less than or equal to 50" did not say which input."""
    page.evaluate("window.bimanual.showTab('monitor')")
    page.fill("#pushForm input[name=force_n]", "60")
    page.click("button[data-push=bracket]")
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('force_n: Input should be')",
        timeout=5000,
    )
    page.fill("#pushForm input[name=force_n]", "20")


def test_closing_the_page_while_recording_stops_and_saves(page, browser, live) -> None:
    """Bug 8: the server kept recording for 936 s after the driver's page was closed."""
    base, _ = live
    session = session_of(live)
    page.click("#claim")  # give the seat up for the second page
    page.wait_for_function("window.bimanual.state.you === false", timeout=5000)
    ctx, other = _open(browser, base)
    claim_seat(other)
    other.evaluate("window.bimanual.showTab('record')")
    other.click("#recStart")
    _wait(lambda: session.latest().recording, 30, "the recording to start")
    time.sleep(0.5)
    ctx.close()  # the driver leaves mid-recording
    _wait(lambda: not session.latest().recording, 30, "the recording to stop")
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('saved as demo')", timeout=10000
    )
    assert "left the driver seat" in _toasts(page)
    page.evaluate("window.bimanual.showTab('record')")
    page.wait_for_function("document.querySelectorAll('#demoTable tbody tr').length === 3")


def test_study_pages_have_a_favicon(browser, live) -> None:
    """Bug 14: the study pages' favicon request was a 404."""
    base, _ = live
    ctx = browser.new_context(**FUNCTIONAL)
    pg = ctx.new_page()
    missing: list[str] = []
    pg.on("response", lambda r: missing.append(r.url) if r.status == 404 else None)
    for path in ("/study/", "/"):
        pg.goto(base + path, wait_until="load")
        # Not "networkidle": the main page polls its API for as long as it is open.
        href = pg.evaluate("document.querySelector('link[rel=icon]')?.href ?? null")
        assert href == base + "/static/favicon.svg", path
        assert ctx.request.get(href).status == 200, path
    ctx.close()
    assert missing == []


def test_run_after_the_bracket_was_let_go_says_press_reset(page, live) -> None:
    """Bug 6: Run again after a successful run (grippers open) stored "success, 0.012 s"."""
    import json

    base, app = live
    ids = [d.id for d in app.state.bm.catalog.list_demos()][:2]
    body = json.dumps({"kind": "promp", "demo_ids": ids, "observe": ["joints"]}).encode()
    req = urllib.request.Request(base + "/api/models", data=body, method="POST")
    req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=10) as resp:
        job = json.loads(resp.read())["job_id"]

    def job_status() -> str:
        with urllib.request.urlopen(f"{base}/api/jobs/{job}", timeout=10) as resp:
            return json.loads(resp.read())["status"]

    _wait(lambda: job_status() in ("done", "failed"), 60, "training")
    assert job_status() == "done"
    session = session_of(live)
    page.evaluate("window.bimanual.showTab('teleop')")
    claim_seat(page)
    page.wait_for_function("!document.getElementById('grip').disabled", timeout=5000)
    page.click("#grip")  # how a successful run leaves the cell: the grippers let go
    _wait(lambda: not session.latest().grasped, 30, "the grippers to open")
    n_runs = len(app.state.bm.catalog.list_runs())
    page.evaluate("window.bimanual.showTab('learn')")
    page.click("#modelsRefresh")
    page.locator("#modelTable tbody tr button", has_text="Run").first.click()
    page.wait_for_function(
        "document.getElementById('toasts').innerText.includes('press Reset')", timeout=5000
    )
    assert session.latest().run_id is None and len(app.state.bm.catalog.list_runs()) == n_runs
    page.click("#reset")
    _wait(lambda: session.latest().grasped, 30, "the reset to pick the bracket up")
