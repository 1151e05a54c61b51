"""Neuronics Katana 6M180 as MJCF: five revolute joints, a two-finger gripper, IR and force sensors.

Kinematics: modified DH of KNI's roboop model (uos/katana_driver: kni/.../Katana6M180.cpp) with the
segment lengths of katana6M180.cfg (190, 139, 147.3 and 166 mm to the TCP); the shoulder (J2) axis is
0.2015 m above the mounting plate (katana_description, "all values from the katana manual"). Joint
ranges: the 300-series configuration file, converted to the DH zero as KNIConverter does. Masses:
katana_description's mesh-derived values. The gripper opening is not published: the fingers are sized
so that the scene's 50 mm cans fit. Sensors follow the channel map of the Katana sensor controller
(fawkes KatanaInterface): the IR channel at the centre of the gripper, looking out between the fingers
(the inner channels would see the opposite finger, so they are left out), and force pads front and rear
on each finger.
"""

from __future__ import annotations

import math

from sim.models.dexter import RobotXml
from sim.models.mjcf import quat_x, rgba, vec

SHOULDER_HEIGHT = 0.2015
SEG2, SEG3, SEG4, TOOL = 0.190, 0.139, 0.1473, 0.166
# URDF-convention ranges of the 6M180 300 cfg (robots.md §6.2) [rad].
LIMITS = (
    (math.radians(-173.35), math.radians(173.35)),
    (math.radians(-18.75), math.radians(124.25)),
    (math.radians(-127.3), math.radians(122.7)),
    (math.radians(-116.5), math.radians(116.5)),
    (math.radians(-171.5), math.radians(172.5)),
)
FINGER_RANGE = (-0.44, 0.30)  # closed … open [rad], katana_description finger limits
MASSES = (0.748, 0.802, 0.792, 0.691, 0.256)  # pan link, link2, link3, link4, wrist roll [kg]
KP = (40.0, 60.0, 40.0, 20.0, 8.0)
KV = (4.0, 6.0, 4.0, 2.0, 0.8)
FORCE_LIMIT = (8.0, 12.0, 8.0, 5.0, 2.0)  # [N m]
FINGER_PIVOT = 0.068  # finger pivots beyond the wrist-roll frame along the tool axis [m]
FINGER_X = 0.033  # finger pivot offset across the gripper [m]
# The fingers reach past the TCP (the grasp point between the pads), so that a can held at the TCP is
# gripped around its middle; fingers ending at the TCP held it by their tips, and a can held there was
# squeezed out along the tilted gripper axis as soon as it swung.
FINGER_LENGTH = 0.115
PAD = FINGER_LENGTH / 2  # each finger's two force pads (rear, front) cover half its length, the tip included
IR_RANGE = 0.12  # [m]: beyond this the IR channels read zero reflectance
ARM_RGBA = rgba(0.75, 0.55, 0.15)
DARK_RGBA = rgba(0.2, 0.2, 0.22)
# Rest: folded up, the gripper above the base pointing down.
REST = (0.0, 1.75, -1.75, -1.55, 0.0)


def katana_xml(pos: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> RobotXml:
    """The Katana with its mounting plate centred at `pos` in the parent frame."""
    p = "katana_"
    j = [f"{p}j{i}" for i in range(1, 6)]
    lim = [f'range="{lo!r} {hi!r}"' for lo, hi in LIMITS]
    fingers = []
    for side, s in (("left", 1.0), ("right", -1.0)):
        # Each finger turns about y; positive opens, so the axis flips with the side.
        fingers.append(f"""
        <body name="{p}finger_{side}" pos="{vec((s * FINGER_X, 0, FINGER_PIVOT))}">
          <inertial pos="0 0 0.04" mass="0.025" diaginertia="2e-5 2e-5 2e-6"/>
          <joint name="{p}finger_{side}" axis="0 {s!r} 0" range="{vec(FINGER_RANGE)}" armature="0.001" damping="0.01"/>
          <geom name="{p}finger_{side}_geom" type="box" size="0.004 0.012 {FINGER_LENGTH / 2!r}"
                pos="0 0 {FINGER_LENGTH / 2!r}" rgba="{DARK_RGBA}" friction="1.5 0.02 0.001" condim="4"/>
          <site name="{p}force_{side}_rear" type="box" size="0.008 0.014 {PAD / 2!r}" pos="{-s * 0.004!r} 0 {PAD / 2!r}" rgba="0 0 0 0"/>
          <site name="{p}force_{side}_front" type="box" size="0.008 0.014 {PAD / 2 + 0.003!r}" pos="{-s * 0.004!r} 0 {1.5 * PAD!r}" rgba="0 0 0 0"/>
        </body>""")
    body = f"""
<body name="{p}base" pos="{vec(pos)}" childclass="robot">
  <geom name="{p}base_plate" type="cylinder" size="0.075 0.01" pos="0 0 0.01" rgba="{DARK_RGBA}"/>
  <geom name="{p}base_column" type="cylinder" size="0.055 0.08" pos="0 0 0.09" rgba="{ARM_RGBA}"/>
  <body name="{p}link1" pos="0 0 {SHOULDER_HEIGHT!r}">
    <inertial pos="0 0 -0.03" mass="{MASSES[0]!r}" diaginertia="0.002 0.002 0.0015"/>
    <joint name="{j[0]}" axis="0 0 1" {lim[0]} armature="0.02" damping="0.1"/>
    <geom name="{p}link1_geom" type="cylinder" size="0.05 0.03" pos="0 0 -0.03" rgba="{ARM_RGBA}"/>
    <body name="{p}link2" quat="{vec(quat_x(math.pi / 2))}">
      <inertial pos="0.095 0 0" mass="{MASSES[1]!r}" diaginertia="0.0008 0.003 0.003"/>
      <joint name="{j[1]}" axis="0 0 1" {lim[1]} armature="0.02" damping="0.1"/>
      <geom name="{p}link2_geom" type="capsule" fromto="0 0 0 {SEG2!r} 0 0" size="0.035" rgba="{ARM_RGBA}"/>
      <body name="{p}link3" pos="{SEG2!r} 0 0">
        <inertial pos="0.07 0 0" mass="{MASSES[2]!r}" diaginertia="0.0006 0.002 0.002"/>
        <joint name="{j[2]}" axis="0 0 1" {lim[2]} armature="0.015" damping="0.1"/>
        <geom name="{p}link3_geom" type="capsule" fromto="0 0 0 {SEG3!r} 0 0" size="0.032" rgba="{ARM_RGBA}"/>
        <body name="{p}link4" pos="{SEG3!r} 0 0">
          <inertial pos="0 0.07 0" mass="{MASSES[3]!r}" diaginertia="0.002 0.0005 0.002"/>
          <joint name="{j[3]}" axis="0 0 1" {lim[3]} armature="0.01" damping="0.05"/>
          <geom name="{p}link4_geom" type="capsule" fromto="0 0 0 0 {SEG4 - 0.03!r} 0" size="0.03" rgba="{ARM_RGBA}"/>
          <body name="{p}link5" pos="0 {SEG4!r} 0" quat="{vec(quat_x(-math.pi / 2))}">
            <inertial pos="0 0 0.03" mass="{MASSES[4]!r}" diaginertia="0.0003 0.0003 0.0002"/>
            <joint name="{j[4]}" axis="0 0 1" {lim[4]} armature="0.005" damping="0.02"/>
            <geom name="{p}wrist_geom" type="cylinder" size="0.03 0.025" pos="0 0 0.0" rgba="{DARK_RGBA}"/>
            <geom name="{p}gripper_geom" type="box" size="0.045 0.018 0.02" pos="0 0 0.045" rgba="{DARK_RGBA}"/>
            <site name="{p}tcp" pos="0 0 {TOOL!r}" size="0.008" rgba="0 0 0 0"/>
            <site name="{p}ir_centre" pos="0 0 0.062" size="0.003" rgba="0 0 0 0"/>
            <site name="{p}button" type="box" pos="0 0.02 0.045" size="0.01 0.003 0.01" rgba="0.8 0.1 0.1 1"/>
            {fingers[0]}
            {fingers[1]}
          </body>
        </body>
      </body>
    </body>
  </body>
</body>"""
    actuators = "\n".join(
        [
            *(
                f'<position name="{jn}" joint="{jn}" kp="{KP[i]!r}" kv="{KV[i]!r}" ctrlrange="{vec(LIMITS[i])}"'
                f' forcerange="{-FORCE_LIMIT[i]!r} {FORCE_LIMIT[i]!r}"/>'
                for i, jn in enumerate(j)
            ),
            f'<position name="{p}gripper" joint="{p}finger_left" kp="2" kv="0.05" ctrlrange="{vec(FINGER_RANGE)}"'
            ' forcerange="-0.6 0.6"/>',
        ]
    )
    equalities = (
        f'<joint name="{p}finger_mimic" joint1="{p}finger_right" joint2="{p}finger_left" polycoef="0 1 0 0 0"'
        ' solref="0.005 1"/>'
    )
    sensors = "\n".join(
        [
            *(f'<rangefinder name="{p}ir_{n}" site="{p}ir_{n}"/>' for n in ("centre",)),
            *(
                f'<touch name="{p}force_{side}_{end}" site="{p}force_{side}_{end}"/>'
                for side in ("left", "right")
                for end in ("front", "rear")
            ),
        ]
    )
    return RobotXml(
        name="katana",
        body=body,
        actuators=actuators,
        equalities=equalities,
        sensors=sensors,
        groups={"arm": tuple(j), "gripper": (f"{p}gripper",)},
        cameras=(),
        root_body=f"{p}base",
    )
