"""A push triggered by the task, not the clock: ``over_pegs`` starts when the bracket arrives."""

from __future__ import annotations

import numpy as np
import pytest

from sim.bracket import PEG_HEIGHT_M, PEG_RADIUS_M, PLATE_THICKNESS_M, bracket_layout
from sim.disturbance import (
    OVER_PEGS_HEIGHT_M,
    OVER_PEGS_XY_M,
    DisturbanceError,
    Disturbances,
    DisturbanceSchedule,
    PushSpec,
    over_pegs,
)
from sim.planner import reset_world, scripted_insertion
from sim.scene import SceneConfig
from sim.world import World


def _pose_over_pegs(scene: str, *, above_tips_m: float, dx: float = 0.0, yaw: float = 0.0):
    """Bracket pose (7,) centred over the fixture, plate bottom ``above_tips_m`` over the tips."""
    L = bracket_layout(scene, 5.0)  # type: ignore[arg-type]
    tip_z = L.peg_tip_z_m
    z = tip_z + above_tips_m + PLATE_THICKNESS_M / 2
    q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    return L, np.array([L.fixture_xy[0] + dx, L.fixture_xy[1], z, *q])


@pytest.mark.parametrize("scene", ["single", "bimanual"])
def test_over_pegs_means_aligned_over_every_peg_and_just_above_the_tips(scene: str) -> None:
    H, XY = OVER_PEGS_HEIGHT_M, OVER_PEGS_XY_M
    L, T = _pose_over_pegs(scene, above_tips_m=H / 2)
    assert over_pegs(L, T)
    assert over_pegs(L, _pose_over_pegs(scene, above_tips_m=H - 1e-3)[1])
    assert not over_pegs(L, _pose_over_pegs(scene, above_tips_m=H + 1e-3)[1])
    assert not over_pegs(L, _pose_over_pegs(scene, above_tips_m=H / 2, dx=XY + 1e-3)[1])
    assert over_pegs(L, _pose_over_pegs(scene, above_tips_m=H / 2, dx=XY - 1e-3)[1])
    # Turned about z: the outer grommets leave their pegs' axes (0.2 rad × ≥ 5 cm ≥ 1 cm).
    assert not over_pegs(L, _pose_over_pegs(scene, above_tips_m=H / 2, yaw=0.2)[1])
    assert pytest.approx(L.peg_tip_z_m - 0.02) == PEG_HEIGHT_M + PEG_RADIUS_M  # tips over fixture


def test_trigger_must_be_known() -> None:
    with pytest.raises(DisturbanceError, match=r"expected a trigger in \('time', 'over_pegs'\)"):
        PushSpec(trigger="later")  # type: ignore[arg-type]
    assert PushSpec(t_start=2.0, t_end=5.5).duration_s == pytest.approx(3.5)


@pytest.fixture(scope="module")
def world() -> World:
    return World(SceneConfig(scene="single"))


def test_an_over_pegs_push_starts_when_the_bracket_arrives_and_lasts_its_window(
    world: World,
) -> None:
    """Over a scripted insertion: the clock push starts at its window, the task push at the first
    tick after its window's start with the bracket over the pegs, for the window's length; a
    task push whose window opens after the insertion never starts."""
    reset_world(world, seed=3)
    t0 = world.time
    plan = Disturbances(
        pushes=(
            PushSpec(magnitude_n=1.0, t_start=1.0, t_end=2.0),
            PushSpec(magnitude_n=1.0, t_start=1.0, t_end=4.0, trigger="over_pegs"),
            PushSpec(magnitude_n=1.0, t_start=60.0, t_end=61.0, trigger="over_pegs"),
        )
    )
    schedule = DisturbanceSchedule(world, plan, t0=t0)
    seen: list[tuple[float, bool]] = []  # (run time, over the pegs) of every tick
    added: list[object] = []  # the world's push of the task trigger, as added

    def tick(w: World) -> None:
        seen.append((w.time - t0, over_pegs(w.scene.layout, w.bracket_pose())))
        schedule.update(w.time - t0)
        if schedule.started_t[1] is not None and not added:
            added.append(w.forces.pushes[-1])

    scripted_insertion(world, np.random.default_rng(3), on_tick=tick)
    clock, task, late = schedule.started_t
    assert clock == pytest.approx(1.0, abs=world.control_dt)
    assert late is None and schedule.forces_w[2] is None
    assert task is not None and task > 1.0
    before = [over for t, over in seen if 1.0 - 1e-9 <= t < task - 1e-9]
    assert before and not any(before)  # not over the pegs at any tick before it started
    assert dict(seen)[task]  # over them when it started
    f = schedule.forces_w[1]
    assert f is not None and f[2] == 0.0 and np.linalg.norm(f) == pytest.approx(1.0)
    (push,) = added
    assert push.t_start == pytest.approx(t0 + task)  # type: ignore[attr-defined]
    assert push.t_end - push.t_start == pytest.approx(3.0)  # type: ignore[attr-defined]
