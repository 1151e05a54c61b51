"""BarrettHand (BH8-280) as MJCF: spread, three fingers with the coupled distal joint, fingertip F/T sensors.

Kinematics: modified DH per finger, BH8-262 manual §9.5 Table 9, with the BH8-280 values of the Barrett
wiki (Aw 25 mm, A1 50 mm, A2 70 mm, A3 50 mm, Dw 76 mm, D3 9.5 mm, Φ2 0, Φ3 42°). Ranges: spread 0…π,
proximal 0…140°, distal 0…48° (jhu-lcsr/barrett_model hand.urdf.xacro). Coupling: one motor per finger
drives proximal at 125:1 and distal at 93.75:1, so the distal joint turns by 1/3 of the proximal angle
relative to its link (Barrett wiki Hand/280). Masses: 179 g per finger and 664 g base (Barrett wiki
Hand/280/MassProperties), the finger split in jhu's link proportions. Primitive sizes from jhu's
CAD-based collision set. The hand frame W is the WAM tool plate; its z axis points out of the palm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.models.mjcf import quat_mul, quat_x, quat_z, rgba, vec

AW, A1, A2, A3, DW, D3 = 0.025, 0.050, 0.070, 0.050, 0.076, 0.0095
PHI2, PHI3 = 0.0, math.radians(42.0)
PROXIMAL_RANGE = (0.0, math.radians(140.0))
DISTAL_RANGE = (0.0, math.radians(48.0))
SPREAD_RANGE = (0.0, math.pi)
DISTAL_RATIO = 125.0 / 93.75 - 1.0  # distal angle per unit proximal angle (1/3)
# Finger 179 g split like jhu's spread/medial/distal links (0.14109 : 0.062139 : 0.041377).
_FINGER_SCALE = 0.179 / (0.14109 + 0.062139 + 0.041377)
SPREAD_LINK_MASS = 0.14109 * _FINGER_SCALE
MEDIAL_MASS = 0.062139 * _FINGER_SCALE
DISTAL_MASS = 0.041377 * _FINGER_SCALE - 0.004
TIP_MASS = 0.004  # the load cell and pad, a body of its own so the F/T sensor sees its contacts
PALM_MASS = 0.664
# (r, j) of the manual for F1, F2, F3.
FINGERS = ((1, -1, 1), (2, 1, 1), (3, 0, -1))
HAND_RGBA = rgba(0.2, 0.21, 0.24)
FINGER_RGBA = rgba(0.5, 0.5, 0.55)
PAD_RGBA = rgba(0.1, 0.1, 0.1)
GRASP_OFFSET = 0.12  # grasp point beyond the tool plate along z (jhu "grasp" frame) [m]


@dataclass(frozen=True)
class HandXml:
    body: str
    actuators: str
    equalities: str
    sensors: str
    joints: tuple[str, ...]  # spread (F2), proximal F1..F3: the actuated joints, in command order
    tips: tuple[str, ...]  # fingertip body names


def hand_xml(prefix: str) -> HandXml:
    """A BarrettHand rooted at the parent's origin (the WAM tool plate)."""
    parts = [
        f'<body name="{prefix}palm">',
        f'  <inertial pos="0 -0.0045 0.0373" mass="{PALM_MASS!r}" diaginertia="0.0012 0.0012 0.0008"/>',
        f'  <geom name="{prefix}base_geom" type="cylinder" size="0.045 0.021" pos="0 0 0.0203" rgba="{HAND_RGBA}"/>',
        f'  <geom name="{prefix}palm_geom" type="box" size="0.038 0.023 0.006" pos="0 0 0.0724" rgba="{HAND_RGBA}"/>',
        f'  <site name="{prefix}grasp" pos="0 0 {GRASP_OFFSET!r}" size="0.01" rgba="0 0 0 0"/>',
    ]
    equalities, sensors, tips = [], [], []
    for k, r, j in FINGERS:
        f = f"{prefix}f{k}"
        q1 = quat_z(-(math.pi / 2) * j)
        parts.append(f'  <body name="{f}_knuckle" pos="{vec((r * AW, 0.0, DW))}" quat="{vec(q1)}">')
        parts.append(f'    <inertial pos="0.025 0 0" mass="{SPREAD_LINK_MASS!r}" diaginertia="4e-5 4e-5 2e-5"/>')
        if r != 0:  # F1 and F2 spread symmetrically; F3 is fixed to the palm
            parts.append(
                f'    <joint name="{f}_spread" axis="0 0 {r}" range="{SPREAD_RANGE[0]!r} {SPREAD_RANGE[1]!r}"'
                ' armature="0.002" damping="0.05"/>'
            )
        parts.append(
            f'    <geom name="{f}_knuckle_geom" type="box" size="0.03 0.012 0.0165" pos="0.02 0 -0.005"'
            f' rgba="{HAND_RGBA}"/>'
        )
        q2 = quat_mul(quat_x(math.pi / 2), quat_z(PHI2))
        parts.append(f'    <body name="{f}_medial" pos="{vec((A1, 0.0, 0.0))}" quat="{vec(q2)}">')
        parts.append(f'      <inertial pos="0.035 0 0" mass="{MEDIAL_MASS!r}" diaginertia="2e-5 4e-5 4e-5"/>')
        parts.append(
            f'      <joint name="{f}_proximal" axis="0 0 1" range="{PROXIMAL_RANGE[0]!r} {PROXIMAL_RANGE[1]!r}"'
            ' armature="0.002" damping="0.02"/>'
        )
        parts.append(
            f'      <geom name="{f}_medial_geom" type="box" size="0.035 0.006 0.0115" pos="0.035 0 0"'
            f' rgba="{FINGER_RGBA}"/>'
        )
        parts.append(f'      <body name="{f}_distal" pos="{vec((A2, 0.0, 0.0))}" quat="{vec(quat_z(PHI3))}">')
        parts.append(f'        <inertial pos="0.022 0 0" mass="{DISTAL_MASS!r}" diaginertia="1e-5 2e-5 2e-5"/>')
        parts.append(
            f'        <joint name="{f}_distal" axis="0 0 1" range="{DISTAL_RANGE[0]!r} {DISTAL_RANGE[1]!r}"'
            ' armature="0.001" damping="0.02"/>'
        )
        parts.append(
            f'        <geom name="{f}_distal_geom" type="box" size="0.021 0.005 0.0115" pos="0.021 0 0"'
            f' rgba="{FINGER_RGBA}"/>'
        )
        # Tip: modified DH row (A3, alpha -pi/2, D3) from the distal frame; the load cell is its own body.
        parts.append(f'        <body name="{f}_tip" pos="{vec((A3, D3, 0.0))}" quat="{vec(quat_x(-math.pi / 2))}">')
        parts.append(f'          <inertial pos="0 0 0" mass="{TIP_MASS!r}" diaginertia="1e-7 1e-7 1e-7"/>')
        parts.append(
            f'          <geom name="{f}_pad" type="capsule" fromto="-0.012 0 0 0.002 0 0" size="0.0095"'
            f' rgba="{PAD_RGBA}" friction="1.2 0.02 0.001" condim="4"/>'
        )
        parts.append(f'          <site name="{f}_loadcell" size="0.005" rgba="0 0 0 0"/>')
        parts.append("        </body>")
        parts.append("      </body>")
        parts.append("    </body>")
        parts.append("  </body>")
        equalities.append(
            f'<joint name="{f}_coupling" joint1="{f}_distal" joint2="{f}_proximal"'
            f' polycoef="0 {DISTAL_RATIO!r} 0 0 0" solref="0.005 1"/>'
        )
        sensors.append(f'<force name="{f}_tip_force" site="{f}_loadcell"/>')
        sensors.append(f'<torque name="{f}_tip_torque" site="{f}_loadcell"/>')
        tips.append(f"{f}_tip")
    parts.append("</body>")
    equalities.append(
        f'<joint name="{prefix}spread_coupling" joint1="{prefix}f1_spread" joint2="{prefix}f2_spread"'
        ' polycoef="0 1 0 0 0" solref="0.005 1"/>'
    )
    joints = (f"{prefix}f2_spread", f"{prefix}f1_proximal", f"{prefix}f2_proximal", f"{prefix}f3_proximal")
    actuators = "\n".join(
        [
            f'<position name="{joints[0]}" joint="{joints[0]}" kp="3" kv="0.1"'
            f' ctrlrange="{SPREAD_RANGE[0]!r} {SPREAD_RANGE[1]!r}" forcerange="-2 2"/>',
            *(
                f'<position name="{jn}" joint="{jn}" kp="4" kv="0.1"'
                f' ctrlrange="{PROXIMAL_RANGE[0]!r} {PROXIMAL_RANGE[1]!r}" forcerange="-3 3"/>'
                for jn in joints[1:]
            ),
        ]
    )
    return HandXml("\n".join(parts), actuators, "\n".join(equalities), "\n".join(sensors), joints, tuple(tips))
