"""UR5 / UR10 arms from the installed ``example-robot-data`` URDFs, loaded into ``mujoco.MjSpec``.

The URDFs ship visual meshes as COLLADA (``.dae``), which MuJoCo cannot read, so the ``<visual>``
elements are dropped and the collision STLs serve for both drawing and contact. ``package://``
URIs are rewritten to the real install folder; the ROS-only links (``world``, ``base``,
``tool0``, ``ee_link``) are removed and replaced by our own flange frame.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import sys
import sysconfig
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from sim.errors import SimError

ArmKind = Literal["ur5", "ur10"]

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
"""The six revolute joints of a UR arm, base to flange."""

FLANGE_BODY = "wrist_3_link"
"""Body carrying the tool flange (the URDF's ``tool0`` frame is fused into it)."""

_PACKAGE_PREFIX = "package://example-robot-data/robots/ur_description/"
_ROS_ONLY_LINKS = ("world", "base", "tool0", "ee_link")


class RobotModelError(SimError, RuntimeError):
    """The ``example-robot-data`` UR description could not be found or parsed."""


@dataclass(frozen=True, kw_only=True)
class ArmServo:
    """Joint position-servo parameters of one UR arm (the UR controller is position-controlled)."""

    kp: tuple[float, ...]
    """Position gains per joint, shape (6,) [N m / rad]."""
    damping_ratio: float = 1.0
    """Servo damping ratio ζ, converted to kv by MuJoCo from the reflected inertia [-]."""
    armature: tuple[float, ...]
    """Reflected rotor inertia per joint, shape (6,) [kg m²]."""


SERVOS: dict[ArmKind, ArmServo] = {
    "ur5": ArmServo(
        kp=(6000.0, 6000.0, 4000.0, 800.0, 800.0, 500.0),
        armature=(0.4, 0.4, 0.25, 0.05, 0.05, 0.05),
    ),
    "ur10": ArmServo(
        kp=(15000.0, 15000.0, 8000.0, 1200.0, 1200.0, 800.0),
        armature=(1.0, 1.0, 0.5, 0.08, 0.08, 0.08),
    ),
}
"""Default servo settings per arm kind."""

T_FLANGE_POS: dict[ArmKind, tuple[float, float, float]] = {
    "ur5": (0.0, 0.0823, 0.0),
    "ur10": (0.0, 0.0922, 0.0),
}
"""Position of the tool flange (URDF ``tool0``) in the ``wrist_3_link`` frame [m]."""

Q_FLANGE: tuple[float, float, float, float] = (
    float(np.cos(-np.pi / 4)),
    float(np.sin(-np.pi / 4)),
    0.0,
    0.0,
)
"""Orientation (wxyz) of the tool flange in ``wrist_3_link``: roll −π/2, as in the URDF."""


def ur_description_dir() -> Path:
    """Folder of the installed ``example-robot-data`` UR description.

    The package is a cmeel package with no importable module; its files live under
    ``<site-packages>/cmeel.prefix/share/example-robot-data``. The distribution's own metadata
    says where it was installed (also when it sits in a parent environment of a venv); the
    interpreter's ``sysconfig`` folders and ``sys.path`` are searched as a fallback.
    """
    rel = Path("cmeel.prefix/share/example-robot-data/robots")
    candidates: list[Path] = []
    with contextlib.suppress(importlib.metadata.PackageNotFoundError):
        candidates.append(
            Path(str(importlib.metadata.distribution("example-robot-data").locate_file(rel)))
        )
    candidates += [Path(sysconfig.get_paths()[key]) / rel for key in ("purelib", "platlib", "data")]
    candidates += [Path(entry) / rel for entry in sys.path if entry]
    for base in dict.fromkeys(candidates):
        folder = base / "ur_description"
        if (folder / "urdf").is_dir():
            return folder
    raise RobotModelError(
        "expected the example-robot-data UR description under one of "
        f"{[str(c) for c in dict.fromkeys(candidates)]}, got nothing there; "
        "is example-robot-data installed?"
    )


def clean_urdf(text: str, description_dir: Path) -> str:
    """Strip visuals, ROS-only links/joints and rewrite ``package://`` URIs to ``description_dir``.

    Returns URDF text MuJoCo can compile (collision STLs only).
    """
    root = ET.fromstring(text)
    for tag in ("gazebo", "transmission"):
        for el in root.findall(tag):
            root.remove(el)
    for link in root.findall("link"):
        if link.get("name") in _ROS_ONLY_LINKS:
            root.remove(link)
            continue
        for visual in link.findall("visual"):
            link.remove(visual)
    for joint in root.findall("joint"):
        parent = joint.find("parent")
        child = joint.find("child")
        names = {
            parent.get("link") if parent is not None else "",
            child.get("link") if child is not None else "",
        }
        if names & set(_ROS_ONLY_LINKS):
            root.remove(joint)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename.startswith(_PACKAGE_PREFIX):
            mesh.set("filename", str(description_dir / filename[len(_PACKAGE_PREFIX) :]))
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(
        mj, "compiler", {"discardvisual": "false", "fusestatic": "false", "strippath": "false"}
    )
    return ET.tostring(root, encoding="unicode")


@cache
def _cleaned_urdf(kind: ArmKind) -> str:
    folder = ur_description_dir()
    path = folder / "urdf" / f"{kind}_robot.urdf"
    if not path.is_file():
        raise RobotModelError(f"expected URDF {path}, got no such file")
    return clean_urdf(path.read_text(), folder)


def load_arm_spec(kind: ArmKind) -> mujoco.MjSpec:
    """Load one UR arm as an ``MjSpec`` with position servos, armature and gravity compensation.

    The spec's root body is ``base_link``; joints keep their URDF names and each has a position
    actuator named after it. A site ``flange`` marks the tool flange on ``wrist_3_link``.
    """
    if kind not in SERVOS:
        raise RobotModelError(f"expected arm kind 'ur5' or 'ur10', got {kind!r}")
    spec = mujoco.MjSpec.from_string(_cleaned_urdf(kind))
    servo = SERVOS[kind]
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for i, name in enumerate(JOINT_NAMES):
        joint = spec.joint(name)
        joint.armature = servo.armature[i]
        joint.damping = [0.5, 0.0, 0.0]  # MuJoCo 4: polynomial coefficients, linear 0.5 N m s
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=servo.kp[i], dampratio=servo.damping_ratio)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    flange = spec.body(FLANGE_BODY)
    site = flange.add_site()
    site.name = "flange"
    site.pos = T_FLANGE_POS[kind]
    site.quat = Q_FLANGE
    return spec
