"""Reference feed-forward: ṗ_d from successive setpoints, first-order hold between them."""

from __future__ import annotations

import numpy as np
import pytest

from sim.ik import pose_error, quat_exp, quat_mul
from sim.planner import reset_world
from sim.reference_ff import ReferenceFeedForward

DT = 0.002  # control step [s]
EVERY = 5  # a setpoint every 5 control ticks (100 Hz policy)


def _pose(t: float, v: np.ndarray, T0: np.ndarray) -> np.ndarray:
    """T0 moved at constant world twist v (6,) for t [s], shape (n, 7)."""
    T = T0.copy()
    T[:, :3] += t * v[:3]
    T[:, 3:] = quat_mul(quat_exp(np.tile(t * v[3:], (len(T0), 1))), T0[:, 3:])
    return T


def test_constant_twist_is_recovered_and_held_between_setpoints() -> None:
    v = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.3])  # [m/s, rad/s]
    T0 = np.array([[0.4, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0], [0.4, -0.1, 0.3, 0.0, 1.0, 0.0, 0.0]])
    ff = ReferenceFeedForward(2)
    ref = T0.copy()
    for k in range(40):
        t = k * DT
        if k % EVERY == 0:
            ref[:] = _pose(t, v, T0)  # a new setpoint
        vel = ff.tick(ref, t, DT)
        if k >= EVERY:  # from the second setpoint on: ṗ_d is the twist
            np.testing.assert_allclose(vel, np.tile(v, (2, 1)), atol=1e-9)
        if k > EVERY and k % EVERY:  # in between: the target moves on with it
            np.testing.assert_allclose(pose_error(ref, _pose(t, v, T0)), 0.0, atol=1e-9)


def test_first_setpoint_and_pauses_give_zero_and_stop_the_extrapolation() -> None:
    ff = ReferenceFeedForward(1, max_gap_s=0.05)
    ref = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    assert not ff.tick(ref, 0.0, DT).any()  # nothing to difference yet
    ref[0, 0] = 0.001
    assert ff.tick(ref, 0.01, DT)[0, 0] == pytest.approx(0.1)
    for j in range(1, 100):  # no new setpoint: moves on for max_gap_s, then holds
        t = 0.01 + j * DT
        ff.tick(ref, t, DT)
    assert not ff.vel.any()
    assert 0.001 + 0.1 * (0.05 - 2 * DT) <= ref[0, 0] <= 0.001 + 0.1 * 0.05 + 1e-12
    held = ref.copy()
    ff.tick(ref, t + DT, DT)
    np.testing.assert_array_equal(ref, held)
    ref[0, 0] += 0.01  # after a pause: restart, no velocity from across it
    assert not ff.tick(ref, t + 1.0, DT).any()


def test_world_tracks_a_scripted_reference_closer_with_feed_forward() -> None:
    """Same scripted insertion: median lag while moving ≥ 5 mm at ṗ_d = 0, < 2 mm fed forward."""
    from sim.planner import scripted_insertion
    from sim.scene import SceneConfig
    from sim.world import World

    median_lag = {}
    for ff in (False, True):
        world = World(SceneConfig(scene="single", tolerance_mm=5.0), reference_feedforward=ff)
        reset_world(world, seed=1)
        lag: list[float] = []
        ref_prev: list[np.ndarray] = [world.admittance.ref.copy()]

        def tick(w: World, lag=lag, ref_prev=ref_prev) -> None:
            if np.linalg.norm(w.admittance.ref[0, :3] - ref_prev[0][0, :3]) > 1e-5:
                lag.append(float(np.linalg.norm(w.tcp_poses()[0, :3] - w.admittance.ref[0, :3])))
            ref_prev[0] = w.admittance.ref.copy()

        assert scripted_insertion(world, np.random.default_rng(1), duration_s=6.0, on_tick=tick)
        median_lag[ff] = float(np.median(lag))
    assert median_lag[False] > 0.005 and median_lag[True] < 0.002, median_lag
