"""The paced reference phase (learning.pacer) and the EnBIP policy that reads its control there."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from learning.enbip import EnBIP
from learning.errors import ConfigError
from learning.pacer import ReferencePacer
from learning.policy import EnBIPPolicy


def test_pacer_starts_at_the_estimate_and_runs_at_the_rate_while_tethered() -> None:
    p = ReferencePacer(rate=0.1, lead_s=2.0)  # lead Δ = 0.2
    assert p.step(0.3, 0.5) == pytest.approx(0.3)
    # The estimate stalls at 0.3: φ_r runs on at 0.1 /s until it leads by Δ, then stays there.
    phases = [p.step(0.3, 0.5) for _ in range(6)]
    assert phases == pytest.approx([0.35, 0.40, 0.45, 0.50, 0.50, 0.50])


def test_pacer_never_falls_behind_the_estimate_and_never_passes_one() -> None:
    p = ReferencePacer(rate=0.1, lead_s=2.0)
    p.step(0.2, 0.1)
    assert p.step(0.6, 0.1) == pytest.approx(0.6)  # a robot ahead of its reference: followed
    assert p.step(0.95, 1.0) == pytest.approx(0.95)  # 0.6 + 0.1 is behind: the estimate
    assert p.step(1.3, 1.0) == 1.0
    p.reset()
    assert p.step(-0.2, 1.0) == 0.0  # restarted at the (clipped) estimate


def test_a_small_hold_stops_the_pace() -> None:
    p = ReferencePacer(rate=0.1, lead_s=10.0)
    p.step(0.4, 0.1)
    held = [p.step(0.4, 0.1, hold=1e-3) for _ in range(100)]  # 10 s held
    assert held[-1] - 0.4 == pytest.approx(10.0 * 0.1 * 1e-3)
    assert p.step(0.4, 1.0) == pytest.approx(held[-1] + 0.1)


@pytest.mark.parametrize(
    "kw",
    [
        {"rate": 0.0, "lead_s": 1.0},
        {"rate": 0.1, "lead_s": -1.0},
        {"rate": 0.1, "lead_s": math.nan},
    ],
)
def test_pacer_rejects_a_non_positive_rate_or_lead(kw: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="expected a positive"):
        ReferencePacer(**kw)


def test_pacer_rejects_a_lead_that_is_not_a_number() -> None:
    """A model file's settings are not typed: "2 s" must fail as a ConfigError, not TypeError."""
    want = "pacer: expected numbers for rate [1/s] and reference_lead_s [s], got 0.1 and '2 s'"
    with pytest.raises(ConfigError, match=re.escape(want)):
        ReferencePacer(rate=0.1, lead_s="2 s")  # type: ignore[arg-type]


def _model() -> EnBIP:
    """Two demos of one observed ramp with a dwell in its middle and one latent copy of it."""
    t = np.linspace(0.0, 1.0, 101)
    ramp = np.interp(t, [0.0, 0.4, 0.6, 1.0], [0.0, 0.4, 0.4, 0.8])
    demos = [np.stack([ramp * k, ramp * k], axis=1) for k in (1.0, 1.05)]
    return EnBIP.fit(demos, dim_names=("y", "ref"), n_basis=12, dt=0.1)


def test_paced_policy_reads_its_control_ahead_of_a_stalled_estimate() -> None:
    model = _model()
    paced = EnBIPPolicy(model, observed=("y",), controls=("ref",), reference_lead_s=3.0, seed=1)
    plain = EnBIPPolicy(model, observed=("y",), controls=("ref",), seed=1)
    t = np.linspace(0.0, 1.0, 101)
    ramp = np.interp(t, [0.0, 0.4, 0.6, 1.0], [0.0, 0.4, 0.4, 0.8])
    # A robot that follows the demo into its dwell (y = 0.4) and stays there: 12 s of 0.1 s steps.
    for k in range(120):
        y = np.array([ramp[min(k, 45)]])
        out_p, out_e = paced.act(y, 0.1), plain.act(y, 0.1)
        assert out_e.phase_mean == out_p.phase_mean  # one filter, one estimate
        assert out_p.phase_mean <= paced.last_reference_phase <= out_p.phase_mean + 0.3 + 1e-12
    est = out_p.phase_mean
    assert 0.4 < est < 0.7  # the estimate stalls in the dwell: nothing moves
    v_bar = float(np.mean(1.0 / model.durations))  # 0.1 /s: the lead Δ = 3 s × v̄ = 0.3
    assert paced.last_reference_phase == pytest.approx(est + 3.0 * v_bar)
    assert out_p.reference_phase == paced.last_reference_phase  # what the episode reports
    assert plain.last_reference_phase == est
    assert out_e.control[0] < 0.45  # read at the estimate: still in the dwell
    assert out_p.control[0] > 0.55  # paced: the reference has left it
