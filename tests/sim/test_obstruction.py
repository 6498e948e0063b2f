"""The obstruction block stops the descending bracket above the pegs; "backwards" push direction."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import pytest

from sim.bracket import (
    OBSTRUCTION_ABOVE_PEGS_M,
    OBSTRUCTION_GAP_M,
    PLATE_THICKNESS_M,
    bracket_layout,
    obstruction_half_size,
)
from sim.disturbance import BACKWARDS_MIN_DIST_M, backwards_xy
from sim.planner import reset_world, scripted_insertion
from sim.scene import SceneConfig
from sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    return World(SceneConfig(scene="bimanual"))


def _plate_above_tips(w: World) -> float:
    """Height of the plate bottom above the peg tips [m] (level bracket)."""
    return float(w.bracket_pose()[2] - PLATE_THICKNESS_M / 2 - w.scene.layout.peg_tip_z_m)


def _obstruction_force(w: World) -> float:
    """Total normal contact force between the obstruction block and anything [N]."""
    gid = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "obstruction")
    f6 = np.zeros(6)
    total = 0.0
    for i in range(w.data.ncon):
        c = w.data.contact[i]
        if gid in (c.geom1, c.geom2):
            mujoco.mj_contactForce(w.model, w.data, i, f6)
            total += f6[0]
    return total


def _insert(w: World, on_tick: Callable[[World], None]) -> bool:
    return scripted_insertion(w, np.random.default_rng(1), on_tick=on_tick)


def test_obstruction_stops_the_descent_above_the_pegs(world: World) -> None:
    reset_world(world, seed=1)
    world.set_obstruction(True)
    first_contact: list[float] = []
    force: list[float] = []

    def tick(w: World) -> None:
        f = _obstruction_force(w)
        if f > 0 and not first_contact:
            first_contact.append(w.phase_gt)
        if w.phase_gt == 1.0 and w.grasped:
            force.append(f)

    try:
        assert not _insert(world, tick)
        assert not world.inserted()
        # The bracket rests on the block, grommets OBSTRUCTION_ABOVE_PEGS_M above the peg tips.
        assert _plate_above_tips(world) == pytest.approx(OBSTRUCTION_ABOVE_PEGS_M, abs=1.5e-3)
        # Met during the descent (phase > 0.7), not while passing over it on the approach.
        assert first_contact and first_contact[0] > 0.7
        assert min(force) > 5.0  # [N] the arms press the bracket onto it while holding
        assert world.last_reset_reason == "reset (seed=1, pick_up=True)"  # no divergence
    finally:
        world.set_obstruction(False)


def test_removing_the_obstruction_lets_the_insertion_finish(world: World) -> None:
    reset_world(world, seed=1)
    world.set_obstruction(True)
    stalled: list[float] = []

    def tick(w: World) -> None:
        if w.obstruction and w.phase_gt >= 0.9:
            stalled.append(_plate_above_tips(w))
            w.set_obstruction(False)

    assert _insert(world, tick) and world.inserted() and world.success()
    assert stalled[0] == pytest.approx(OBSTRUCTION_ABOVE_PEGS_M, abs=1.5e-3)  # held until then
    assert world.grommet_offsets()[:, 2].max() < 0.006  # seated once it was gone


def test_obstruction_off_is_parked_and_the_scene_stays_solvable(world: World) -> None:
    reset_world(world, seed=1)
    world.set_obstruction(False)
    touched: list[float] = []
    assert _insert(world, lambda w: touched.append(_obstruction_force(w)))
    assert max(touched) == 0.0
    assert world.data.mocap_pos[world.scene.obstruction_mocap][2] < -10.0


def test_enabling_under_a_lower_bracket_stalls_it_where_it_is(world: World) -> None:
    """Enabled mid-descent (plate already on the pegs), the block rises to just below the plate."""
    reset_world(world, seed=1)
    seen: dict[str, float] = {}
    h = obstruction_half_size(world.scene.layout)

    def tick(w: World) -> None:
        if "z" not in seen and w.phase_gt >= 0.9:
            seen["z"] = float(w.grommet_offsets()[:, 2].min())  # plate bottom above the fixture
            w.set_obstruction(True)
            seen["top"] = float(w.data.mocap_pos[w.scene.obstruction_mocap][2] + h[2])

    try:
        assert not _insert(world, tick) and not world.inserted()
        assert _plate_above_tips(world) < 0  # it was caught on the pegs, below their tips
        fixture_top = world.scene.layout.seated_z_m - PLATE_THICKNESS_M / 2
        assert seen["top"] - fixture_top == pytest.approx(seen["z"] - OBSTRUCTION_GAP_M, abs=1e-3)
        assert world.grommet_offsets()[:, 2].min() == pytest.approx(seen["z"], abs=2e-3)
        assert world.last_reset_reason == "reset (seed=1, pick_up=True)"  # no divergence
    finally:
        world.set_obstruction(False)


@pytest.mark.parametrize("scene", ["bimanual", "single"])
def test_backwards_points_from_the_pegs_to_the_bracket(scene: str) -> None:
    L = bracket_layout(scene, 6.0)
    fixture = np.array(L.fixture_xy)
    np.testing.assert_allclose(backwards_xy(L, fixture + np.array([0.3, 0.4])), [0.6, 0.8])
    start = np.array(L.start_xy) - fixture
    # Over the pegs the direction to the bracket is undefined: the layout's is used.
    over_pegs = fixture + np.array([0.5 * BACKWARDS_MIN_DIST_M, 0.0])
    np.testing.assert_allclose(backwards_xy(L, over_pegs), start / np.linalg.norm(start))
