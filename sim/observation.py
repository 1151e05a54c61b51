"""What the robot senses in one control step, and the ground truth kept apart from it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Observation:
    """The robot's senses after a world step. Learners read only this.

    joint_pos/joint_vel: per actuator group, the actuated joints in command order [rad, rad/s].
    fingertip_force: Dexter's 6-axis load cells, name -> (fx, fy, fz, tx, ty, tz) [N, N m] in the tip frame.
    ir_range: the Katana's IR channels, name -> distance [m], or -1.0 when nothing is within range.
    ir_reflectance: the same as the 8-bit value the Katana's sensor controller reports (255 = touching).
    finger_force: the Katana's force pads, name -> normal force [N].
    buttons: name -> pressed.
    held: actuator groups a person is holding (the robot feels its arm being moved: teach mode).
    images: camera -> (H, W, 3) uint8, the latest frame; image_time: when it was rendered [s].
    """

    time: float
    joint_pos: dict[str, np.ndarray]
    joint_vel: dict[str, np.ndarray]
    fingertip_force: dict[str, np.ndarray] = field(default_factory=dict)
    ir_range: dict[str, float] = field(default_factory=dict)
    ir_reflectance: dict[str, int] = field(default_factory=dict)
    finger_force: dict[str, float] = field(default_factory=dict)
    buttons: dict[str, bool] = field(default_factory=dict)
    held: tuple[str, ...] = ()
    images: dict[str, np.ndarray] = field(default_factory=dict)
    image_time: float | None = None


@dataclass(frozen=True)
class GroundTruth:
    """What the simulator knows and the robot does not: for analysis and simulated participants only."""

    time: float
    object_pos: dict[str, np.ndarray]  # free objects, world frame [m]
    object_quat: dict[str, np.ndarray]  # wxyz
    person_present: bool
    card_shown: bool
    grabbed: str | None
    site_pos: dict[str, np.ndarray]  # hand/grasp points of the robot [m]
