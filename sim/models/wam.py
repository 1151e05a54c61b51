"""Barrett WAM 7-DOF arm as MJCF, from the manufacturer's published parameters.

Kinematics: standard (Spong) DH, Barrett WAM Arm User's Manual D1001 AH.00 §9.2.1 Table 5, identical in
BarrettTechnology/libbarrett:config/wam7w.conf. Joint limits: D1001 Table 6. Link masses, centres of
mass and inertia tensors: libbarrett wam7w.conf `dynamics.moving` ("From inertial specifications Sept
2008"). Servo gains and torque limits: libbarrett wam7w.conf joint PID defaults and
`control_signal_limit`. Geometry radii are estimates (the manual gives them only as a drawing).

MJCF body i coincides with DH frame i (shared/reference/robots.md §5), so Barrett's link-i inertials
are used unchanged. Frame 0 is the shoulder, 0.346 m above the mounting plate (jhu-lcsr/barrett_model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.models.mjcf import quat_x, rgba, vec

# (a_i, alpha_i, d_i) per joint, standard DH [m, rad]. Row 7 d: 0.06 (manual).
DH = (
    (0.0, -math.pi / 2, 0.0),
    (0.0, math.pi / 2, 0.0),
    (0.045, -math.pi / 2, 0.55),
    (-0.045, math.pi / 2, 0.0),
    (0.0, -math.pi / 2, 0.30),
    (0.0, math.pi / 2, 0.0),
    (0.0, 0.0, 0.06),
)
# Joint limits [rad], D1001 AH.00 Table 6.
LIMITS = ((-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6), (-3.0, 3.0))
# mass [kg], com [m] in frame i, inertia about com (Ixx Iyy Izz Ixy Ixz Iyz) [kg m^2]; libbarrett.
INERTIALS = (
    (
        10.7677,
        (-0.00443, 0.12189, -0.00066),
        (0.13488033, 0.11328369, 0.09046330, -0.00213041, -0.00012485, 0.00068555),
    ),
    (
        3.8749,
        (-0.00237, 0.03106, 0.01542),
        (0.02140958, 0.01377875, 0.01558906, 0.00027172, 0.00002461, -0.00181920),
    ),
    (
        1.8023,
        (-0.03826, 0.20751, 0.00003),
        (0.05911077, 0.00324550, 0.05927043, -0.00249612, 0.00000738, -0.00001767),
    ),
    (
        2.17266212,
        (0.00553408, 0.00006822, 0.11927695),
        (0.01067491, 0.01058659, 0.00282036, 0.00004503, -0.00135557, -0.00011002),
    ),
    (
        0.35655692,
        (0.00005483, 0.02886286, 0.00148493),
        (0.00037112, 0.00019434, 0.00038209, -0.00000008, -0.00000003, -0.00001613),
    ),
    (
        0.40915886,
        (-0.00005923, -0.01686123, 0.02419052),
        (0.00054889, 0.00023846, 0.00045133, 0.00000019, -0.00000010, -0.00004430),
    ),
    (
        0.07548270,
        (0.00014836, 0.00007252, -0.00335185),
        (0.00003911, 0.00003877, 0.00007614, 0.00000019, 0.0, 0.0),
    ),
)
# Joint PID defaults (libbarrett wam7w.conf): kp and kd become the position servo's stiffness and damping.
KP = (900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0)
KD = (10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05)
TORQUE_LIMIT = (25.0, 20.0, 15.0, 15.0, 5.0, 5.0, 5.0)  # control_signal_limit [N m]
# Rotor inertias are unpublished; the scl-manips note says they are about the size of the link inertias.
# These armatures (reflected rotor inertia [kg m^2]) are our estimate in that spirit.
ARMATURE = (0.12, 0.1, 0.05, 0.03, 0.004, 0.004, 0.001)
SHOULDER_HEIGHT = 0.346  # frame 0 above the mounting plate [m]
# Estimated link radii [m] (robots.md §3.5).
RADII = (0.09, 0.07, 0.05, 0.045, 0.04, 0.045, 0.045)
ARM_RGBA = rgba(0.62, 0.64, 0.68)
DARK_RGBA = rgba(0.25, 0.26, 0.3)


@dataclass(frozen=True)
class WamXml:
    body: str  # the base body and its chain, the hand nested in link 7
    actuators: str
    joints: tuple[str, ...]


def wam_xml(prefix: str, pos: tuple[float, float, float], quat: tuple[float, ...], hand_body: str) -> WamXml:
    """One WAM whose frame 0 (the shoulder) sits at `pos`/`quat` in the parent frame.

    `hand_body` is MJCF placed inside link 7 at the tool plate (its origin).
    """
    joints = tuple(f"{prefix}j{i + 1}" for i in range(7))
    # The base housing below the shoulder: an estimate, box 0.30 x 0.25 x 0.35 below frame 0.
    parts = [
        f'<body name="{prefix}base" pos="{vec(pos)}" quat="{vec(quat)}">',
        f'  <geom name="{prefix}base_box" type="box" size="0.11 0.1 0.16" pos="-0.02 0 {-SHOULDER_HEIGHT + 0.16}"'
        f' rgba="{DARK_RGBA}" mass="9.97"/>',
    ]
    closing = []
    for i, ((a, alpha, d), (lo, hi)) in enumerate(zip(DH, LIMITS, strict=True)):
        mass, com, inertia = INERTIALS[i]
        q = quat_x(alpha)
        axis = (0.0, math.sin(alpha), math.cos(alpha))
        jpos = (-a, -d * math.sin(alpha), -d * math.cos(alpha))
        ind = "  " * (i + 1)
        parts.append(f'{ind}<body name="{prefix}link{i + 1}" pos="{vec((a, 0.0, d))}" quat="{vec(q)}">')
        parts.append(f'{ind}  <inertial pos="{vec(com)}" mass="{mass!r}" fullinertia="{vec(inertia)}"/>')
        parts.append(
            f'{ind}  <joint name="{joints[i]}" axis="{vec(axis)}" pos="{vec(jpos)}" range="{lo!r} {hi!r}"'
            f' armature="{ARMATURE[i]!r}" damping="0.05"/>'
        )
        parts.extend(ind + "  " + g for g in _link_geoms(prefix, i, jpos))
        closing.append(f"{ind}</body>")
    parts.append("  " * 8 + hand_body)
    parts.extend(reversed(closing))
    parts.append("</body>")
    actuators = "\n".join(
        f'<position name="{j}" joint="{j}" kp="{KP[i]!r}" kv="{KD[i]!r}" ctrlrange="{LIMITS[i][0]!r} {LIMITS[i][1]!r}"'
        f' forcerange="{-TORQUE_LIMIT[i]!r} {TORQUE_LIMIT[i]!r}"/>'
        for i, j in enumerate(joints)
    )
    return WamXml("\n".join(parts), actuators, joints)


def _link_geoms(prefix: str, i: int, jpos: tuple[float, float, float]) -> list[str]:
    """Primitive geoms of link i+1: a capsule along the link from the previous frame, or a housing."""
    r = RADII[i]
    name = f"{prefix}link{i + 1}_geom"
    length = math.dist(jpos, (0.0, 0.0, 0.0))
    if i == 0:  # shoulder housing around the J1/J2 intersection
        return [f'<geom name="{name}" type="sphere" size="{r!r}" rgba="{ARM_RGBA}"/>']
    if i == 6:  # tool plate: a short cylinder ending at frame 7
        return [f'<geom name="{name}" type="cylinder" size="{r!r} 0.006" pos="0 0 -0.006" rgba="{DARK_RGBA}"/>']
    if length < 1e-9:  # wrist housings where frames coincide
        return [f'<geom name="{name}" type="sphere" size="{r!r}" rgba="{ARM_RGBA}"/>']
    return [f'<geom name="{name}" type="capsule" fromto="{vec(jpos)} 0 0 0" size="{r!r}" rgba="{ARM_RGBA}"/>']
