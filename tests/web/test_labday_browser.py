"""Issue 11, the lab's day in the page: remaining bugs (7, 11), alignment aids, recording
controls and the demo list's quality columns. The real app without its 3D view (to spare the
two cores) and headless Chromium; tests run in file order on one page."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.web.live import chromium_browser, running_app
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser
SHOTS = Path(os.environ.get("BIMANUAL_SCREENSHOTS", tempfile.gettempdir())) / "bimanual-web-shots"


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data"), ui=False) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with chromium_browser() as b:
        yield b


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    base, _ = live
    ctx = browser.new_context(viewport={"width": 1100, "height": 760})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(base + "/")
    pg.wait_for_function("window.bimanual && window.bimanual.state.frames > 0", timeout=30000)
    yield pg
    ctx.close()
    assert errors == [], f"uncaught page errors: {errors}"


def _session(live):
    return live[1].state.bm.session


def _shot(pg, name: str, selector: str | None = None) -> Path:
    """Save the page (or the element ``selector``) as ``SHOTS/name.png`` for a human to look at."""
    SHOTS.mkdir(exist_ok=True)
    path = SHOTS / f"{name}.png"
    (pg if selector is None else pg.locator(selector)).screenshot(path=str(path))
    return path


def _claim(pg) -> None:
    if not pg.evaluate("window.bimanual.state.you"):
        pg.click("#claim")
    pg.wait_for_function("window.bimanual.state.you === true", timeout=10000)


def _mode(pg, mode: str) -> None:
    pg.click(f"#modes button[data-mode={mode}]")
    pg.wait_for_function(f"window.bimanual.state.frame.mode === '{mode}'", timeout=10000)


_HINT_VISIBILITY = "getComputedStyle(document.getElementById('smHint')).visibility"


def test_pads_stay_put_when_the_mode_becomes_space_mouse(page, live) -> None:
    """Bug 7: the hint above the pads hid in Space-mouse mode and the pads jumped 20.8 px under
    the pointer, so a pure-right drag started from Idle became a command 20° off."""
    page.evaluate("window.bimanual.showTab('teleop')")
    _claim(page)
    _mode(page, "idle")
    page.wait_for_function(f"{_HINT_VISIBILITY} === 'visible'")
    box = page.locator("#padTrans").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx + 2, cy)
    page.mouse.down()  # touching the pad from Idle switches to Space-mouse
    page.wait_for_function("window.bimanual.state.frame.mode === 'space_mouse'", timeout=10000)
    page.wait_for_function(f"{_HINT_VISIBILITY} === 'hidden'")
    page.mouse.move(cx + 40, cy, steps=4)
    right, up = page.evaluate("window.bimanual.spacemouse.trans.value")
    _shot(page, "bug7_pads_space_mouse")
    page.mouse.up()
    after = page.locator("#padTrans").bounding_box()
    assert after["y"] == pytest.approx(box["y"], abs=0.5), (box, after)
    assert right > 0.5 and abs(up) < 0.02, (right, up)
    _mode(page, "idle")


def test_obstruction_band_stays_inside_the_phase_plot(page, live) -> None:
    """Bug 11: with the obstruction on after the phase trace ended (a run stopped), the red band
    ran past the plot's right edge."""
    session = _session(live)
    page.evaluate("window.bimanual.showTab('monitor')")
    page.wait_for_function("window.bimanual.plots.phase !== null")
    page.check("#obstruction")
    page.wait_for_function("window.bimanual.plots.phase.spans.obstruct.length > 0", timeout=10000)
    t0 = page.evaluate("window.bimanual.plots.phase.spans.obstruct[0][0]")
    # a run's phase trace that ended with the obstruction in place: samples up to t0 + 0.5 s
    page.evaluate(
        f"""() => {{ const p = window.bimanual.plots.phase;
        for (let i = 0; i < 30; i++) p.push({t0} - 1 + i * 0.05, 0.5 + i * 0.01, 0.001); }}"""
    )
    _wait(lambda: session.latest().t > t0 + 3, 30, "three seconds of sim time")
    page.wait_for_function(
        f"window.bimanual.plots.phase.spans.obstruct.some((s) => s[1] > {t0} + 2.5)", timeout=10000
    )
    outside = page.evaluate(
        """() => { const u = window.bimanual.plots.phase.plot; u.redraw();
        const c = u.ctx.canvas, b = u.bbox, ctx = c.getContext('2d');
        let inside = 0, past = 0;
        const count = (x0, x1) => { if (x1 <= x0) return 0;
          const d = ctx.getImageData(x0, b.top, x1 - x0, b.height).data; let n = 0;
          for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0 && d[i] > d[i + 1] + 30) n++;
          return n; };
        inside = count(Math.round(b.left), Math.round(b.left + b.width));
        past = count(Math.ceil(b.left + b.width) + 1, c.width);
        return [inside, past]; }"""
    )
    _shot(page, "bug11_obstruction_band", "#phasePlot")
    page.uncheck("#obstruction")
    _wait(lambda: not session.latest().obstruction, 10, "the obstruction to go")
    inside, past = outside
    assert inside > 0, "the obstruction band is not drawn at all"
    assert past == 0, f"{past} red pixels right of the plotting area"
