"""Issue 11, the lab's day in the page: remaining bugs (7, 11), alignment aids, recording
controls and the demo list's quality columns. The real app without its 3D view (to spare the
two cores) and headless Chromium; tests run in file order on one page."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.web.live import FUNCTIONAL, app_page, claim_seat, running_app, screenshot, session_of
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    with running_app(tmp_path_factory.mktemp("data"), ui=False) as (base, app):
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0], height=760) as pg:
        yield pg


def _mode(pg, mode: str) -> None:
    pg.click(f"#modes button[data-mode={mode}]")
    pg.wait_for_function(f"window.bimanual.state.frame.mode === '{mode}'", timeout=10000)


_HINT_VISIBILITY = "getComputedStyle(document.getElementById('smHint')).visibility"


def test_pads_stay_put_when_the_mode_becomes_space_mouse(page, live) -> None:
    """Bug 7: the hint above the pads hid in Space-mouse mode and the pads jumped 20.8 px under
    the pointer, so a pure-right drag started from Idle became a command 20° off."""
    page.evaluate("window.bimanual.showTab('teleop')")
    claim_seat(page)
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
    screenshot(page, "bug7_pads_space_mouse")
    page.mouse.up()
    after = page.locator("#padTrans").bounding_box()
    assert after["y"] == pytest.approx(box["y"], abs=0.5), (box, after)
    assert right > 0.5 and abs(up) < 0.02, (right, up)
    _mode(page, "idle")


def test_obstruction_band_stays_inside_the_phase_plot(page, live) -> None:
    """Bug 11: with the obstruction on after the phase trace ended (a run stopped), the red band
    ran past the plot's right edge."""
    session = session_of(live)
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
    screenshot(page, "bug11_obstruction_band", "#phasePlot")
    page.uncheck("#obstruction")
    _wait(lambda: not session.latest().obstruction, 30, "the obstruction to go")
    inside, past = outside
    assert inside > 0, "the obstruction band is not drawn at all"
    assert past == 0, f"{past} red pixels right of the plotting area"


def _api(base: str, method: str, path: str, body: object = None) -> object:
    import urllib.request

    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Content-Type", "application/json")
    req.add_header("X-Bimanual-Override", "lab-day test")  # the page holds the driver seat
    with urllib.request.urlopen(req, timeout=20) as resp:
        return json.loads(resp.read())


def _record(base: str, pg, mode: str, seconds: float = 0.4) -> int:
    _mode(pg, mode)
    _api(base, "POST", "/api/recording/start", {"operator": "ana"})
    pg.wait_for_timeout(int(seconds * 1000))
    return int(_api(base, "POST", "/api/recording/stop")["id"])


def test_study_page_links_only_demos_of_the_trials_method(page, browser, live) -> None:
    """Bug 12: a stale participant count in the study dropdown, error messages wiped by the 3 s
    refresh, an "idle" demo accepted for the space-mouse condition, no CSV export, internal
    keys (space_mouse/standard) in messages."""
    base, _ = live
    claim_seat(page)
    idle = _record(base, page, "idle")
    sm = _record(base, page, "space_mouse")
    _mode(page, "idle")
    study = _api(
        base,
        "POST",
        "/api/studies",
        {"name": "lab day", "conditions": [{"method": "space_mouse"}], "trials_per_condition": 1,
         "practice_per_method": False},
    )  # fmt: skip
    ctx = browser.new_context(
        viewport={"width": 1100, "height": 760}, accept_downloads=True, **FUNCTIONAL
    )
    pg = ctx.new_page()
    pg.goto(base + "/study/")
    option = f'#study-select option[value="{study["id"]}"]'
    pg.wait_for_selector(option, state="attached")
    pg.select_option("#study-select", str(study["id"]))
    assert pg.locator(option).inner_text().endswith("(0)")
    pg.fill("#new-code", "P01")
    pg.click("#participant-form button[type=submit]")
    pg.wait_for_selector('tr[data-code="P01"]')
    pg.wait_for_function(f"document.querySelector('{option}').textContent.endsWith('(1)')")
    row = pg.locator('tr[data-code="P01"]')
    assert "Space-Mouse, standard start" in row.inner_text()
    assert "good_to_poor" not in pg.locator("#study-config").inner_text()
    row.locator('[data-action="start"]').click()
    pg.wait_for_selector('tr[data-code="P01"] [data-action="link"]')
    offered = pg.locator('tr[data-code="P01"] select option').evaluate_all(
        "(os) => os.map((o) => o.value).filter((v) => v !== '')"
    )
    assert offered == [str(sm)], f"offered {offered}; space-mouse demo {sm}, idle demo {idle}"
    # typed by hand (the API): the idle demo is refused with a message in the page's words
    pg.evaluate(
        "(u) => { window.refreshes = 0; const f = window.fetch;"
        " window.fetch = (...a) => { if (String(a[0]).startsWith(u)) window.refreshes++;"
        " return f(...a); }; }",
        f"/api/studies/{study['id']}",
    )
    pg.evaluate(
        f"api('POST', '/api/studies/{study['id']}/participants/P01/demos', {{demo_id: {idle}}})"
        ".catch(() => {})"
    )
    pg.wait_for_function("document.getElementById('error').textContent.length > 0")
    message = pg.locator("#error").inner_text()
    assert f"demo {idle} was recorded in Idle mode" in message and "Space-Mouse" in message
    assert "space_mouse" not in message and "/standard" not in message
    pg.wait_for_function("window.refreshes >= 3", timeout=15000)  # background refreshes ran
    assert pg.locator("#error").inner_text() == message
    screenshot(pg, "bug12_study_error_kept")
    pg.select_option('tr[data-code="P01"] select', str(sm))
    pg.click('tr[data-code="P01"] [data-action="link"]')
    pg.wait_for_function("document.getElementById('error').textContent === ''")
    pg.wait_for_selector('tr[data-code="P01"] [data-action="link"]', state="detached")
    with pg.expect_download() as dl:
        pg.click('#exports a[data-file="demos.csv"]')
    text = Path(dl.value.path()).read_text(encoding="utf-8")
    header, *rows = text.strip().splitlines()
    assert "demo_id" in header.split(",") and len(rows) == 1
    assert rows[0].split(",")[header.split(",").index("demo_id")] == str(sm)
    ctx.close()


def _hold_key(pg, session, key: str, sim_s: float = 1.0) -> object:
    """Hold ``key`` for ``sim_s`` of sim time; the bracket's displacement (3,) [m]."""
    import numpy as np

    pg.locator("h1").click()  # keys go to the page, not a field
    p0 = np.array(session.latest().bracket[:3])
    t0 = session.latest().t
    pg.keyboard.down(key)
    _wait(lambda: session.latest().t > t0 + sim_s, 30, f"{sim_s} s of sim time with {key} held")
    pg.keyboard.up(key)
    t1 = session.latest().t
    _wait(lambda: session.latest().t > t1 + 0.5, 30, "the bracket to settle")
    return np.array(session.latest().bracket[:3]) - p0


def test_keys_move_the_bracket_in_the_cameras_frame(page, live) -> None:
    """Pad/key axes follow the camera: D (screen-right) moves +x seen from the top, +y seen from
    the side (+x looks back along −x); the world frame is an option (D = −y)."""
    session = session_of(live)
    page.evaluate("window.bimanual.showTab('teleop')")
    claim_seat(page)
    _mode(page, "space_mouse")
    page.locator("h1").click()
    page.keyboard.press("2")  # top view
    page.wait_for_function("window.bimanual.alignment.preset === 'top'")
    assert page.locator("#cameraPresets button.active").inner_text() == "Top"
    assert page.locator("#axesFrame").input_value() == "camera"
    d = _hold_key(page, session, "d")
    assert d[0] > 0.01 and abs(d[1]) < 0.2 * d[0], d
    page.click("#cameraPresets button[data-camera=side]")
    page.wait_for_function("window.bimanual.alignment.preset === 'side'")
    d = _hold_key(page, session, "d")
    assert d[1] > 0.01 and abs(d[0]) < 0.2 * d[1], d
    w = _hold_key(page, session, "w")  # away from a camera on +x: towards −x
    assert w[0] < -0.01 and abs(w[1]) < 0.2 * abs(w[0]), w
    page.select_option("#axesFrame", "world")
    d = _hold_key(page, session, "d")
    assert d[1] < -0.01 and abs(d[0]) < 0.2 * abs(d[1]), d
    page.select_option("#axesFrame", "camera")
    page.click("#cameraPresets button[data-camera=start]")
    _mode(page, "idle")


def test_offset_readout_shows_the_bracket_to_peg_offset(page, live) -> None:
    """The readout over the 3D view: x, y, z [mm] and yaw [°] of the bracket from its seat,
    green once every grommet is within the clearance."""
    import re

    from sim.alignment import alignment

    session = session_of(live)
    page.wait_for_function("window.bimanual.state.frame.alignment !== null")
    text, bracket = page.evaluate(
        """() => { const b = window.bimanual, f = b.state.frame; b.alignment.render(f);
        return [document.getElementById('offsetOut').textContent, f.bracket]; }"""
    )
    want = alignment(session.world.scene.layout, np.array(bracket))
    got = [float(v.replace("−", "-")) for v in re.findall(r"[+−]?\d+\.\d", text)]
    assert got == pytest.approx([want.x_mm, want.y_mm, want.z_mm, want.yaw_deg], abs=0.2), text
    assert page.locator("#offsetOut").get_attribute("data-state") == ""  # far from the pegs
    colour = "getComputedStyle(document.getElementById('offsetOut')).backgroundColor"
    far = page.evaluate(colour)
    layout = session.world.scene.layout
    above = [*layout.fixture_xy, layout.peg_tip_z_m + 0.03, 1.0, 0.0, 0.0, 0.0]
    with session.lock:  # steer the held bracket over the pegs (as a careful operator would)
        session.world.set_bracket_reference(above)
    settled: list[float] = []  # sim times of consecutive aligned frames (it swings in first)

    def steady() -> bool:
        f = session.latest()
        if not (f.alignment or {}).get("aligned"):
            settled.clear()
            return False
        settled.append(f.t)
        return settled[-1] - settled[0] > 1.0

    _wait(steady, 30, "the bracket to settle over the pegs")
    page.wait_for_function("document.getElementById('offsetOut').dataset.state === 'aligned'")
    assert page.evaluate(colour) != far
    screenshot(page, "offset_readout_aligned")


def test_record_from_the_teleop_tab_with_keys_rec_in_the_header_idle_trimmed(page, live) -> None:
    """REC indicator and timer in the header; Space records / stops and saves, X discards, N
    resets, all visible on the Teleop tab; the idle lead-in and tail are trimmed (0.3 s kept)."""
    from server.recording import load_demo

    app = live[1]
    session = session_of(live)
    catalog = app.state.bm.catalog
    page.evaluate("window.bimanual.showTab('teleop')")
    claim_seat(page)
    assert page.locator("#tab-teleop [data-rec=start]").is_visible()
    assert page.locator("#recPill").inner_text() == "not recording"
    page.locator("h1").click()
    page.keyboard.press("Space")  # record
    _wait(lambda: session.latest().recording, 30, "the recording to start")
    page.wait_for_function("document.getElementById('recPill').dataset.state === 'rec'")
    t0 = session.latest().t
    _wait(lambda: session.latest().t > t0 + 1.5, 30, "1.5 s of idle lead-in")
    page.wait_for_function(
        "/● REC 0:0[1-9]\\.\\d/.test(document.getElementById('recPill').textContent)"
    )
    screenshot(page, "rec_header_teleop_tab")
    page.keyboard.press("x")  # discard
    _wait(lambda: not session.latest().recording, 30, "the recording to be discarded")
    page.wait_for_function("document.getElementById('recPill').textContent === 'not recording'")
    n_demos = len(catalog.list_demos())
    page.keyboard.press("Space")
    _wait(lambda: session.latest().recording, 30, "the second recording to start")
    t0 = session.latest().t
    _wait(lambda: session.latest().t > t0 + 1.5, 30, "1.5 s of idle lead-in")
    moved = _hold_key(page, session, "w", sim_s=1.0)  # camera frame (start view): away
    t1 = session.latest().t
    _wait(lambda: session.latest().t > t1 + 1.5, 30, "1.5 s of idle tail")
    recorded_s = session.latest().rec_duration
    page.locator("h1").click()
    page.keyboard.press("Space")  # stop and save
    _wait(lambda: len(catalog.list_demos()) == n_demos + 1, 30, "the demo to be saved")
    page.wait_for_function("document.getElementById('recPill').textContent === 'not recording'")
    demo = load_demo(catalog, catalog.list_demos()[-1].id)
    lead, tail = demo.attrs["trimmed_s"]
    kept = float(demo.obs["time"][-1, 0])
    assert np.linalg.norm(moved) > 0.01
    assert lead > 1.2 and tail > 1.0, (lead, tail, recorded_s)
    assert kept + lead + tail >= recorded_s - 0.05  # it recorded on until the key reached it
    seed = app.state.bm.session.config.scene.seed
    page.keyboard.press("n")  # next start pose
    _wait(lambda: app.state.bm.session.config.scene.seed != seed, 30, "a reset with a new seed")


def test_demo_list_shows_quality_a_summary_and_sorts(page, live) -> None:
    """Per demo: mode, operator, duration, path length, smoothness (LDLJ), peak and mean force,
    inserted, ok; a dataset summary; clicking a column header sorts by it."""
    from server.recording import load_demo

    base, app = live
    catalog = app.state.bm.catalog
    page.evaluate("window.bimanual.showTab('record')")
    page.click("#demosRefresh")
    n = len(catalog.list_demos())
    page.wait_for_function(
        f"document.getElementById('demoSummary').textContent.startsWith('{n} demos')"
    )
    rows = {r["id"]: r for r in _api(base, "GET", "/api/dataset")["demos"]}
    assert len(rows) == n
    for record in catalog.list_demos():  # the figures are the files' own
        demo = load_demo(catalog, record.id)
        p = np.asarray(demo.obs["bracket_pose"], dtype=float)[:, :3]
        f = np.linalg.norm(np.asarray(demo.obs["ft"], dtype=float)[:, :3], axis=1)  # one arm
        row = rows[record.id]
        assert row["path_m"] == pytest.approx(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        assert row["peak_force_n"] == pytest.approx(f.max())
        assert row["mean_force_n"] == pytest.approx(f.mean())
        assert row["duration_s"] == pytest.approx(float(demo.obs["time"][-1, 0]))
    moved = max(rows.values(), key=lambda r: r["path_m"])
    assert moved["path_m"] > 0.01 and moved["ldlj"] is not None and moved["ldlj"] < 0
    tr = page.locator(f'#demoTable tbody tr[data-id="{moved["id"]}"]')
    assert tr.locator("td").nth(5).inner_text() == f"{100 * moved['path_m']:.0f}"
    assert tr.locator("td").nth(6).inner_text() == f"{moved['ldlj']:.1f}"
    assert tr.locator("td").nth(2).inner_text() == "space-mouse"
    ana = page.locator(f'#demoTable tbody tr[data-id="{rows[min(rows)]["id"]}"] td').nth(3)
    assert ana.inner_text() == "ana"  # the study test's demos were recorded by "ana"

    def order() -> list[int]:
        ids = page.locator("#demoTable tbody tr").evaluate_all(
            "(rs) => rs.map((r) => r.dataset.id)"
        )
        return [int(i) for i in ids]

    by_path = sorted(rows, key=lambda i: (rows[i]["path_m"], i))
    page.click("#demoTable th[data-sort=path]")
    assert order() == by_path
    page.click("#demoTable th[data-sort=path]")
    assert order() == by_path[::-1]
    screenshot(page, "demo_quality_sorted")
    page.click("#demoTable th[data-sort=id]")
    assert order() == sorted(rows)


def test_models_list_names_its_demos_created_time_and_run_success(page, live) -> None:
    """Two models `promp · joints · 2` looked identical: the list shows their demo ids, when
    they were trained and how many of their runs succeeded."""
    base, app = live
    ids = [d.id for d in app.state.bm.catalog.list_demos()][-2:]
    job = _api(
        base, "POST", "/api/models", {"kind": "promp", "demo_ids": ids, "observe": ["joints"]}
    )
    _wait(
        lambda: _api(base, "GET", f"/api/jobs/{job['job_id']}")["status"] in ("done", "failed"),
        120,
        "training",
    )
    assert _api(base, "GET", f"/api/jobs/{job['job_id']}")["status"] == "done"
    page.evaluate("window.bimanual.showTab('learn')")
    page.click("#modelsRefresh")
    row = page.locator("#modelTable tbody tr").last
    row.wait_for()
    cells = row.locator("td")
    assert cells.nth(3).inner_text() == " ".join(f"#{i}" for i in ids)
    assert re.fullmatch(r"\d\d:\d\d( [AP]M)?", cells.nth(4).inner_text()), cells.nth(4).inner_text()
    assert cells.nth(5).inner_text() == "–"  # never run
    screenshot(page, "models_list")
