"""Idle lead-in and tail trimming of recorded demos (sim.trim)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.dataset import Demo, reference_actions
from sim.trim import TrimConfig, TrimConfigError, active_samples, trim_idle

RATE = 50.0


def _demo(
    still_before_s: float, move_s: float, still_after_s: float, *, release_at: int | None = None
) -> Demo:
    """A single-arm demo: still, then the bracket and reference move +x at 2 cm/s, still."""
    n0, n1, n2 = (round(x * RATE) for x in (still_before_s, move_s, still_after_s))
    n = n0 + n1 + n2
    x = np.concatenate(
        [np.zeros(n0), np.arange(1, n1 + 1) * 0.02 / RATE, np.full(n2, n1 * 0.02 / RATE)]
    )
    pose = np.zeros((n, 7))
    pose[:, 0], pose[:, 3] = x, 1.0
    grasped = np.ones((n, 1))
    if release_at is not None:
        grasped[release_at:] = 0.0
    obs = {
        "bracket_pose": pose.astype(np.float32),
        "ref_pose": pose.astype(np.float32),
        "grasped": grasped.astype(np.float32),
        "joint_pos": np.zeros((n, 6), np.float32),
        "time": (np.arange(n) / RATE).astype(np.float32)[:, None],
    }
    actions, scale, offset = reference_actions(obs["ref_pose"])
    attrs = {"rate_hz": RATE, "t_start": 10.0, "action_scale": scale, "action_offset": offset,
             "mode_changes": [[0.0, "idle"], [0.5, "space_mouse"]]}  # fmt: skip
    return Demo(obs=obs, actions=actions, states=np.arange(n, dtype=float)[:, None], attrs=attrs)


def test_lead_in_and_tail_are_cut_to_the_kept_margin() -> None:
    demo = _demo(2.0, 1.0, 3.0)
    out = trim_idle(demo, TrimConfig(keep_s=0.2))
    # 0.2 s kept either side of the 1 s of motion (its first step starts at 2.0 s − 1 sample)
    assert out.obs["time"][-1, 0] == pytest.approx(0.2 + 1.0 + 0.2, abs=1 / RATE + 1e-6)
    assert out.obs["time"][0, 0] == 0.0
    lead, tail = out.attrs["trimmed_s"]
    assert lead == pytest.approx(2.0 - 1 / RATE - 0.2, abs=1e-6)
    assert tail == pytest.approx(2.8, abs=1 / RATE + 1e-6)
    assert out.attrs["t_start"] == pytest.approx(10.0 + lead)
    assert out.attrs["mode_changes"] == [[0.0, "idle"], [0.0, "space_mouse"]]
    assert out.states[0, 0] == round(lead * RATE) and len(out.states) == out.n_samples
    assert np.all(out.actions[-1] == 0.0) and out.n_samples == len(out.obs["bracket_pose"])
    # the motion itself is intact: same displacement
    span = out.obs["bracket_pose"][-1, 0] - out.obs["bracket_pose"][0, 0]
    assert span == pytest.approx(0.02, abs=1e-6)


def test_a_release_after_the_motion_is_kept() -> None:
    demo = _demo(0.5, 1.0, 3.0, release_at=round(3.0 * RATE))  # open the grippers 1.5 s later
    active = active_samples(demo, 0.003)
    assert active[round(3.0 * RATE)] and not active[round(2.5 * RATE)]
    out = trim_idle(demo, TrimConfig(keep_s=0.3))
    assert out.obs["grasped"][-1, 0] == 0.0  # the release survived
    # from 0.3 s before the motion's first step to 0.3 s after the release at 3.0 s
    assert out.obs["time"][-1, 0] == pytest.approx(3.3 - (0.5 - 1 / RATE - 0.3), abs=1e-5)


def test_nothing_to_trim_or_disabled_keeps_the_demo() -> None:
    still = _demo(2.0, 0.0, 0.0)
    assert trim_idle(still, TrimConfig()) is still  # no motion at all: kept whole
    demo = _demo(1.0, 1.0, 1.0)
    assert trim_idle(demo, TrimConfig(enabled=False)) is demo


def test_bad_settings_are_named() -> None:
    with pytest.raises(TrimConfigError, match="keep_s must be in"):
        TrimConfig(keep_s=-1.0)
