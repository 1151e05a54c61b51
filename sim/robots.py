"""The robots, an explicit registry: their MJCF pieces and robot-only MJCF for kinematics."""

from __future__ import annotations

from collections.abc import Callable

from sim.errors import SimError
from sim.models.dexter import RobotXml, dexter_xml
from sim.models.katana import katana_xml
from sim.scene import robot_only_xml

ROBOTS: dict[str, Callable[[], RobotXml]] = {"dexter": dexter_xml, "katana": katana_xml}


def robot_xml(name: str) -> RobotXml:
    if name not in ROBOTS:
        raise SimError(f"unknown robot {name!r}; robots: {sorted(ROBOTS)}")
    return ROBOTS[name]()


def robot_mjcf(name: str) -> str:
    """The robot alone at the origin: its root is the only top-level body (pinocchio's parser needs that)."""
    return robot_only_xml(robot_xml(name))
