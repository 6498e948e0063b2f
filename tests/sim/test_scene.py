"""Scene builder: real UR models, grippers + sensors, exact clearance geometry."""

from __future__ import annotations

import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

from sim.bracket import PEG_RADIUS_M, PLATE_THICKNESS_M
from sim.robots import (
    JOINT_NAMES,
    RobotModelError,
    clean_urdf,
    load_arm_spec,
    ur_description_dir,
)
from sim.scene import SceneConfig, SceneConfigError, build_scene, build_spec


@pytest.mark.parametrize("scene", ["bimanual", "single"])
def test_scene_builds_fast_with_named_parts(scene: str) -> None:
    t0 = time.perf_counter()
    s = build_scene(SceneConfig(scene=scene))
    assert time.perf_counter() - t0 < 1.0
    assert s.arms == (("ur5", "ur10") if scene == "bimanual" else ("ur5",))
    m = s.model
    assert m.opt.timestep == pytest.approx(0.002)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    n_fingers = [len(a) for a in s.finger_act_ids]
    assert n_fingers == ([2, 3] if scene == "bimanual" else [2])
    for arm in s.arms:
        for j in JOINT_NAMES:
            act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{arm}/{j}")
            assert m.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_AFFINE  # position servo
    assert len(s.layout.hole_x) == (4 if scene == "bimanual" else 2)


def test_urdf_cleaning_drops_visuals_and_rewrites_packages() -> None:
    folder = ur_description_dir()
    text = (folder / "urdf" / "ur5_robot.urdf").read_text()
    out = clean_urdf(text, folder)
    assert "<visual" not in out and ".dae" not in out and "package://" not in out
    assert str(folder / "meshes/ur5/collision/base.stl") in out


def test_arm_links_do_not_collide_but_gripper_does() -> None:
    s = build_scene(SceneConfig())
    m = s.model
    meshes = m.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    assert meshes.sum() >= 14
    assert np.all(m.geom_contype[meshes] == 0) and np.all(m.geom_conaffinity[meshes] == 0)
    fingers = [
        m.body_geomadr[m.jnt_bodyid[j]] for j in range(m.njnt) if "finger" in m.joint(j).name
    ]
    assert all(m.geom_contype[g] != 0 for g in fingers)


@pytest.mark.parametrize(
    ("scene", "tol", "side_mm"),
    [
        ("bimanual", None, 22.0),
        ("single", None, 21.0),
        ("single", 1.0, 17.0),
        ("bimanual", 5.0, 21.0),
    ],
)
def test_hole_side_is_peg_plus_clearance(scene: str, tol: float | None, side_mm: float) -> None:
    s = build_scene(SceneConfig(scene=scene, tolerance_mm=tol))
    assert s.layout.hole_side_m == pytest.approx(side_mm * 1e-3)
    assert pytest.approx(0.016) == 2 * PEG_RADIUS_M


def test_unknown_arm_kind_is_rejected() -> None:
    with pytest.raises(RobotModelError, match="expected arm kind 'ur5' or 'ur10', got 'ur3'"):
        load_arm_spec("ur3")  # type: ignore[arg-type]


def test_config_validation_messages() -> None:
    with pytest.raises(
        SceneConfigError, match="expected scene 'bimanual' or 'single', got 'triple'"
    ):
        build_scene(SceneConfig(scene="triple"))  # type: ignore[arg-type]
    with pytest.raises(
        SceneConfigError, match=r"expected tolerance_mm in \[0.2, 10\] mm, got 50.0"
    ):
        build_scene(SceneConfig(tolerance_mm=50.0))


def _lower_bracket(offset_x: float) -> float:
    """Push the 1 mm single-arm bracket down onto its pins along a vertical slide, offset in x.

    The bracket may only move vertically (as if held rigidly), so only real collision geometry
    decides whether it passes. Returns the final plate-bottom height above the fixture [m].
    """
    spec, layout, _ = build_spec(SceneConfig(scene="single", tolerance_mm=1.0))
    body = spec.body("bracket")
    spec.delete(body.first_joint())
    x0, y0 = layout.fixture_xy
    z0 = layout.peg_tip_z_m + PLATE_THICKNESS_M / 2 + 0.002
    body.pos = [x0 + offset_x, y0, z0]
    slide = body.add_joint()
    slide.type = mujoco.mjtJoint.mjJNT_SLIDE
    slide.axis = [0, 0, 1]
    m = spec.compile()
    d = mujoco.MjData(m)
    bracket = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bracket")
    d.xfrc_applied[bracket, 2] = -20.0  # press down
    for _ in range(750):
        mujoco.mj_step(m, d)
    return float(d.xpos[bracket, 2] - layout.seated_z_m)


def test_centered_bracket_goes_down_but_2mm_off_does_not_in_1mm_scene() -> None:
    assert _lower_bracket(0.0) < 0.001
    # 2 mm off with 0.5 mm radial slack: the plate lands on the pin tops and stays there.
    assert _lower_bracket(0.002) > 0.045
    assert _lower_bracket(0.0004) < 0.001  # within the slack it still passes


def test_import_sim_does_not_import_mujoco() -> None:
    code = "import sys, sim; assert 'mujoco' not in sys.modules; sim.SceneConfig; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"  # and the lazy names still resolve
