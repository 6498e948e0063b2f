"""End to end in headless Chromium: a participant fills the TLX forms, an experimenter runs a block.

Serves a small FastAPI app (only the study router) with uvicorn in a thread on a free port.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest
import uvicorn

from server.study import tlx
from server.study.analysis import summary
from server.study.design import Condition, StudyConfig
from server.study.records import comparison_rows, tlx_rows
from server.study.store import StudyStore
from server.study.synth import SynthConfig, create_synthetic_study
from tests.study.conftest import make_app
from tests.web.live import CHROMIUM, CHROMIUM_ARGS, FUNCTIONAL

pytestmark = pytest.mark.browser


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, StudyStore]]:
    store = StudyStore(tmp_path_factory.mktemp("browser") / "catalog.sqlite3")
    port = _free_port()
    server = uvicorn.Server(
        uvicorn.Config(make_app(store), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            pytest.fail("uvicorn did not start within 20 s")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", store
    server.should_exit = True
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.fail(
            f"Chromium not found at {CHROMIUM}: install Debian's chromium package "
            "(apt-get install chromium); browser tests never skip"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
        yield b
        b.close()


def test_participant_fills_tlx_forms(served: tuple[str, StudyStore], browser) -> None:
    url, store = served
    cfg = StudyConfig(
        conditions=(Condition(method="kinesthetic"),),
        trials_per_condition=1,
        practice_per_method=False,
        weights_mode="once",
        seed=4,
    )
    sid = store.create_study("browser-tlx", cfg)
    store.add_participant(sid, "P01")
    store.start_next_block(sid, "P01")
    store.link_demo(sid, "P01", 1)

    page = browser.new_page(**FUNCTIONAL)
    page.set_default_timeout(15_000)
    page.goto(f"{url}/study/{sid}/participant/P01")
    page.wait_for_selector('[data-pair="14"]')
    assert page.locator("#instruction").inner_text().startswith("For each pair, choose")
    pairs = tlx.presented_pairs(store.progress(sid, "P01").presentation_seed)
    chosen = []
    for i, (left, right) in enumerate(pairs):
        winner = right if i % 3 == 0 else left
        chosen.append(winner)
        if i < 14:
            page.click(f'[data-pair="{i}"] [data-winner="{winner}"]')
    page.click("#submit")  # one pair unanswered
    a, b = pairs[14]
    page.wait_for_function("() => document.getElementById('form-error').textContent.length > 0")
    assert page.locator("#form-error").inner_text() == (
        f"expected 15 pairwise comparisons, got 14; unanswered pairs: ({a}, {b})"
    )
    page.click(f'[data-pair="14"] [data-winner="{chosen[14]}"]')
    page.click("#submit")

    page.wait_for_selector('[data-scale="mental"]')
    marks = {"mental": 65, "physical": 20, "temporal": 50, "performance": 0, "effort": 100}
    for s, v in marks.items():
        page.click(f'[data-subscale="{s}"][data-value="{v}"]')
    page.click("#submit")
    page.wait_for_function("() => document.getElementById('form-error').textContent.length > 0")
    assert page.locator("#form-error").inner_text() == "missing ratings for: frustration"
    page.click('[data-subscale="frustration"][data-value="35"]')
    page.click("#submit")
    page.wait_for_function(
        "() => document.getElementById('instruction').textContent.startsWith('All done')"
    )
    assert page.locator("#done").inner_text() == "Thank you, your answers were saved."
    page.close()

    rows = tlx_rows(store, sid)
    assert len(rows) == 1
    assert rows[0]["ratings"] == marks | {"frustration": 35}
    assert rows[0]["started_at"] is not None
    comps = comparison_rows(store, sid)
    assert [(c["left"], c["right"], c["winner"]) for c in comps] == [
        (l, r, w) for (l, r), w in zip(pairs, chosen, strict=True)
    ]
    assert all(c["answered_at"] is not None for c in comps)
    assert rows[0]["weights"] == tlx.tally(chosen)


def test_experimenter_creates_study_and_starts_block(
    served: tuple[str, StudyStore], browser
) -> None:
    url, store = served
    page = browser.new_page(**FUNCTIONAL)
    page.set_default_timeout(15_000)
    page.goto(f"{url}/study/")
    page.fill("#new-name", "browser-exp")
    page.fill("#new-trials", "2")
    page.click("#create-form button[type=submit]")
    page.wait_for_selector("#study-panel:not([hidden])")
    # the title is filled by the study fetch that follows (slow on a loaded machine)
    page.wait_for_function("() => document.getElementById('study-title').textContent !== ''")
    assert page.locator("#study-title").inner_text() == "browser-exp"
    page.fill("#new-code", "eve@example.com")
    page.click("#participant-form button[type=submit]")
    page.wait_for_function("() => document.getElementById('error').textContent.length > 0")
    assert page.locator("#error").inner_text() == (
        "participant code must not contain an e-mail address (studies store pseudonymous data only)"
    )
    for code in ("P01", "P02"):
        page.fill("#new-code", code)
        page.click("#participant-form button[type=submit]")
        page.wait_for_selector(f'tr[data-code="{code}"]')
    row = page.locator('tr[data-code="P02"]')
    assert "kinesthetic, standard start → Space-Mouse, standard start" in row.inner_text()
    row.locator('[data-action="start"]').click()
    page.wait_for_selector('tr[data-code="P02"] [data-action="practice"]')
    assert "practice run (kinesthetic, standard start), block 1" in (
        page.locator('tr[data-code="P02"]').inner_text()
    )
    sid = store.resolve("browser-exp")
    assert store.progress(sid, "P02").block_started
    assert not store.progress(sid, "P01").block_started
    page.close()


def test_experimenter_sees_report(served: tuple[str, StudyStore], browser) -> None:
    url, store = served
    sid = create_synthetic_study(store, "browser-synth", SynthConfig(participants=4, seed=2))
    page = browser.new_page(**FUNCTIONAL)
    page.set_default_timeout(20_000)
    page.goto(f"{url}/study/")
    page.wait_for_selector(f'#study-select option[value="{sid}"]', state="attached")
    page.select_option("#study-select", str(sid))
    page.wait_for_selector('tr[data-code="S04"]')
    # (practice, 3 trials, weights, TLX) + (practice, 3 trials, TLX)
    assert "11/11\tfinished" in page.locator('tr[data-code="S04"]').inner_text()
    page.click("#load-report")
    page.wait_for_selector('#report-table tr[data-metric="weighted"]')
    row = page.locator('#report-table tr[data-metric="weighted"]').inner_text()
    m = summary(store, sid)["metrics"]["weighted"]
    assert f"{m['mean']['space_mouse']:.2f} ± {m['std']['space_mouse']:.2f}" in row
    assert f"{m['mean']['kinesthetic']:.2f} ± {m['std']['kinesthetic']:.2f}" in row
    assert page.locator("#report-n").inner_text() == "4 participants"
    for name in ("tlx", "demos"):
        page.wait_for_function(
            f"() => {{ const i = document.getElementById('fig-{name}'); "
            "return i.complete && i.naturalWidth > 0; }"
        )
    widths = page.evaluate(
        "() => ['fig-tlx', 'fig-demos'].map((id) => document.getElementById(id).naturalWidth)"
    )
    assert widths == [900, 1000]
    page.close()
