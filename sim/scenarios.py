"""The scenarios, an explicit registry: each builds its scene and places its objects for an episode.

Object placements are (x, y) on the scene's table in the world frame [m]; z follows from the table top.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sim.errors import InvalidInputError, UnknownScenarioError
from sim.models import props
from sim.models.dexter import dexter_xml
from sim.models.katana import REST as KATANA_REST
from sim.models.katana import katana_xml
from sim.scene import SceneXml, build_scene

DEXTER_TABLE_X = (0.35, 1.65)
DEXTER_TABLE_Y = (-0.8, 0.8)
DEXTER_TABLE_TOP = 0.80
BALL_RADIUS = 0.0635  # the orange foam ball of seed 001, ≈ 0.127 m across
KATANA_TABLE_X = (-0.35, 0.85)
KATANA_TABLE_Y = (-0.7, 0.7)
KATANA_TABLE_TOP = 0.75
CAN_RADIUS, CAN_HALF_HEIGHT = 0.025, 0.05
PICKUP_XY = (0.40, 0.0)
BOX1_XY, BOX2_XY = (0.18, 0.34), (0.18, -0.34)  # box 1 on the robot's left, box 2 on its right
CAN_DROP_BOXES = {"box1": BOX1_XY, "box2": BOX2_XY}  # where a dropped can may land, besides the table
# The Katana stands on a pedestal: its wrist pitch (±116.5°) rules out reaching down to the table from
# the table's own level, and 0.20 m up it reaches the pick-up place and both boxes with the gripper
# tilted 45-60° down (checked by inverse kinematics over the scene's targets).
KATANA_PEDESTAL = 0.20
CAN_STORAGE = {"red_can": (0.70, 0.55), "green_can": (0.70, -0.55)}  # out of the Katana's reach


@dataclass(frozen=True)
class ObjectSpec:
    """A free object: its half height above the table (to set z) and where it may be placed."""

    half_height: float
    x_range: tuple[float, float]
    y_range: tuple[float, float]


class Termination(Protocol):
    """When an episode of a scene is over, from ground truth read through the world's accessors
    (dm_control's `Task.get_termination(physics)`): None while it goes on, else how it ended."""

    def get_termination(self, world: Any) -> str | None: ...


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    robot: str
    build: Callable[[], SceneXml]
    objects: Mapping[str, ObjectSpec]
    table_top: float
    reward_camera: str  # the camera the white card is held up to
    avatar_xy: tuple[float, float]  # where the person stands, facing the robot
    person_present: bool  # default presence at reset
    default_placement: Callable[[np.random.Generator], dict[str, tuple[float, float]]]
    robot_base: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the robot root's position in the world [m]
    home: Mapping[str, tuple[float, ...]] = field(default_factory=dict)  # joint targets at reset, per group
    # The episode endings this scene can tell from its ground truth, by name (see `Termination`).
    terminations: Mapping[str, Callable[..., Termination]] = field(default_factory=dict)

    def termination(self, name: str, **params: Any) -> Termination:
        """A fresh termination condition of this scene (one per episode: it may keep state)."""
        if name not in self.terminations:
            raise InvalidInputError(
                f"scenario {self.name!r} has no termination {name!r}; terminations: {sorted(self.terminations)}"
            )
        return self.terminations[name](**params)

    def placement(
        self, rng: np.random.Generator, overrides: Mapping[str, tuple[float, float]] | None = None
    ) -> dict[str, tuple[float, float]]:
        """The episode's object placement: the default draw, with overrides checked and applied."""
        placed = self.default_placement(rng)
        for obj, xy in (overrides or {}).items():
            if obj not in self.objects:
                raise InvalidInputError(
                    f"scenario {self.name!r} has no object {obj!r}; objects: {sorted(self.objects)}"
                )
            x, y = (float(v) for v in xy)
            spec = self.objects[obj]
            if not (np.isfinite(x) and np.isfinite(y)):
                raise InvalidInputError(f"placement of {obj!r} must be finite, got {xy!r}")
            if not (spec.x_range[0] <= x <= spec.x_range[1] and spec.y_range[0] <= y <= spec.y_range[1]):
                raise InvalidInputError(
                    f"placement of {obj!r} at ({x}, {y}) is off the table: x in {spec.x_range}, y in {spec.y_range}"
                )
            placed[obj] = (x, y)
        return placed


def _dexter_table() -> SceneXml:
    ball = props.free_object(
        "ball", f'type="sphere" size="{BALL_RADIUS!r}" rgba="0.95 0.45 0.08 1"', 0.05, (0.9, 0.0, 1.0)
    )
    table = props.table("table", DEXTER_TABLE_X, DEXTER_TABLE_Y, DEXTER_TABLE_TOP)
    return build_scene("dexter_table", dexter_xml(), [table, ball])


GESTURE_OBJECTS = {
    "red_block": ('type="box" size="0.035 0.035 0.035" rgba="0.8 0.12 0.1 1"', 0.035, 0.1),
    "blue_cylinder": ('type="cylinder" size="0.03 0.05" rgba="0.15 0.3 0.8 1"', 0.05, 0.1),
    "yellow_ball": ('type="sphere" size="0.04" rgba="0.8 0.7 0.1 1"', 0.04, 0.05),
    "green_box": ('type="box" size="0.05 0.03 0.03" rgba="0.15 0.65 0.2 1"', 0.03, 0.1),
}
GESTURE_SLOTS_Y = (0.45, 0.15, -0.15, -0.45)
GESTURE_X = 1.38  # beyond the arms' reach (≈ 1.1 m), within the person's


def _dexter_gestures() -> SceneXml:
    objs = [
        props.free_object(name, geom, mass, (GESTURE_X, y, DEXTER_TABLE_TOP + half + 0.001))
        for (name, (geom, half, mass)), y in zip(GESTURE_OBJECTS.items(), GESTURE_SLOTS_Y, strict=True)
    ]
    table = props.table("table", DEXTER_TABLE_X, DEXTER_TABLE_Y, DEXTER_TABLE_TOP)
    return build_scene("dexter_gestures", dexter_xml(), [table, *objs])


def _katana_pick_place() -> SceneXml:
    top = KATANA_TABLE_TOP
    table = props.table("table", KATANA_TABLE_X, KATANA_TABLE_Y, top)
    pickup = (
        f'<body name="pickup_place" pos="{PICKUP_XY[0]!r} {PICKUP_XY[1]!r} {top!r}">'
        '<geom name="pickup_pad" type="cylinder" size="0.05 0.002" pos="0 0 0.002" rgba="0.3 0.3 0.32 1"/></body>'
    )
    cans = [
        props.free_object(
            name,
            f'type="cylinder" size="{CAN_RADIUS!r} {CAN_HALF_HEIGHT!r}" rgba="{rgba}"',
            0.08,
            (*CAN_STORAGE[name], top + CAN_HALF_HEIGHT + 0.001),
        )
        for name, rgba in (("red_can", "0.8 0.08 0.06 1"), ("green_can", "0.1 0.65 0.15 1"))
    ]
    boxes = [
        props.open_box("box1", (*BOX1_XY, top), 0.07, 0.06, (0.2, 0.3, 0.65, 1.0)),
        props.open_box("box2", (*BOX2_XY, top), 0.07, 0.06, (0.5, 0.3, 0.6, 1.0)),
    ]
    # The monocular camera looks at the pick-up place from across the table (seed 002 Fig. 3).
    camera = (
        f'<camera name="pickup_camera" pos="{PICKUP_XY[0] + 0.42!r} 0 {top + 0.22!r}"'
        f' xyaxes="0 1 0 -0.4 0 1" fovy="60"/>'
    )
    pedestal = (
        f'<body name="pedestal" pos="0 0 {top + KATANA_PEDESTAL / 2!r}"><geom name="pedestal_geom" type="cylinder"'
        f' size="0.09 {KATANA_PEDESTAL / 2!r}" rgba="0.3 0.3 0.33 1"/></body>'
    )
    return build_scene(
        "katana_pick_place",
        katana_xml((0.0, 0.0, top + KATANA_PEDESTAL)),
        [table, pedestal, pickup, *cans, *boxes],
        [camera],
    )


def _ball_anywhere(rng: np.random.Generator) -> dict[str, tuple[float, float]]:
    spec = SCENARIOS["dexter_table"].objects["ball"]
    return {"ball": (float(rng.uniform(*spec.x_range)), float(rng.uniform(-0.5, 0.5)))}


def _gesture_slots(rng: np.random.Generator) -> dict[str, tuple[float, float]]:
    order = rng.permutation(len(GESTURE_OBJECTS))
    return {name: (GESTURE_X, GESTURE_SLOTS_Y[i]) for name, i in zip(GESTURE_OBJECTS, order, strict=True)}


def _cans_in_storage(rng: np.random.Generator) -> dict[str, tuple[float, float]]:
    return dict(CAN_STORAGE)


class CanDropped:
    """katana_pick_place: over once `can`, lifted by the robot (a hand-over by the person is not a pick),
    has rested for 0.3 s (slower than 0.02 m/s, less than 0.09 m above the table) in a box or on the
    table; it ended "box1", "box2" or "table"."""

    LIFTED = KATANA_TABLE_TOP + 0.05 + 0.06  # the can's centre this high has left the table [m]
    RESTING = KATANA_TABLE_TOP + 0.09  # ... and below this it lies in a box or on the table [m]
    STILL_SPEED, STILL_FOR, BOX_HALF = 0.02, 0.3, 0.07  # [m/s], [s], [m]

    def __init__(self, can: str):
        self.can = can
        self.lifted = False
        self.still_since: float | None = None

    def get_termination(self, world: Any) -> str | None:
        pos = world.object_position(self.can)
        speed = float(np.linalg.norm(world.object_velocity(self.can)))
        if world.holding == self.can:
            return None
        if pos[2] > self.LIFTED:
            self.lifted = True
        if not self.lifted:
            return None
        if speed > self.STILL_SPEED or pos[2] > self.RESTING:
            self.still_since = None
            return None
        t = world.time
        if self.still_since is None:
            self.still_since = t
        if t - self.still_since < self.STILL_FOR:
            return None
        h = self.BOX_HALF
        return next(
            (name for name, (bx, by) in CAN_DROP_BOXES.items() if abs(pos[0] - bx) < h and abs(pos[1] - by) < h),
            "table",
        )


_DEXTER_TABLE_SPEC = ObjectSpec(BALL_RADIUS, (0.45, 1.55), (-0.7, 0.7))
_KATANA_SPEC = ObjectSpec(CAN_HALF_HEIGHT, (-0.3, 0.8), (-0.65, 0.65))

SCENARIOS: dict[str, Scenario] = {
    "dexter_table": Scenario(
        name="dexter_table",
        description="Dexter at a table with the orange foam ball (0.127 m), placed anywhere on it, "
        "including beyond reach (seed 001).",
        robot="dexter",
        build=_dexter_table,
        objects={"ball": _DEXTER_TABLE_SPEC},
        table_top=DEXTER_TABLE_TOP,
        reward_camera="head_left",
        avatar_xy=(2.0, 0.0),
        person_present=False,
        default_placement=_ball_anywhere,
    ),
    "dexter_gestures": Scenario(
        name="dexter_gestures",
        description="Dexter, four distinct objects out of its reach and a person across the table (seed 000).",
        robot="dexter",
        build=_dexter_gestures,
        objects={name: ObjectSpec(half, (0.45, 1.55), (-0.7, 0.7)) for name, (_, half, _) in GESTURE_OBJECTS.items()},
        table_top=DEXTER_TABLE_TOP,
        reward_camera="head_left",
        avatar_xy=(2.0, 0.0),
        person_present=True,
        default_placement=_gesture_slots,
    ),
    "katana_pick_place": Scenario(
        name="katana_pick_place",
        description="The Katana 6M180 with a pick-up place watched by a monocular camera, red and green "
        "cans and two boxes (seed 002).",
        robot="katana",
        build=_katana_pick_place,
        objects={"red_can": _KATANA_SPEC, "green_can": _KATANA_SPEC},
        table_top=KATANA_TABLE_TOP,
        reward_camera="pickup_camera",
        avatar_xy=(1.25, 0.0),
        person_present=True,
        default_placement=_cans_in_storage,
        robot_base=(0.0, 0.0, KATANA_TABLE_TOP + KATANA_PEDESTAL),
        # At rest, folded up with the gripper open: where seed 002's reactive behaviour keeps the arm.
        home={"arm": KATANA_REST, "gripper": (0.30,)},
        terminations={"can_dropped": CanDropped},
    ),
}


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise UnknownScenarioError(f"unknown scenario {name!r}; scenarios: {sorted(SCENARIOS)}") from None
