"""Assemble a scene's MJCF: one robot, props and the shared settings (physics, lights, rendering)."""

from __future__ import annotations

from dataclasses import dataclass, field

from sim.models.dexter import RobotXml
from sim.models.props import CARD_MATERIAL, avatar, card

TIMESTEP = 0.002  # physics step [s] (DESIGN §2)
MOUSE_SPRING_STIFFNESS = 1000.0  # platform-notes: stiffness 1000 tracks a dragged wrist to ~2 cm

# Contact filtering: robot geoms (class "robot": contype 2, conaffinity 1) touch props (contype 1,
# conaffinity 3) but not each other, so a 7-DOF arm with a hand cannot lock itself up.
_HEADER = f"""<mujoco model="{{name}}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP!r}" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <visual>
    <global offwidth="{{offwidth}}" offheight="{{offheight}}"/>
    <quality offsamples="0" shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map stiffness="{MOUSE_SPRING_STIFFNESS!r}"/>
  </visual>
  <default>
    <geom contype="1" conaffinity="3"/>
    <default class="robot">
      <geom contype="2" conaffinity="1"/>
    </default>
  </default>
  <asset>
    {CARD_MATERIAL}
  </asset>
"""


@dataclass(frozen=True)
class SceneXml:
    xml: str
    robot: RobotXml
    cameras: tuple[str, ...]  # the robot's cameras first, then the scene's fixed ones
    extra: dict = field(default_factory=dict)


def build_scene(
    name: str,
    robot: RobotXml,
    props: list[str],
    scene_cameras: list[str] | None = None,
    offscreen: tuple[int, int] = (640, 480),
) -> SceneXml:
    """One robot (gravity-compensated, like the real arms' controllers) with props, avatar and card."""
    robot_body = robot.body.replace("<body ", '<body gravcomp="1" ')
    cams = list(scene_cameras or [])
    xml = (
        _HEADER.format(name=name, offwidth=offscreen[0], offheight=offscreen[1])
        + "  <worldbody>\n"
        + '    <light name="sun" directional="true" pos="0 0 4" dir="0.3 0.2 -1" diffuse="0.45 0.45 0.45"'
        ' specular="0 0 0" castshadow="false"/>\n'
        + '    <geom name="floor" type="plane" size="4 4 0.1" rgba="0.42 0.43 0.45 1"/>\n'
        + robot_body
        + "\n".join(props)
        + "\n".join(cams)
        + avatar()
        + card()
        + "\n  </worldbody>\n"
        + f"  <equality>\n{robot.equalities}\n  </equality>\n"
        + f"  <actuator>\n{robot.actuators}\n  </actuator>\n"
        + f"  <sensor>\n{robot.sensors}\n  </sensor>\n"
        + "</mujoco>\n"
    )
    cam_names = robot.cameras + tuple(_camera_name(c) for c in cams)
    return SceneXml(xml=xml, robot=robot, cameras=cam_names)


def robot_only_xml(robot: RobotXml) -> str:
    """The robot alone, its root the first and only top-level body, for pinocchio's MJCF parser."""
    return (
        f'<mujoco model="{robot.name}">\n  <compiler angle="radian" autolimits="true"/>\n'
        '  <default><default class="robot"><geom contype="2" conaffinity="1"/></default></default>\n'
        f"  <worldbody>\n{robot.body}\n  </worldbody>\n"
        f"  <equality>\n{robot.equalities}\n  </equality>\n"
        "</mujoco>\n"
    )


def _camera_name(camera_xml: str) -> str:
    return camera_xml.split('name="', 1)[1].split('"', 1)[0]
