"""Dexter: a fixed torso with two WAMs and BarrettHands and a pan/tilt stereo head, as one MJCF tree.

Dexter's frame is the world frame of its scenes: x forward, y left, z up, origin on the floor under the
torso. The UMass pages give Dexter's parts (two WAMs, two BarrettHands, a BiSight head) but not their
placement; these choices are ours and documented in docs/robots.md:
- shoulders (WAM frame 0) at x = 0.10 m, y = ±0.33 m, z = 1.10 m, mounted upright (zero pose points up).
  With a 0.91 m arm and the grasp point 0.12 m beyond the tool plate, the reach over a table at
  z = 0.80 m lands near x ≈ 1.1 m, where seed 001 found its boundary (x = 1.09 m);
- the head: pan about z and tilt about y at (0.02, 0, 1.52) m, a simplification of BiSight's 4 DOF;
- two cameras 0.12 m apart (stereo baseline, chosen for depth resolution over the 0.4–1.6 m table),
  fixed vergence, vertical field of view 60°.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.models.barrett_hand import hand_xml
from sim.models.mjcf import rgba, vec
from sim.models.wam import wam_xml

SHOULDER_X, SHOULDER_Y, SHOULDER_Z = 0.10, 0.33, 1.10
HEAD_POS = (0.02, 0.0, 1.52)
STEREO_BASELINE = 0.12  # [m]
CAMERA_FOVY = 60.0  # [deg]; MJCF's camera fovy is always in degrees
PAN_RANGE = (-1.5, 1.5)
TILT_RANGE = (-0.6, 1.2)  # positive tilts down
TORSO_RGBA = rgba(0.35, 0.37, 0.42)


@dataclass(frozen=True)
class RobotXml:
    """The pieces of MJCF one robot contributes to a scene."""

    name: str
    body: str
    actuators: str
    equalities: str
    sensors: str
    groups: dict[str, tuple[str, ...]]  # actuator group -> actuator (= joint) names, in command order
    cameras: tuple[str, ...]
    root_body: str


def dexter_xml() -> RobotXml:
    arms, actuators, equalities, sensors, groups = [], [], [], [], {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hand = hand_xml(f"{side}_hand_")
        arm = wam_xml(f"{side}_wam_", (SHOULDER_X, sign * SHOULDER_Y, SHOULDER_Z), (1.0, 0.0, 0.0, 0.0), hand.body)
        arms.append(arm.body)
        actuators += [arm.actuators, hand.actuators]
        equalities.append(hand.equalities)
        sensors.append(hand.sensors)
        groups[f"{side}_arm"] = arm.joints
        groups[f"{side}_hand"] = hand.joints
    groups["head"] = ("head_pan", "head_tilt")
    actuators.append(
        f'<position name="head_pan" joint="head_pan" kp="30" kv="3" ctrlrange="{vec(PAN_RANGE)}" forcerange="-10 10"/>\n'
        f'<position name="head_tilt" joint="head_tilt" kp="30" kv="3" ctrlrange="{vec(TILT_RANGE)}"'
        ' forcerange="-10 10"/>'
    )
    half = STEREO_BASELINE / 2
    head = f"""
<body name="head_pan" pos="{vec(HEAD_POS)}">
  <inertial pos="0 0 0.03" mass="1.5" diaginertia="0.005 0.005 0.004"/>
  <joint name="head_pan" axis="0 0 1" range="{vec(PAN_RANGE)}" armature="0.05" damping="0.5"/>
  <geom name="head_neck" type="cylinder" size="0.04 0.04" pos="0 0 0.02" rgba="{TORSO_RGBA}"/>
  <body name="head_tilt" pos="0 0 0.08">
    <inertial pos="0 0 0" mass="2.0" diaginertia="0.01 0.006 0.01"/>
    <joint name="head_tilt" axis="0 1 0" range="{vec(TILT_RANGE)}" armature="0.05" damping="0.5"/>
    <geom name="head_bar" type="box" size="0.04 0.11 0.03" rgba="{TORSO_RGBA}"/>
    <geom name="head_eye_left" type="cylinder" size="0.025 0.03" pos="0.05 {half!r} 0" quat="0.7071067811865476 0 0.7071067811865476 0" rgba="0.1 0.1 0.12 1"/>
    <geom name="head_eye_right" type="cylinder" size="0.025 0.03" pos="0.05 {-half!r} 0" quat="0.7071067811865476 0 0.7071067811865476 0" rgba="0.1 0.1 0.12 1"/>
    <camera name="head_left" pos="0.081 {half!r} 0" xyaxes="0 -1 0 0 0 1" fovy="{CAMERA_FOVY!r}"/>
    <camera name="head_right" pos="0.081 {-half!r} 0" xyaxes="0 -1 0 0 0 1" fovy="{CAMERA_FOVY!r}"/>
  </body>
</body>"""
    body = f"""
<body name="torso" childclass="robot">
  <geom name="torso_column" type="box" size="0.16 0.2 0.55" pos="-0.12 0 0.55" rgba="{TORSO_RGBA}"/>
  <geom name="torso_shoulders" type="box" size="0.1 0.5 0.05" pos="-0.06 0 {SHOULDER_Z - 0.45!r}" rgba="{TORSO_RGBA}"/>
  {arms[0]}
  {arms[1]}
  {head}
</body>"""
    return RobotXml(
        name="dexter",
        body=body,
        actuators="\n".join(actuators),
        equalities="\n".join(equalities),
        sensors="\n".join(sensors),
        groups=groups,
        cameras=("head_left", "head_right"),
        root_body="torso",
    )
