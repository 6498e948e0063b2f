"""End-to-end: the real app in a thread, the page in headless Chromium (Playwright).

One app and one browser serve the whole module (start-up is the slow part); tests that change
state run in file order (record before train/run).
"""

from __future__ import annotations

import base64
import io
import re
import time
import urllib.request
from collections.abc import Iterator

import numpy as np
import pytest
from PIL import Image

from tests.web.live import (
    FUNCTIONAL,
    SHOTS,
    VIEW3D_KEY,
    app_page,
    claim_seat,
    get_json,
    running_app,
    screenshot,
    session_of,
)
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data")) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0], view3d="full") as pg:  # full chosen on an earlier visit
        yield pg


def test_page_and_3d_view_load_through_one_origin(page, live) -> None:
    base, _ = live
    assert page.title() == "Bimanual"
    assert page.locator("#conn").inner_text() == "live"
    frame_el = page.locator("#viser")
    # The view's websocket URL carries the page's view key: its drags count as this page's.
    page.wait_for_function(
        "decodeURIComponent(document.getElementById('viser').src).includes('/viser/?view_key=')",
        timeout=10000,
    )
    src = frame_el.get_attribute("src")
    assert src.startswith("/viser/")
    viewer = frame_el.element_handle().content_frame()
    viewer.wait_for_url(lambda url: "/viser/" in url, timeout=10000)  # mounted on `hello`
    _wait_for_canvas(page, viewer)
    # Meshes and the environment map arrive over the proxied websocket: poll the WebGL canvas
    # right after a render (an element screenshot of software WebGL takes tens of seconds on a
    # loaded machine) until it shows the scene.
    std, png = 0.0, b""
    deadline = time.monotonic() + 40.0
    while std <= 8.0 and time.monotonic() < deadline:
        data_url = viewer.evaluate(
            """() => new Promise((resolve) => requestAnimationFrame(() => {
                const c = [...document.querySelectorAll('canvas')].find((c) => c.width > 100);
                resolve(c.toDataURL('image/png'));
            }))"""
        )
        png = base64.b64decode(data_url.split(",", 1)[1])
        rgba = Image.open(io.BytesIO(png)).convert("RGBA")
        flat = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
        std = float(np.asarray(Image.alpha_composite(flat, rgba).convert("L"), dtype=float).std())
    SHOTS.mkdir(exist_ok=True)
    (SHOTS / "01_canvas.png").write_bytes(png)
    # A blank canvas is one flat colour; the robot, table and shading give real variance.
    assert std > 8.0, f"3D view looks blank (pixel std {std:.2f})"
    # Every request the page made went to the app's origin.
    urls = page.evaluate("performance.getEntriesByType('resource').map(e => e.name)")
    assert urls and all(u.startswith(base) or u.startswith("data:") for u in urls), urls


CANVAS = "[...document.querySelectorAll('canvas')].some(c => c.width > 100 && c.height > 100)"


def _wait_for_canvas(page, viewer, timeout_ms: int = 90000) -> None:
    """Wait for the viser client's WebGL canvas; on timeout fail with what the frame holds."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        viewer.wait_for_function(CANVAS, timeout=timeout_ms)
    except PlaywrightTimeout:
        held = page.evaluate(
            """() => { const f = document.getElementById('viser'); const d = f.contentDocument;
              const nav = f.contentWindow?.performance.getEntriesByType('navigation')[0];
              return { src: f.src, url: d?.URL, type: d?.contentType, state: d?.readyState,
                status: nav?.responseStatus, title: d?.title,
                text: (d?.body?.innerText ?? '').slice(0, 200),
                canvases: d ? d.querySelectorAll('canvas').length : -1,
                failedLoads: window.bimanual.viewer.failedLoads,
                mounts: window.bimanual.viewer.mounts, frames: window.bimanual.state.frames }; }"""
        )
        raise AssertionError(
            f"no 3D canvas after {timeout_ms / 1000:g} s; the frame: {held}"
        ) from None


def _canvas_png(viewer) -> bytes:
    data_url = viewer.evaluate(
        """() => new Promise((resolve) => requestAnimationFrame(() => {
            const c = [...document.querySelectorAll('canvas')].find((c) => c.width > 100);
            resolve(c.toDataURL('image/png'));
        }))"""
    )
    return base64.b64decode(data_url.split(",", 1)[1])


def test_no_gpu_mode_throttles_or_pauses_the_3d_view(page) -> None:
    """Software WebGL (SwiftShader here) is detected and low 3D suggested; low throttles the
    view's drawing, paused stops it (the page goes on), full mounts it again."""
    drawn = "window.bimanual.quality.drawn"
    assert "swiftshader" in page.evaluate("window.bimanual.quality.renderer").lower()
    assert page.locator("#gpuHint").is_visible()
    # Full software 3D holds the page's thread for seconds per frame (what this mode is for):
    # a real click's actionability checks can wait > 30 s on a loaded machine.
    page.locator("#gpuHintUse").dispatch_event("click")
    assert (
        page.locator("#view3d").input_value() == "low" and not page.locator("#gpuHint").is_visible()
    )
    throttled = "(() => { const w = document.getElementById('viser').contentWindow;"
    throttled += " return w.__bimanualRaf && w.requestAnimationFrame !== w.__bimanualRaf; })()"
    assert page.evaluate(throttled)
    n = page.evaluate(drawn)
    page.wait_for_function(f"{drawn} > {n} + 2", timeout=30000)  # still drawn, slowly
    ratio = page.evaluate(
        "document.getElementById('viser').clientWidth"
        " / document.querySelector('.viewbox').clientWidth"
    )
    assert ratio == pytest.approx(1 / 3, abs=0.01)  # a third of the pixels each way, scaled up
    box = page.locator("#viser").bounding_box()
    view = page.locator(".viewbox").bounding_box()
    assert box["width"] == pytest.approx(view["width"], abs=2)  # still fills the view
    screenshot(page, "01b_view_low")
    page.select_option("#view3d", "paused")
    assert page.evaluate("document.getElementById('viser').src") == "about:blank"
    assert page.locator("#pausedNote").is_visible()
    screenshot(page, "01c_view_paused")
    n = page.evaluate(drawn)
    frames = page.evaluate("window.bimanual.state.frames")
    page.wait_for_function(f"window.bimanual.state.frames > {frames} + 30")  # telemetry goes on
    assert page.evaluate(drawn) == n
    page.select_option("#view3d", "full")
    page.wait_for_function("document.getElementById('viser').src.includes('/viser/?websocket=')")
    # Software WebGL eats the two shared cores: stop rendering for the remaining tests.
    page.select_option("#view3d", "paused")


def test_first_visit_without_a_gpu_starts_the_3d_view_low(browser, live) -> None:
    """No quality chosen yet and software WebGL: the page starts the 3D view at low by itself
    (throttled, no hint) without storing it, so a later visit with a GPU gets full. (Full
    software 3D held the page's thread for up to 5 s: the driver seat's heartbeat lapsed.)"""
    with app_page(browser, live[0], view3d=None) as pg:
        assert "swiftshader" in pg.evaluate("window.bimanual.quality.renderer").lower()
        assert pg.locator("#view3d").input_value() == "low"
        assert not pg.locator("#gpuHint").is_visible()
        assert pg.evaluate(f"localStorage.getItem({VIEW3D_KEY!r})") is None
        throttled = "(() => { const w = document.getElementById('viser').contentWindow;"
        throttled += " return w.__bimanualRaf && w.requestAnimationFrame !== w.__bimanualRaf; })()"
        pg.wait_for_function(throttled, timeout=90000)
        pg.select_option("#view3d", "paused")  # the shared cores again


def test_quality_changes_while_the_3d_view_holds_no_html_page(page) -> None:
    """Setting the 3D quality while the view's frame holds no HTML document (mid-remount the new
    document has no <head> yet; an SVG document never has one) neither throws nor is lost: low
    mode takes hold when the 3D view loads again (before: TypeError on `head.appendChild`)."""
    frame = "document.getElementById('viser')"
    errors: list[str] = []

    def on_error(e: object) -> None:
        errors.append(f"{e}\n{getattr(e, 'stack', '')}")

    page.on("pageerror", on_error)
    try:
        page.evaluate(f"{frame}.src = '/static/favicon.svg'")
        page.wait_for_function(
            f"{frame}.contentDocument?.contentType === 'image/svg+xml'"
            f" && {frame}.contentDocument.readyState === 'complete'"
        )
        assert page.evaluate(f"{frame}.contentDocument.head") is None
        page.evaluate("window.bimanual.quality.set('low')")  # raised here before
        page.select_option("#view3d", "paused")
        page.evaluate("window.bimanual.quality.set('low')")  # mounts the 3D view again
        page.wait_for_function(
            f"{frame}.contentDocument?.getElementById('bimanual-low')?.textContent.includes('zoom')",
            timeout=60000,
        )
    finally:
        page.remove_listener("pageerror", on_error)
        page.select_option("#view3d", "paused")  # software WebGL: keep the cores for the rest
    assert not [e for e in errors if "gpu.js" in e], errors


def test_3d_view_that_failed_to_load_is_retried(browser, live) -> None:
    """The proxy answers the view's page 502 twice (viser busy or restarting): the header says
    the 3D view did not load and retries with a growing delay; the third load shows the view."""
    base, _ = live
    answered = {"failed": 0}

    def flaky(route) -> None:
        if answered["failed"] < 2:
            answered["failed"] += 1
            route.fulfill(
                status=502, body="viser server unreachable: test", content_type="text/plain"
            )
        else:
            route.continue_()

    ctx = browser.new_context(viewport={"width": 1100, "height": 700}, **FUNCTIONAL)
    try:
        ctx.route("**/viser/?websocket=*", flaky)
        pg = ctx.new_page()
        pg.goto(base + "/")
        pg.wait_for_function("window.bimanual?.viewer.failedLoads >= 1", timeout=30000)
        status = pg.locator("#viewStatus")
        assert status.is_visible()
        # 1 s after the first failure, 2 s after the second (the pill may show either by now)
        assert re.fullmatch(
            r"3D view did not load \(HTTP 502\): retrying in [12] s", status.inner_text()
        )
        pg.wait_for_function("window.bimanual.viewer.failedLoads >= 2", timeout=30000)
        viewer = pg.locator("#viser").element_handle().content_frame()
        _wait_for_canvas(pg, viewer)
        assert answered["failed"] == 2
        pg.wait_for_function("document.getElementById('viewStatus').hidden", timeout=30000)
        assert pg.evaluate("window.bimanual.viewer.delayS") == 1  # backoff reset by the success
        assert "view_key=" in pg.evaluate(
            "decodeURIComponent(document.getElementById('viser').src)"
        )
    finally:
        ctx.close()  # stops its software-WebGL drawing


def test_camera_presets_move_the_3d_view(page, live) -> None:
    """Buttons (and keys 1–5) over the view: top, front, side, follow; the server then reports
    where screen-right points, which the pads and keys follow."""
    from web.camera import preset_offset

    base, app = live
    ui = app.state.bm.ui
    page.evaluate("window.bimanual.quality.set('low')")  # keeps the page's clicks responsive
    page.wait_for_function("document.getElementById('viser').src.includes('/viser/?websocket=')")
    _wait(lambda: len(ui.server.get_clients()) > 0, 60, "the 3D view to connect again")
    viewer = page.locator("#viser").element_handle().content_frame()
    viewer.wait_for_function(
        "[...document.querySelectorAll('canvas')].some(c => c.width > 100)", timeout=60000
    )

    def at(preset: str) -> bool:
        want = ui.camera.look_at + preset_offset(preset, ui._config.camera_offset)
        cams = [np.asarray(c.camera.position) for c in ui.server.get_clients().values()]
        return bool(cams) and all(np.allclose(c, want, atol=0.01) for c in cams)

    for preset, right in (("top", [1.0, 0.0]), ("side", [0.0, 1.0]), ("front", [1.0, 0.0])):
        # no actionability waits: software WebGL may hold the page's thread (bench/page_gpu.py)
        page.locator(f"#cameraPresets button[data-camera={preset}]").dispatch_event("click")
        _wait(lambda p=preset: at(p), 60, f"the 3D view's camera at the {preset} preset")
        _wait(
            lambda r=right: np.allclose(
                get_json(base, "/api/view/camera")["screen_right"], r, atol=0.05
            ),
            60,
            f"screen-right {right} reported from the moved view",
        )
        SHOTS.mkdir(exist_ok=True)
        (SHOTS / f"01_camera_{preset}.png").write_bytes(_canvas_png(viewer))
    page.evaluate("document.activeElement && document.activeElement.blur()")  # keys to the page
    page.keyboard.press("1")  # back to the start view (keys need no actionability checks)
    _wait(lambda: at("start"), 60, "the start view again")
    # Software WebGL eats the two shared cores: stop rendering for the remaining tests.
    page.select_option("#view3d", "paused")


def test_space_mouse_pad_moves_bracket_in_commanded_direction(page, live) -> None:
    session = session_of(live)
    claim_seat(page)
    page.select_option("#axesFrame", "bracket")  # the bracket's own axes (camera: see labday)
    box = page.locator("#padTrans").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    start = np.array(session.latest().bracket)
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx, cy - box["height"] * 0.45, steps=4)  # up on the pad = bracket +x
    _wait(lambda: session.latest().mode == "space_mouse", 30, "mode switch to space_mouse")
    page.wait_for_timeout(1500)
    page.mouse.up()
    page.wait_for_timeout(400)
    moved = np.array(session.latest().bracket)
    # The twist is in the bracket frame: express the displacement there.
    w, x, y, z = start[3:]
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    d = R.T @ (moved[:3] - start[:3])
    assert d[0] > 0.01, f"bracket did not move along +x: {d}"
    assert abs(d[0]) > 2 * max(abs(d[1]), abs(d[2])), f"moved off-axis: {d}"
    # Released: the pad springs back and a zero twist stops the bracket.
    assert page.evaluate("window.bimanual.state.lastTwist").count(0) == 6
    a = np.array(session.latest().bracket[:3])
    page.wait_for_timeout(500)
    b = np.array(session.latest().bracket[:3])
    assert np.linalg.norm(b - a) < 0.004, f"bracket kept drifting after release: {b - a}"
    screenshot(page, "02_spacemouse")


def test_keyboard_moves_bracket_up(page, live) -> None:
    session = session_of(live)
    claim_seat(page)
    z0 = float(session.latest().bracket[2])
    page.locator("h1").click()  # focus the page, not a text field
    page.keyboard.down("r")
    page.wait_for_timeout(1200)
    page.keyboard.up("r")
    page.wait_for_timeout(300)
    assert float(session.latest().bracket[2]) - z0 > 0.01


KEYMAP = {  # key → (axis, sign) of the bracket-frame twist [vx vy vz wx wy wz]
    "w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "r": (2, 1), "f": (2, -1),
    "ArrowLeft": (3, -1), "ArrowRight": (3, 1), "ArrowUp": (4, 1), "ArrowDown": (4, -1),
    "q": (5, 1), "e": (5, -1),
}  # fmt: skip


def test_key_bindings_and_speed_scale(page) -> None:
    page.locator("h1").click()
    page.evaluate("document.getElementById('speed').value = '1'")
    for key, (axis, sign) in KEYMAP.items():
        page.keyboard.down(key)
        v = page.evaluate("window.bimanual.spacemouse.twist()")
        page.keyboard.up(key)
        expected = [0.0] * 6
        expected[axis] = sign * (0.08 if axis < 3 else 0.4)
        assert v == pytest.approx(expected), key
    page.evaluate("document.getElementById('speed').value = '0.25'")
    page.keyboard.down("w")
    assert page.evaluate("window.bimanual.spacemouse.twist()")[0] == pytest.approx(0.02)
    page.keyboard.up("w")
    assert page.evaluate("window.bimanual.spacemouse.twist()") == [0] * 6
    page.evaluate("document.getElementById('speed').value = '0.5'")
    page.select_option("#axesFrame", "camera")


def test_server_errors_show_as_toasts(page, live) -> None:
    page.evaluate("window.bimanual.control.send({type: 'twist', v: [1, 2]})")
    toast = page.locator(".toast.error", has_text="twist")
    toast.wait_for(timeout=5000)
    page.evaluate(
        "import('/static/api.js').then((m) => m.api('PATCH', '/api/demos/999', {success: true}))"
        ".catch(() => null)"
    )
    page.locator(".toast.error", has_text="999").wait_for(timeout=5000)
    assert session_of(live).running  # a bad command never stops the sim


def test_kinesthetic_mode_is_one_click_and_drag_pulls_bracket(page, live) -> None:
    session = session_of(live)
    ui = live[1].state.bm.ui
    claim_seat(page)
    page.click("#modes button[data-mode=kinesthetic]")
    _wait(lambda: session.latest().mode == "kinesthetic", 30, "kinesthetic mode")
    _wait(lambda: ui.gizmo.visible, 30, "drag gizmo on the bracket")
    start = np.array(session.latest().bracket)
    target = start.copy()
    target[2] += 0.05
    ui.drag.start(target)  # what the gizmo's drag-start event does
    assert ui.drag.dragging
    time.sleep(1.5)
    ui.drag.end()
    dz = float(session.latest().bracket[2] - start[2])
    assert dz > 0.01, f"bracket did not follow the drag target up (dz = {dz:.4f})"
    page.click("#modes button[data-mode=idle]")
    _wait(lambda: session.latest().mode == "idle", 30, "idle mode")


def test_recording_saves_demo_with_expected_samples(page, live, tmp_path) -> None:
    base, app = live
    claim_seat(page)
    page.click(".tabs button[data-tab=record]")
    page.fill("#operator", "e2e")
    wall0 = time.monotonic()
    page.click("#recStart")
    page.wait_for_function("window.bimanual.state.frame.recording === true", timeout=10000)
    page.wait_for_timeout(1500)
    assert "REC" in page.locator("#recStatus").inner_text()
    page.click("#recStop")
    wall = time.monotonic() - wall0
    page.locator("#demoTable tbody tr[data-id]").first.wait_for(timeout=10000)
    screenshot(page, "03_recorded")
    demos = get_json(base, "/api/demos")
    assert len(demos) == 1
    demo = demos[0]
    assert demo["operator"] == "e2e"
    hz = app.state.bm.settings.record_hz
    assert abs(demo["n_samples"] - demo["duration_s"] * hz) <= 2, demo
    # sim time runs at most about real time: the demo spans the clicks, no more
    assert 1.0 <= demo["duration_s"] <= 1.1 * wall + 0.5, (demo, wall)
    with urllib.request.urlopen(f"{base}/api/demos/{demo['id']}/file", timeout=10) as resp:
        (tmp_path / "demo.hdf5").write_bytes(resp.read())
    from sim.dataset import load_demos

    loaded = load_demos(tmp_path / "demo.hdf5")
    demo_obj = loaded[0] if isinstance(loaded, list | tuple) else next(iter(loaded))
    assert demo_obj.obs["time"].shape[0] == demo["n_samples"]


# Holds the answers of the page's status polls (GET /api/replay) sent before the user picks a
# speed until 0.5 s after the pick, as a loaded machine may, and logs every speed the page writes
# into its speed picker after the pick (Playwright's pick itself selects the option, not `.value`).
# The test puts `fetch` and the picker's `value` back afterwards (the page serves later tests).
_HOLD_STALE_POLLS_AND_LOG_SPEED_WRITES = """() => {
  window.__fetch = window.fetch;
  window.__held = 0;
  window.__pollsAfterPick = 0;
  window.__speedWrites = [];
  let picked = false;
  const held = [];
  window.fetch = (url, opts) => {
    const answer = window.__fetch(url, opts);
    if (!String(url).endsWith('/api/replay') || (opts?.method ?? 'GET') !== 'GET') return answer;
    if (picked) return answer.then((r) => { window.__pollsAfterPick += 1; return r; });
    window.__held += 1;
    return answer.then((r) => new Promise((done) => held.push(() => done(r))));
  };
  const sel = document.getElementById('replaySpeed');
  const value = Object.getOwnPropertyDescriptor(HTMLSelectElement.prototype, 'value');
  Object.defineProperty(sel, 'value', {
    configurable: true,
    get() { return value.get.call(this); },
    set(v) { if (picked) window.__speedWrites.push(String(v)); value.set.call(this, v); },
  });
  sel.addEventListener('change', () => {
    picked = true;
    setTimeout(() => held.splice(0).forEach((release) => release()), 500);
  });
}"""
_PUT_BACK = "window.fetch = window.__fetch; delete document.getElementById('replaySpeed').value"


def test_replay_bar_loads_demo_and_scrubs(page, live) -> None:
    base, app = live
    demo = get_json(base, "/api/demos")[0]
    page.click("#demosRefresh")
    options = "[...document.querySelectorAll('#replayDemo option')]"
    page.wait_for_function(f"{options}.some(o => o.value === '{demo['id']}')")
    assert page.locator("#replayScrub").is_disabled()
    page.select_option("#replayDemo", str(demo["id"]))
    page.click("#replayLoad")
    page.wait_for_function("window.bimanual.replay.status?.active === true", timeout=10000)
    assert page.locator("#replayScrub").is_enabled() and page.locator("#replayLive").is_enabled()
    status = get_json(base, "/api/replay")
    assert status["demo_id"] == demo["id"] and status["t"] == 0.0
    # Scrub like a user: drag the slider's value to 60 % of the demo.
    target = round(0.6 * status["duration"], 2)
    page.locator("#replayScrub").fill(str(target))
    _wait(lambda: abs(get_json(base, "/api/replay")["t"] - target) < 0.011, 30, "the seek")
    # The page learns the new cursor from its next status poll: wait for it, do not race it.
    page.wait_for_function(
        f"document.getElementById('replayTime').textContent.includes('{target:.2f} /')",
        timeout=10000,
    )
    assert app.state.bm.ui.replay.cursor == pytest.approx(target, abs=0.011)
    screenshot(page, "03b_replay")
    # Pick a speed while status polls sent before the pick answer late: their old speed must not
    # go back into the picker (the Play click would send it).
    page.evaluate(_HOLD_STALE_POLLS_AND_LOG_SPEED_WRITES)
    page.wait_for_function("window.__held >= 1", timeout=30000)
    page.select_option("#replaySpeed", "4")
    page.wait_for_function("window.__pollsAfterPick >= 2", timeout=30000)
    page.click("#replayPlay")
    _wait(lambda: get_json(base, "/api/replay")["speed"] == 4.0, 30, "speed 4")
    assert set(page.evaluate("window.__speedWrites")) <= {"4"}
    page.evaluate(_PUT_BACK)
    _wait(lambda: not get_json(base, "/api/replay")["playing"], 60, "playback to reach the end")
    assert get_json(base, "/api/replay")["t"] == pytest.approx(status["duration"], abs=1e-3)
    page.click("#replayLive")
    page.wait_for_function("window.bimanual.replay.status?.active === false", timeout=10000)
    assert page.locator("#replayTime").inner_text() == "live"
    assert not page.evaluate("document.body.classList.contains('replaying')")


def test_scene_form_rebuilds_world_and_page_follows(page, live) -> None:
    base, app = live
    page.click(".tabs button[data-tab=teleop]")
    page.fill("#sceneForm input[name=tolerance_mm]", "4")
    page.click("#sceneForm button[type=submit]")
    page.locator(".toast.ok", has_text="4 mm").wait_for(timeout=30000)
    assert get_json(base, "/api/scene")["tolerance_mm"] == 4.0
    assert app.state.bm.ui is not None and app.state.bm.ui_error is None
    # Telemetry keeps flowing from the new world.
    n = page.evaluate("window.bimanual.state.frames")
    page.wait_for_function(f"window.bimanual.state.frames > {n + 10}", timeout=10000)
