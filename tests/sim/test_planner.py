"""Planner: Bézier/min-jerk maths, pick-up, scripted insertion, obstruction, success."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.planner import (
    InsertionTiming,
    PlannerError,
    _min_jerk1,
    bezier,
    bezier_coefficients,
    insertion_path,
    min_jerk,
    reset_world,
    scripted_insertion,
)
from sim.scene import SceneConfig
from sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    return World(SceneConfig(scene="single", tolerance_mm=1.0))


def test_min_jerk_boundary_conditions() -> None:
    tau = np.linspace(0, 1, 1001)
    s = min_jerk(tau)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    h = 1e-4
    for t in (0.0, 1.0):  # zero velocity at both ends
        assert abs(float(min_jerk(t + h) - min_jerk(t - h))) / (2 * h) < 1e-6


def test_bezier_interpolates_end_points_and_tangents() -> None:
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 1.0]])
    np.testing.assert_allclose(bezier(P, 0.0), P[0])
    np.testing.assert_allclose(bezier(P, 1.0), P[3])
    h = 1e-6
    np.testing.assert_allclose((bezier(P, h) - bezier(P, 0.0)) / h, 3 * (P[1] - P[0]), atol=1e-4)


def test_power_basis_matches_bezier_and_scalar_min_jerk_matches() -> None:
    rng = np.random.default_rng(0)
    P = rng.normal(size=(4, 3))
    C = bezier_coefficients(P)
    for s in np.linspace(0, 1, 7):
        np.testing.assert_allclose(C[0] + s * C[1] + s * s * C[2] + s**3 * C[3], bezier(P, s))
        assert _min_jerk1(float(s)) == pytest.approx(float(min_jerk(s)))
    assert _min_jerk1(-0.5) == 0.0 and _min_jerk1(1.5) == 1.0


def test_timing_rejects_too_short_durations() -> None:
    with pytest.raises(PlannerError, match=r"expected duration_s >= 3 s, got 1\.0"):
        InsertionTiming.for_duration(1.0)


def test_timing_split_and_overlap() -> None:
    t = InsertionTiming.for_duration(9.1, approach_end=0.85, descent_start=0.7)
    assert (t.approach, t.descent, t.overlap) == pytest.approx((6.8, 2.4, 1.2))
    assert t.active == pytest.approx(8.0)
    assert InsertionTiming.for_duration(9.1) == t  # the default profile overlaps
    seq = InsertionTiming.for_duration(9.1, approach_end=0.7, descent_start=0.7)
    assert seq.overlap == 0.0 and seq.active == pytest.approx(8.0)
    with pytest.raises(PlannerError, match="expected 0 < descent_start <= approach_end < 1"):
        InsertionTiming.for_duration(9.0, approach_end=0.6, descent_start=0.7)


def test_overlapping_descent_lowers_the_bracket_while_it_still_moves_sideways(
    world: World,
) -> None:
    """approach_end 0.85 / descent_start 0.7: between 72 and 78 % of the active time the
    reference moves sideways and down at once; sequential timing has it dwell above the pegs."""
    speeds = {}
    for name, timing in {
        "overlap": InsertionTiming.for_duration(6.0),
        "sequential": InsertionTiming.for_duration(6.0, approach_end=0.7, descent_start=0.7),
    }.items():
        reset_world(world, seed=1)
        refs: list[np.ndarray] = []
        ok = scripted_insertion(
            world, np.random.default_rng(1), timing=timing,
            on_tick=lambda w, refs=refs: refs.append(w.bracket_reference()[:3]),
        )  # fmt: skip
        assert ok and world.success()
        r = np.array(refs[: round(timing.active / world.control_dt)])
        v = np.diff(r, axis=0) / world.control_dt
        k = np.arange(len(v)) / len(v)
        speeds[name] = np.linalg.norm(v[:, :2], axis=1), -v[:, 2], k
    xy, down, k = speeds["overlap"]
    both = (k > 0.72) & (k < 0.78)
    assert xy[both].min() > 2e-3 and down[both].min() > 2e-3  # [m/s]: sideways and down
    xy, down, k = speeds["sequential"]
    assert np.linalg.norm([xy[np.argmin(abs(k - 0.7))], down[np.argmin(abs(k - 0.7))]]) < 1e-3


def test_insertion_paths_vary_with_rng_and_repeat_with_seed(world: World) -> None:
    reset_world(world, seed=0)
    a, above, seat = insertion_path(world, np.random.default_rng(1))
    b, _, _ = insertion_path(world, np.random.default_rng(1))
    c, _, _ = insertion_path(world, np.random.default_rng(2))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[1:3] - c[1:3]).max() > 1e-3  # curvature differs
    np.testing.assert_allclose(a[0], world.bracket_reference()[:3])
    assert above[2] > seat[2]
    np.testing.assert_allclose(above[:2], world.scene.layout.fixture_xy)


def test_scripted_insertion_succeeds_with_monotone_phase(world: World) -> None:
    reset_world(world, seed=1)
    phases: list[float] = []
    ok = scripted_insertion(
        world,
        np.random.default_rng(1),
        duration_s=6.0,
        on_tick=lambda w: phases.append(w.observe().phase_gt),
    )
    assert ok and world.success() and world.inserted() and not world.grasped
    p = np.array(phases)
    assert not np.isnan(p).any() and p[0] < 0.01 and p[-1] == 1.0
    assert np.all(np.diff(p) >= 0)
    assert len(p) == pytest.approx(6.0 / world.control_dt, abs=5)


def test_obstruction_stops_the_insertion(world: World) -> None:
    reset_world(world, seed=1)
    world.set_obstruction(True)
    try:
        ok = scripted_insertion(world, np.random.default_rng(1), duration_s=6.0)
        assert not ok and not world.inserted()
        assert world.grommet_offsets()[:, 2].max() > 0.02  # held up by the block
    finally:
        world.set_obstruction(False)
    assert not world.obstruction
    assert math.isnan(world.phase_gt) or world.phase_gt == 1.0
