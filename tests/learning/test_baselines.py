"""ProMP (fixed clock), ProMP + DTW and behaviour cloning behind the Policy protocol."""

from __future__ import annotations

import numpy as np
import pytest

from learning.bc import BCModel, BCPolicy
from learning.dtw import DTWClock, open_end_dtw_phase
from learning.enbip import EnBIP
from learning.errors import ConfigError, ShapeError
from learning.policy import EnBIPPolicy, Policy
from learning.promp import FixedClock, ProMP, ProMPPolicy

OBS = ("y[0]", "y[1]")
CTRL = ("y[2]", "y[3]")


@pytest.fixture(scope="module")
def promp(model: EnBIP) -> ProMP:
    return ProMP.from_base(model)


def test_promp_conditioning_shrinks_variance_on_observed_dims(promp: ProMP, demos) -> None:
    Y = demos[0][20]
    phi = 0.5
    y = Y[len(Y) // 2, :2]
    B = promp.spec.n_basis
    Phi = promp.spec.evaluate(phi)[0]
    mu, cov = promp.condition(phi, np.array([0, 1]), y)

    def value_var(cov: np.ndarray, d: int) -> float:
        blk = cov[d * B : (d + 1) * B, d * B : (d + 1) * B]
        return float(Phi @ blk @ Phi)

    for d in (0, 1):
        assert value_var(cov, d) < 0.1 * value_var(promp.cov_w, d)
        value = mu[d * B : (d + 1) * B] @ Phi + promp.base.offset[d]
        assert abs(value - y[d]) < 3 * np.sqrt(promp.base.R[d]) + 0.01
    assert np.all(np.linalg.eigvalsh(promp.cov_w - cov) > -1e-9)  # Σ⁺ ≤ Σ


def test_promp_policy_matches_condition_and_uses_a_fixed_clock(promp: ProMP, demos) -> None:
    pol = ProMPPolicy(promp, observed=OBS, controls=CTRL, seed=3)
    assert isinstance(pol.clock, FixedClock)
    lo, hi = promp.base.durations.min(), promp.base.durations.max()
    assert lo <= pol.clock.duration <= hi
    y = demos[0][20][100, :2]
    for _ in range(99):
        pol.act(y, 0.01)
    out = pol.act(y, 0.01)
    phi = 1.0 / pol.clock.duration  # 100 steps of 0.01 s
    assert out.phase_mean == pytest.approx(phi)
    mu, _ = promp.condition(phi, np.array([0, 1]), y)
    B = promp.spec.n_basis
    expect = mu.reshape(4, B)[2:] @ promp.spec.evaluate(phi)[0] + promp.base.offset[2:]
    np.testing.assert_allclose(out.control, expect, rtol=1e-9, atol=1e-12)
    durations = []
    for s in range(200):
        pol.reset(seed=s)
        durations.append(pol.clock.duration)
    assert min(durations) >= lo and max(durations) <= hi
    assert np.ptp(durations) > 0.8 * (hi - lo)  # spread uniformly across the demo durations


def test_open_end_dtw_reads_the_phase_of_a_prefix() -> None:
    K = 101
    ref = np.stack([np.linspace(0, 1, K), np.sin(np.linspace(0, 3, K))], 1)
    for n in (10, 40, 101):
        assert open_end_dtw_phase(ref[:n], ref) == pytest.approx((n - 1) / (K - 1))
    slow = np.repeat(ref[:51], 3, axis=0)  # same path at a third of the speed
    assert open_end_dtw_phase(slow, ref) == pytest.approx(0.5)
    with pytest.raises(ShapeError, match="DTW: expected prefix"):
        open_end_dtw_phase(np.zeros((3, 2)), np.zeros((5, 3)))


def test_dtw_ties_on_a_stationary_stretch_resolve_forward() -> None:
    ref = np.concatenate([np.linspace(0, 1, 50), np.ones(50), np.linspace(1, 2, 50)])[:, None]
    prefix = ref[:50] + 1e-3
    assert open_end_dtw_phase(prefix, ref) == pytest.approx(49 / 149, abs=0.01)
    # near-ties move the estimate forward into the flat stretch, never beyond its end
    later = [open_end_dtw_phase(prefix, ref, tie_rtol=r) * 149 for r in (0.05, 0.2, 1.0)]
    assert 49 < later[0] < later[1] <= later[2] <= 100


def test_dtw_clock_tracks_a_held_out_demo(promp: ProMP, demos) -> None:
    Y, truth = demos[0][20], demos[1][20]
    ref = promp.base.mean_trajectory(np.linspace(0, 1, 200))[:, :2]
    clock = DTWClock(ref, scale=ref.std(0), offset=ref.mean(0),
                     mean_duration=float(promp.base.durations.mean()), every=10)  # fmt: skip
    clock.reset(np.random.default_rng(0))
    phase = np.array([clock.update(y, 0.01) for y in Y[:, :2]])
    assert np.mean(np.abs(phase - truth)) < 0.05


def test_bc_learns_the_next_control(task, demos) -> None:
    names = task.dim_names()
    bc = BCModel.fit(demos[0][:20], dim_names=names, observed=OBS, controls=CTRL, max_iter=40,
                     hidden=(32, 32), max_samples=4000, seed=0)  # fmt: skip
    Y = demos[0][20]
    pred = bc.predict(Y[:-1, :2])
    err = np.mean((pred[:, :2] - Y[1:, 2:]) ** 2)
    # The map from two observed dims to the latent ones is partly ambiguous (multi-valued in
    # phase), so BC cannot be exact; it must still beat the constant mean predictor clearly.
    assert err < 0.4 * np.mean((Y[1:, 2:] - Y[1:, 2:].mean(0)) ** 2)
    pol = BCPolicy(bc)
    out = pol.act(Y[0, :2], 0.01)
    assert out.control.shape == (2,) and np.isnan(out.phase_var) and 0 <= out.phase_mean <= 1


def test_all_policies_satisfy_the_protocol_and_reject_bad_input(model: EnBIP, promp) -> None:
    pols = [
        EnBIPPolicy(model, observed=OBS, controls=CTRL),
        ProMPPolicy(promp, observed=OBS, controls=CTRL),
    ]
    for pol in pols:
        assert isinstance(pol, Policy)
        pol.reset(seed=1)
        out = pol.act(np.zeros(2), 0.01)
        assert out.control.shape == (2,)
        with pytest.raises(
            ShapeError, match=rf"{pol.name}: expected an observation of shape \(2,\)"
        ):
            pol.act(np.zeros(3), 0.01)
        with pytest.raises(ConfigError, match=rf"{pol.name}: expected a positive step dt"):
            pol.act(np.zeros(2), 0.0)
