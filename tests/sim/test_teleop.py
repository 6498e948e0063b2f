"""The page's input path in `sim.teleop`: the page's copies agree, clamping, dead-man."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from sim import teleop

PAGE_JS = Path(__file__).resolve().parents[2] / "web" / "static" / "spacemouse.js"
PAGE_HTML = PAGE_JS.parent / "index.html"


def _js_const(name: str) -> float:
    m = re.search(rf"export const {name} = ([0-9.]+);", PAGE_JS.read_text())
    assert m is not None, f"{name} not found in {PAGE_JS}"
    return float(m.group(1))


def test_page_constants_match_the_one_definition() -> None:
    assert _js_const("MAX_LINEAR") == teleop.PAGE_MAX_LINEAR_MPS
    assert _js_const("MAX_ANGULAR") == teleop.PAGE_MAX_ANGULAR_RPS
    assert _js_const("SEND_HZ") == teleop.PAGE_SEND_HZ
    slider = re.search(r'id="speed"[^>]*min="([0-9.]+)" max="([0-9.]+)"[^>]*value="([0-9.]+)"',
                       PAGE_HTML.read_text())  # fmt: skip
    assert slider is not None
    lo, hi, value = map(float, slider.groups())
    assert (lo, hi) == teleop.PAGE_SPEED_RANGE and value == teleop.PAGE_SPEED_DEFAULT


def test_server_defaults_come_from_sim() -> None:
    from server.settings import SessionConfig
    from server.spacemouse import SpaceMouseConfig
    from sim.scene import SceneConfig

    cfg = SessionConfig(scene=SceneConfig())
    assert cfg.twist_timeout_s == teleop.TWIST_TIMEOUT_S
    assert (cfg.max_linear_mps, cfg.max_angular_rps) == (
        teleop.TWIST_LIMIT_LINEAR_MPS,
        teleop.TWIST_LIMIT_ANGULAR_RPS,
    )
    assert (cfg.drag_stiffness, cfg.drag_max) == (teleop.DRAG_STIFFNESS, teleop.DRAG_MAX)
    sm = SpaceMouseConfig()
    assert (sm.max_linear_mps, sm.max_angular_rps) == (
        teleop.PAGE_MAX_LINEAR_MPS,
        teleop.PAGE_MAX_ANGULAR_RPS,
    )


def test_page_twist_clamps_each_axis_and_scales_by_the_slider() -> None:
    v = teleop.page_twist(np.array([2.0, -0.5, 0.0, 0.0, -3.0, 0.25]), speed=0.5)
    np.testing.assert_allclose(v, [0.04, -0.02, 0.0, 0.0, -0.2, 0.05], atol=1e-12)
    assert teleop.twist_accepted(teleop.page_twist(np.ones(6), speed=1.0))
    with pytest.raises(ValueError, match="speed"):
        teleop.page_twist(np.zeros(6), speed=1.5)


def test_dead_man_zeroes_a_stale_twist() -> None:
    held = teleop.DeadManTwist()
    held.receive(np.full(6, 0.01), t=1.0)
    assert held.current(1.0 + teleop.TWIST_TIMEOUT_S - 1e-3)[0] == 0.01
    assert not held.current(1.0 + teleop.TWIST_TIMEOUT_S + 1e-3).any()
