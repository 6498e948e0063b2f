"""One scene builder: ``SceneConfig`` → compiled ``MjModel`` plus the named ids the world needs.

``bimanual``: UR5 (parallel jaw) and UR10 (three-finger) face each other across a table; a
bracket with four grommets goes onto four pegs. ``single``: one UR5 and a two-grommet bracket on
two pins. Arm links are visual only (no contacts); gripper, bracket, pegs, fixture and table
collide, which keeps the contact count and the physics cost low.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim.bracket import BracketLayout, add_bracket, add_fixture, bracket_layout
from sim.errors import SimError
from sim.grippers import COLLIDE_ENV, GRIPPERS, GripperSpec, add_gripper
from sim.robots import JOINT_NAMES, ArmKind, load_arm_spec
from sim.vocabulary import SCENE_KINDS, START_MARGIN_M, TOLERANCE_MM, SceneKind

TIMESTEP_S = 0.002
"""Physics time step [s] (one step per 500 Hz control tick)."""


class SceneConfigError(SimError, ValueError):
    """A ``SceneConfig`` field is out of range."""


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """What to build (docs/architecture.md)."""

    scene: SceneKind = "bimanual"
    """Two arms + four pegs, or one UR5 + two pins."""
    tolerance_mm: float | None = None
    """Diametral hole/peg clearance [mm]; None → 6 mm bimanual, 5 mm single."""
    start_margin_m: float = 0.01
    """Bracket start position randomised uniformly within ± this in x and y [m]."""
    seed: int = 0
    """Seed of the start-pose randomisation."""

    def resolved_tolerance_mm(self) -> float:
        """Clearance with the scene default filled in [mm]."""
        if self.tolerance_mm is not None:
            return float(self.tolerance_mm)
        return 6.0 if self.scene == "bimanual" else 5.0

    def validate(self) -> None:
        """Raise ``SceneConfigError`` for an unknown scene or out-of-range numbers."""
        if self.scene not in SCENE_KINDS:
            kinds = " or ".join(map(repr, SCENE_KINDS))
            raise SceneConfigError(f"expected scene {kinds}, got {self.scene!r}")
        tol = self.resolved_tolerance_mm()
        if tol not in TOLERANCE_MM:
            raise SceneConfigError(f"expected tolerance_mm in {TOLERANCE_MM}, got {tol}")
        if self.start_margin_m not in START_MARGIN_M:
            raise SceneConfigError(
                f"expected start_margin_m in {START_MARGIN_M}, got {self.start_margin_m}"
            )


@dataclass(frozen=True, kw_only=True)
class ArmPlacement:
    """Where an arm's base stands."""

    pos: tuple[float, float, float]
    """Base position in the world [m]."""
    yaw: float
    """Base rotation about world z [rad]."""


PLACEMENTS: dict[str, dict[ArmKind, ArmPlacement]] = {
    "bimanual": {
        "ur5": ArmPlacement(pos=(-0.62, 0.12, 0.0), yaw=0.0),
        "ur10": ArmPlacement(pos=(0.85, 0.12, 0.0), yaw=np.pi),
    },
    "single": {"ur5": ArmPlacement(pos=(-0.52, -0.02, 0.0), yaw=0.0)},
}
"""Arm base placements per scene."""


@dataclass(frozen=True, kw_only=True)
class BuiltScene:
    """A compiled scene and the ids the world uses (arrays stacked in ``arms`` order)."""

    config: SceneConfig
    """The configuration it was built from."""
    model: mujoco.MjModel
    """The compiled model."""
    layout: BracketLayout
    """Bracket/fixture geometry."""
    arms: tuple[ArmKind, ...]
    """Arm names in ``World.arms`` order."""
    grippers: tuple[GripperSpec, ...]
    """Gripper per arm."""
    qpos_adr: np.ndarray
    """Arm joint qpos addresses, shape (n_arms, 6)."""
    dof_adr: np.ndarray
    """Arm joint dof addresses, shape (n_arms, 6)."""
    act_ids: np.ndarray
    """Arm joint actuator ids, shape (n_arms, 6)."""
    finger_act_ids: tuple[np.ndarray, ...]
    """Finger actuator ids per arm, each shape (n_fingers,)."""
    finger_qpos_adr: tuple[np.ndarray, ...]
    """Finger qpos addresses per arm, each shape (n_fingers,)."""
    tcp_site: np.ndarray
    """TCP site ids, shape (n_arms,)."""
    ft_site: np.ndarray
    """F/T sensor site ids, shape (n_arms,)."""
    ft_sensor_adr: np.ndarray
    """sensordata address of [force(3), torque(3)] per arm, shape (n_arms, 6)."""
    ft_body: np.ndarray
    """Body id of the sensor body (everything below the flange), shape (n_arms,)."""
    gripper_body: np.ndarray
    """Palm body ids, shape (n_arms,)."""
    weld_eq: np.ndarray
    """Grasp weld equality ids (palm ↔ bracket), shape (n_arms,)."""
    bracket_body: int
    """Bracket body id."""
    bracket_qpos_adr: int
    """First qpos address of the bracket free joint (7 entries)."""
    bracket_dof_adr: int
    """First dof address of the bracket free joint (6 entries)."""
    obstruction_mocap: int
    """Mocap index of the obstruction body."""
    body_names: tuple[str, ...] = field(default=())
    """All body names by id (for renderers)."""


def _add_table(spec: mujoco.MjSpec) -> None:
    table = spec.worldbody.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    table.size = [1.3, 0.8, 0.02]
    table.pos = [0.1, 0.0, -0.02]
    table.rgba = [0.82, 0.8, 0.76, 1]
    table.contype = COLLIDE_ENV
    table.conaffinity = 0
    light = spec.worldbody.add_light()
    light.pos = [0, 0, 2.5]
    light.dir = [0, 0, -1]


def build_spec(config: SceneConfig) -> tuple[mujoco.MjSpec, BracketLayout, tuple[ArmKind, ...]]:
    """Compose the scene spec (not compiled): table, arms with grippers, bracket, fixture."""
    config.validate()
    layout = bracket_layout(config.scene, config.resolved_tolerance_mm())
    arms: tuple[ArmKind, ...] = ("ur5", "ur10") if config.scene == "bimanual" else ("ur5",)
    spec = mujoco.MjSpec()
    spec.modelname = f"bimanual_{config.scene}"
    spec.compiler.fusestatic = False
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _add_table(spec)
    for arm in arms:
        arm_spec = load_arm_spec(arm)
        add_gripper(arm_spec, arm)
        for geom in arm_spec.geoms:
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                geom.contype = 0
                geom.conaffinity = 0
                geom.rgba = [0.55, 0.62, 0.72, 1] if arm == "ur5" else [0.6, 0.68, 0.6, 1]
        place = PLACEMENTS[config.scene][arm]
        frame = spec.worldbody.add_frame()
        frame.pos = list(place.pos)
        frame.quat = [np.cos(place.yaw / 2), 0, 0, np.sin(place.yaw / 2)]
        spec.attach(arm_spec, prefix=f"{arm}/", frame=frame)
    add_bracket(spec, layout)
    add_fixture(spec, layout)
    for arm in arms:
        eq = spec.add_equality()
        eq.name = f"{arm}/grasp"
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = f"{arm}/gripper"
        eq.name2 = "bracket"
        eq.active = False
        eq.solref = [0.01, 1.0]
    return spec, layout, arms


def build_scene(config: SceneConfig) -> BuiltScene:
    """Build and compile the scene for ``config`` and collect its ids (offline, < 1 s)."""
    spec, layout, arms = build_spec(config)
    model = spec.compile()

    def jid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name))

    def aid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name))

    def sid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name))

    def bid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))

    grippers = tuple(GRIPPERS[a] for a in arms)
    qpos_adr = np.array([[model.jnt_qposadr[jid(f"{a}/{j}")] for j in JOINT_NAMES] for a in arms])
    dof_adr = np.array([[model.jnt_dofadr[jid(f"{a}/{j}")] for j in JOINT_NAMES] for a in arms])
    act_ids = np.array([[aid(f"{a}/{j}") for j in JOINT_NAMES] for a in arms])
    finger_act = tuple(
        np.array([aid(f"{a}/finger{i}") for i in range(len(g.finger_x))])
        for a, g in zip(arms, grippers, strict=True)
    )
    finger_q = tuple(
        np.array([model.jnt_qposadr[jid(f"{a}/finger{i}")] for i in range(len(g.finger_x))])
        for a, g in zip(arms, grippers, strict=True)
    )
    ft_adr = []
    for a in arms:
        f = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{a}/ft_force")
        t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{a}/ft_torque")
        fa, ta = model.sensor_adr[f], model.sensor_adr[t]
        ft_adr.append([fa, fa + 1, fa + 2, ta, ta + 1, ta + 2])
    bracket = bid("bracket")
    bjnt = model.body_jntadr[bracket]
    return BuiltScene(
        config=config,
        model=model,
        layout=layout,
        arms=arms,
        grippers=grippers,
        qpos_adr=qpos_adr,
        dof_adr=dof_adr,
        act_ids=act_ids,
        finger_act_ids=finger_act,
        finger_qpos_adr=finger_q,
        tcp_site=np.array([sid(f"{a}/tcp") for a in arms]),
        ft_site=np.array([sid(f"{a}/ft_site") for a in arms]),
        ft_sensor_adr=np.array(ft_adr),
        ft_body=np.array([bid(f"{a}/ft") for a in arms]),
        gripper_body=np.array([bid(f"{a}/gripper") for a in arms]),
        weld_eq=np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, f"{a}/grasp") for a in arms]
        ),
        bracket_body=bracket,
        bracket_qpos_adr=int(model.jnt_qposadr[bjnt]),
        bracket_dof_adr=int(model.jnt_dofadr[bjnt]),
        obstruction_mocap=int(model.body_mocapid[bid("obstruction")]),
        body_names=tuple(model.body(i).name for i in range(model.nbody)),
    )
