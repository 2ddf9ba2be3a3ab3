"""URDF of a UR5 arm built from its published DH parameters, with a 2F-85-class gripper.

The arm's frames follow the standard DH convention (T_i = Rz(θ_i) Tz(d_i)
Tx(a_i) Rx(α_i)): joint ``i+1`` sits at Tz(d_i) Tx(a_i) Rx(α_i) in link ``i``,
rotating about its own z. Collision geometry is capsules along each link's
segment. The gripper (Robotiq 2F-85 class: 85 mm stroke) is a palm box on the
flange and two prismatic fingers with friction pads closing along the tool y
axis; the tool z axis is the approach direction. The ``tcp`` link is the
point midway between the pads' centres.

Finger joint value = half the opening (0 … 0.0425 m). The pads are
``PAD_HEIGHT_M`` = w_g = 2.2 cm tall along the tool x axis (vertical when
the tool approaches horizontally with x down).

>>> urdf = ur5_urdf()
>>> urdf.count("<joint ")
10
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

from replay import schema

# Published UR5 DH parameters (Universal Robots): d (m), a (m), alpha (rad).
UR5_DH: tuple[tuple[float, float, float], ...] = (
    (0.089159, 0.0, math.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, math.pi / 2),
    (0.09465, 0.0, -math.pi / 2),
    (0.0823, 0.0, 0.0),
)
UR5_LINK_MASSES_KG: tuple[float, ...] = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
UR5_MAX_TORQUES_NM: tuple[float, ...] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
UR5_JOINT_LIMIT_RAD = 2 * math.pi
UR5_MAX_VELOCITY_RAD_S = math.pi
ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3",
)  # fmt: skip
LINK_RADII_M: tuple[float, ...] = (0.06, 0.055, 0.045, 0.04, 0.04, 0.035)

GRIPPER_STROKE_M = 0.085
FINGER_TRAVEL_M = GRIPPER_STROKE_M / 2
PALM_LENGTH_M = 0.06  # along the tool z
PAD_LENGTH_M = 0.09  # along the tool z
PAD_HEIGHT_M = 0.022  # w_g, along the tool x
PAD_THICKNESS_M = 0.008
PALM_HEIGHT_M = 0.026  # along the tool x: barely taller than the pads
GRIPPER_MASS_KG = 0.8
FINGER_MASS_KG = 0.05
TCP_OFFSET_M = PALM_LENGTH_M + PAD_LENGTH_M / 2
FINGER_JOINTS: tuple[str, str] = ("finger_left", "finger_right")
LINK_NAMES: tuple[str, ...] = schema.ROBOT_LINK_NAMES  # the log's names are the model's


@dataclasses.dataclass(frozen=True)
class LinkBox:
    """Drawing geometry of a link for the log: a box (half sizes, m) at an offset in its frame."""

    name: str
    half_size_m: tuple[float, float, float]
    offset_m: tuple[float, float, float]


def _inertia_cylinder(mass: float, radius: float, length: float, axis: str) -> str:
    i_axis = 0.5 * mass * radius**2
    i_perp = mass * (3 * radius**2 + length**2) / 12.0
    ixx, iyy, izz = (
        (i_axis, i_perp, i_perp) if axis == "x" else (i_perp, i_perp, i_axis)
    )
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _segment(i: int) -> tuple[str, float, tuple[float, float, float]]:
    """Axis, length and midpoint (link frame) of arm link ``i`` (0-based, after joint i+1)."""
    d, a, _ = UR5_DH[i]
    if abs(a) > 0:
        return "x", abs(a), (a / 2, 0.0, 0.0)
    return "z", max(d, 0.02), (0.0, 0.0, d / 2)


def link_boxes() -> tuple[LinkBox, ...]:
    """Box geometry per link of LINK_NAMES (for ROBOT_LINK_GEOMETRY), in each link's frame."""
    boxes = [LinkBox("base", (0.075, 0.075, 0.04), (0.0, 0.0, -0.04))]
    for i in range(6):
        axis, length, mid = _segment(i)
        r = LINK_RADII_M[i]
        half = (length / 2 + r, r, r) if axis == "x" else (r, r, length / 2 + r)
        boxes.append(LinkBox(LINK_NAMES[i + 1], half, mid))
    palm_half = (PALM_HEIGHT_M / 2, 0.05, PALM_LENGTH_M / 2)
    boxes.append(LinkBox("gripper", palm_half, (0.0, 0.0, PALM_LENGTH_M / 2)))
    for side, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        boxes.append(
            LinkBox(
                side,
                (PAD_HEIGHT_M / 2, PAD_THICKNESS_M / 2, PAD_LENGTH_M / 2),
                (0.0, sign * PAD_THICKNESS_M / 2, PAD_LENGTH_M / 2),
            )
        )
    return tuple(boxes)


def ur5_urdf() -> str:
    """The URDF text of the UR5 + gripper (deterministic)."""
    out = ['<?xml version="1.0"?>', '<robot name="ur5_2f85">']
    out.append(
        '<link name="base"><inertial><mass value="4.0"/>'
        '<inertia ixx="0.0061" iyy="0.0061" izz="0.0056" ixy="0" ixz="0" iyz="0"/></inertial>'
        '<collision><origin xyz="0 0 -0.04"/><geometry><cylinder radius="0.075" length="0.08"/>'
        "</geometry></collision></link>"
    )
    parent = "base"
    origin = "0 0 0", "0 0 0"
    for i in range(6):
        name = LINK_NAMES[i + 1]
        axis, length, mid = _segment(i)
        r = LINK_RADII_M[i]
        rpy = "0 1.5707963267948966 0" if axis == "x" else "0 0 0"
        xyz = f"{mid[0]:.6g} {mid[1]:.6g} {mid[2]:.6g}"
        mass = UR5_LINK_MASSES_KG[i]
        out.append(
            f'<link name="{name}"><inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f"{_inertia_cylinder(mass, r, length, axis)}</inertial>"
            f'<collision><origin xyz="{xyz}" rpy="{rpy}"/><geometry>'
            f'<capsule radius="{r}" length="{length:.6g}"/></geometry></collision>'
            f'<visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>'
            f'<capsule radius="{r}" length="{length:.6g}"/></geometry></visual></link>'
        )
        lim = UR5_JOINT_LIMIT_RAD
        out.append(
            f'<joint name="{ARM_JOINTS[i]}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{name}"/><origin xyz="{origin[0]}" rpy="{origin[1]}"/>'
            f'<axis xyz="0 0 1"/><limit lower="{-lim}" upper="{lim}" '
            f'effort="{UR5_MAX_TORQUES_NM[i]}" velocity="{UR5_MAX_VELOCITY_RAD_S}"/>'
            '<dynamics damping="0.5"/></joint>'
        )
        d, a, alpha = UR5_DH[i]
        origin = f"{a:.6g} 0 {d:.6g}", f"{alpha:.17g} 0 0"
        parent = name
    # Gripper palm on the flange (tool0 = wrist_3 frame shifted by d6).
    out.append(
        f'<link name="gripper"><inertial><origin xyz="0 0 {PALM_LENGTH_M / 2}"/>'
        f'<mass value="{GRIPPER_MASS_KG}"/>'
        '<inertia ixx="0.0012" iyy="0.0009" izz="0.0009" ixy="0" ixz="0" iyz="0"/></inertial>'
        f'<collision><origin xyz="0 0 {PALM_LENGTH_M / 2}"/><geometry>'
        f'<box size="{PALM_HEIGHT_M} 0.1 {PALM_LENGTH_M}"/></geometry></collision></link>'
        f'<joint name="flange" type="fixed"><parent link="wrist_3"/><child link="gripper"/>'
        f'<origin xyz="{origin[0]}" rpy="{origin[1]}"/></joint>'
    )
    for side, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        cy = sign * PAD_THICKNESS_M / 2
        out.append(
            f'<link name="{side}"><inertial><origin xyz="0 {cy} {PAD_LENGTH_M / 2}"/>'
            f'<mass value="{FINGER_MASS_KG}"/>'
            '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>'
            f'<collision><origin xyz="0 {cy} {PAD_LENGTH_M / 2}"/><geometry>'
            f'<box size="{PAD_HEIGHT_M} {PAD_THICKNESS_M} {PAD_LENGTH_M}"/></geometry>'
            "</collision></link>"
            f'<joint name="{side}" type="prismatic"><parent link="gripper"/>'
            f'<child link="{side}"/><origin xyz="0 0 {PALM_LENGTH_M}"/>'
            f'<axis xyz="0 {sign:g} 0"/><limit lower="0" upper="{FINGER_TRAVEL_M}" '
            'effort="40" velocity="0.2"/></joint>'
        )
    out.append(
        '<link name="tcp"><inertial><mass value="0.001"/>'
        '<inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="tcp_joint" type="fixed"><parent link="gripper"/><child link="tcp"/>'
        f'<origin xyz="0 0 {TCP_OFFSET_M}"/></joint>'
    )
    out.append("</robot>")
    return "\n".join(out) + "\n"


def write_urdf(folder: Path) -> Path:
    """Write the URDF to ``folder`` under a content-hash name (idempotent); returns the path."""
    text = ur5_urdf()
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(folder) / f"ur5_2f85_{digest}.urdf"
    if not path.exists():  # unique temp file + rename: safe with concurrent writers
        from replay.dataset import atomic_write_bytes

        atomic_write_bytes(path, text.encode())
    return path
