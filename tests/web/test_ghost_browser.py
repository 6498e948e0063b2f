"""Issue 11, beyond the anchors: the predicted-path ghost in the 3D view and the phase a model
infers along a replayed demo, on the real app *with* its 3D view and headless Chromium. Three
scripted demos and an EnBIP model trained on them by the command line go in through the import
routes; tests run in file order on one page."""

from __future__ import annotations

import itertools
import json
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.web.live import app_page, running_app, screenshot
from tests.web.live import wait_until as _wait

pytestmark = pytest.mark.browser
GHOST_NODES = ("/ghost/mean", "/ghost/band", "/ghost/end")


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Three scripted single-arm demos (all insert) and an EnBIP model observing the joints."""
    from server.cli import main

    out = tmp_path_factory.mktemp("cli")
    argv = ["demos", "generate", "--scene", "single", "--n", "3", "--seed", "3"]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    model = out / "enbip.npz"
    argv = ["model", "train", "--kind", "enbip", "--demos", str(out / "demos.hdf5")]
    assert main([*argv, "--observe", "joints", "--out", str(model)]) == 0
    return out / "demos.hdf5", model


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, cli_files) -> Iterator[tuple[str, object]]:
    # The 3D view draws in software here and can stall the page for seconds: a long heartbeat
    # keeps the driver seat through that.
    data = tmp_path_factory.mktemp("data")
    with running_app(data, ui=True, seat_heartbeat_s=60.0) as (base, app):
        demos, model = cli_files
        _upload(base, f"/api/dataset/import?name={demos.name}", demos)
        _upload(base, f"/api/models/import?name={model.name}", model)
        yield base, app


@pytest.fixture(scope="module")
def page(browser, live) -> Iterator[object]:
    with app_page(browser, live[0], height=760) as pg:
        pg.wait_for_function(
            "document.getElementById('viser').src.includes('/viser/')"
            " && document.getElementById('viser').contentDocument?.readyState === 'complete'",
            timeout=30000,
        )
        pg.evaluate("window.bimanual.quality.set('low')")  # software WebGL: keep clicks responsive
        yield pg


def _upload(base: str, path: str, file: Path) -> object:
    req = urllib.request.Request(base + path, data=file.read_bytes(), method="POST")
    req.add_header("Content-Type", "application/octet-stream")
    with urllib.request.urlopen(req, timeout=60) as resp:
        return json.loads(resp.read())


def _model_id(live) -> int:
    return live[1].state.bm.catalog.list_models()[-1].id


def test_header_fits_at_1100_px(page) -> None:
    """The header clipped its right end (the time readout) at 1100 px: it now wraps, and no pill
    or readout cuts its text."""
    assert page.evaluate("window.innerWidth") == 1100
    fit = page.evaluate(
        """(() => {
          const h = document.querySelector('header.bar');
          const r = h.getBoundingClientRect();
          const within = (c) => { const b = c.getBoundingClientRect();
            return b.left >= r.left - 0.5 && b.right <= r.right + 0.5
              && b.bottom <= r.bottom + 0.5; };
          const cut = (id) => { const e = document.getElementById(id);
            return e.scrollWidth > e.clientWidth; };
          return { header: h.scrollWidth <= h.clientWidth, inside: [...h.children].every(within),
            cut: ['driver', 'gripState', 'recPill', 'readout'].filter(cut) }; })()"""
    )
    assert fit == {"header": True, "inside": True, "cut": []}, fit
    screenshot(page, "header_1100", "header.bar")


def test_ghost_path_shows_the_models_prediction_and_goes_away(page, live) -> None:
    """Toggle on: the 3D view holds the ghost's nodes, a path from near the bracket to the pegs
    with a band wider than zero, updated as sim time passes; toggle off: the nodes are gone."""
    app = live[1]
    session, ui = app.state.bm.session, app.state.bm.ui
    model_id = _model_id(live)
    page.evaluate("window.bimanual.learn.refresh()")
    page.wait_for_function(
        f"document.getElementById('ghostModel').value === '{model_id}'", timeout=60000
    )
    if not page.evaluate("window.bimanual.state.you"):
        page.locator("#claim").dispatch_event("click")
    page.wait_for_function("window.bimanual.state.you === true", timeout=60000)
    page.locator("#modes button[data-mode=space_mouse]").dispatch_event("click")
    page.wait_for_function("window.bimanual.state.frame.mode === 'space_mouse'", timeout=60000)
    # Software WebGL can hold the page's thread for seconds: a real click's actionability
    # checks may time out (tests/web/test_browser.py), so the toggle gets the click event itself.
    page.locator("#ghostToggle").dispatch_event("click")
    page.wait_for_function(
        "Number(document.getElementById('ghostStatus').dataset.updates) >= 3"
        " && document.getElementById('ghostStatus').textContent.includes('phase')",
        timeout=90000,
    )
    # Drive a little (key S: toward the viewer), and the ghost keeps following in sim time.
    page.evaluate("document.activeElement && document.activeElement.blur()")  # keys to the page
    t0 = session.latest().t
    updates0 = app.state.bm.ghost.updates
    page.keyboard.down("s")
    _wait(lambda: session.latest().t > t0 + 1.0, 30, "1 s of sim time with S held")
    page.keyboard.up("s")
    _wait(lambda: app.state.bm.ghost.updates >= updates0 + 2, 30, "two more ghost updates")
    _wait(lambda: ui.ghost.shown is not None, 30, "the ghost drawn")
    names = set(ui.server.scene._handle_from_node_name)
    assert set(GHOST_NODES) <= names, sorted(n for n in names if "ghost" in n)
    mean, band = ui.ghost.shown
    layout = session.world.scene.layout
    bracket = np.asarray(session.latest().bracket[:3])
    assert np.linalg.norm(mean[0] - bracket) < 0.08  # starts near the bracket (frame check)
    assert np.linalg.norm(mean[-1][:2] - np.asarray(layout.fixture_xy)) < 0.02  # over the pegs
    assert mean[-1][2] < layout.peg_tip_z_m + 0.02  # down at the pegs, not above them
    assert band.max() > 5e-4 and np.all(band >= 0)
    drawn = "window.bimanual.quality.drawn"
    n = page.evaluate(drawn)
    page.wait_for_function(f"{drawn} > {n} + 3", timeout=60000)  # the view drew the ghost
    screenshot(page, "ghost_path")
    page.locator("#ghostToggle").dispatch_event("click")
    page.wait_for_function("document.getElementById('ghostStatus').textContent === 'off'")
    _wait(lambda: ui.ghost.shown is None, 30, "the ghost removed")
    assert not set(GHOST_NODES) & set(ui.server.scene._handle_from_node_name)
    page.locator("#modes button[data-mode=idle]").dispatch_event("click")


def test_replay_phase_rises_along_a_successful_demo(page, live) -> None:
    """The model's phase, inferred once in the background along the replayed demo, is shown at
    the scrubber's cursor: 0 at the start, rising, near 1 at the end."""
    app = live[1]
    demo = app.state.bm.catalog.list_demos()[0]
    assert demo.success
    page.evaluate(f"window.bimanual.replay.load({demo.id})")
    page.wait_for_function(
        "document.getElementById('replayPhaseOut').textContent.startsWith('φ')", timeout=60000
    )
    duration = page.evaluate("window.bimanual.replay.status.duration")
    phases = [_phase_at(page, round(f * duration, 2)) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
    assert phases[0] < 0.05 and phases[-1] > 0.95, phases
    assert all(b > a for a, b in itertools.pairwise(phases[:-1])), phases  # rising throughout
    assert phases[-1] >= phases[-2], phases
    assert app.state.bm.phases.computed == 1
    screenshot(page, "replay_phase", "#replayBar")
    page.evaluate("window.bimanual.replay.control('live')")


def _phase_at(page, t: float) -> float:
    page.evaluate(f"window.bimanual.replay.control('seek', {{ t: {t} }})")
    page.wait_for_function(
        f"Math.abs(window.bimanual.replay.status.t - {t}) < 0.011"
        " && window.bimanual.replayPhase.value !== null",
        timeout=10000,
    )
    return float(page.evaluate("window.bimanual.replayPhase.value.phase_mean"))


def test_a_finished_run_replays_with_its_phase_trace(page, live) -> None:
    """A policy run leaves its states and phase trace; ⟲ in the runs table replays it in the
    same bar, with the phase the run estimated at the cursor."""
    app = live[1]
    session, catalog = app.state.bm.session, app.state.bm.catalog
    session.reset(seed=11)  # a fresh start pose for the run, the same one every time
    started = page.evaluate(f"window.bimanual.learn.run({_model_id(live)})")
    assert started is not None, page.evaluate("window.bimanual.learn.runError")
    # the run's row is completed by its end hook, after the session stops running it (a wait
    # on the row, not on the session's active run: that may come and go between two polls)
    _wait(lambda: catalog.get_run(started["id"]).outcome is not None, 240, "the run's outcome")
    for w in session.run_traces.writers:
        w.join(30)
    run = catalog.get_run(started["id"])
    assert run.outcome == "success", run
    page.evaluate("window.bimanual.showTab('learn')")
    page.evaluate("window.bimanual.learn.refreshRuns()")
    button = page.locator(f'#runTable tbody tr[data-id="{run.id}"] button')
    button.wait_for()
    button.dispatch_event("click")
    page.wait_for_function(
        f"window.bimanual.replay.status?.run_id === {run.id}"
        " && document.getElementById('replayPhaseOut').textContent.startsWith('φ')",
        timeout=30000,
    )
    assert f"run #{run.id}" in page.locator("#replayTime").inner_text()
    duration = page.evaluate("window.bimanual.replay.status.duration")
    assert duration == pytest.approx(run.duration_s, abs=0.1)
    start, middle, end = (_phase_at(page, round(f * duration, 2)) for f in (0.0, 0.5, 1.0))
    assert start < 0.05 < middle < end and end >= 0.95, (start, middle, end)
    screenshot(page, "replay_run_phase", "#replayBar")
    page.evaluate("window.bimanual.replay.control('live')")
