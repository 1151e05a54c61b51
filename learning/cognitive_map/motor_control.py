"""Seed 002's motor control (Fig. 2): inhibition while held, a memory, stress, a rest attractor, reflexes.

Arm, in priority order:
- a person holds the arm (`"arm" in frame.held`): the planned action is inhibited; the command is the
  current configuration and the memory follows it (so the arm stays where the person leaves it);
- the cognitive map transmits a target: it is remembered, and the stress resets;
- no target: the memory holds the last action while the stress rises by `stress_rate` per second; at
  `stress_threshold` the memory is inhibited, the low-priority rest attractor takes over (the memory
  becomes the rest pose) and the stress resets.
The arm command approaches the remembered goal at `max_speed` per joint (the seed's force controller
"comparing the current and target configurations": the servos never see a jump).
Gripper, a latch: the grasp reflex closes it when the IR sees something between the fingers within
`ir_grasp_range`; the gripper button, or a learned release (a transition from holding to not holding),
opens it. After an opening the reflex is re-armed only once the IR sees nothing at all (no reading), so
the can can fall out (a can sliding out between the fingers reads in and out of the grasp range); a hand
closed on nothing (no pad force, IR clear) for `empty_grasp_timeout` opens again.
The force pads tell whether the gripper is closed on an object (`holding`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

REST_POSE = (0.0, 1.75, -1.75, -1.55, 0.0)  # Katana rest: folded up, the gripper above the base [rad]
GRIPPER_OPEN, GRIPPER_CLOSED = 0.30, -0.44  # finger targets [rad]
MOTOR_STATE_VERSION = 1


class MotorControlError(ValueError):
    """A motor-control state dict of another version."""


@dataclass(frozen=True)
class MotorOutput:
    command: dict[str, np.ndarray]  # {"arm": (5,), "gripper": (1,)} position targets [rad]
    mode: str  # "held" | "target" | "memory" | "rest"
    stress: float
    events: tuple[str, ...] = ()  # "grasp_reflex", "button_open", "release", "empty_open", "return_to_rest"


def grip_force(frame: Any) -> float:
    """Total normal force on the gripper's pads [N]."""
    return float(sum(frame.finger_force.values())) if frame.finger_force else 0.0


class MotorControl:
    def __init__(
        self,
        rest_pose: tuple[float, ...] = REST_POSE,
        stress_rate: float = 0.2,  # [1/s]: with the threshold 1, five seconds without a command
        stress_threshold: float = 1.0,
        ir_grasp_range: float = 0.06,  # [m]
        grip_force_threshold: float = 0.5,  # [N]
        empty_grasp_timeout: float = 1.0,  # [s]
        gripper_open: float = GRIPPER_OPEN,
        gripper_closed: float = GRIPPER_CLOSED,
        rest_tolerance: float = 0.05,  # [rad]: the arm is at rest within this on every joint
        max_speed: float = 1.0,  # [rad/s]: the arm command moves towards its goal at most this fast per joint
    ):
        self.rest_pose = np.asarray(rest_pose, dtype=float)
        self.stress_rate, self.stress_threshold = float(stress_rate), float(stress_threshold)
        self.ir_grasp_range, self.grip_force_threshold = float(ir_grasp_range), float(grip_force_threshold)
        self.empty_grasp_timeout = float(empty_grasp_timeout)
        self.gripper_open, self.gripper_closed = float(gripper_open), float(gripper_closed)
        self.rest_tolerance, self.max_speed = float(rest_tolerance), float(max_speed)
        self.memory_: np.ndarray | None = None  # the goal: last action, manipulated configuration or rest
        self.arm_command_: np.ndarray | None = None  # what is sent: the memory approached at max_speed
        self.stress_ = 0.0
        self.returning_ = False  # the rest attractor is active
        self.closed_ = False  # the gripper latch
        self.reflex_armed_ = True
        self.empty_time_ = 0.0  # how long the closed hand has felt nothing [s]

    def reset(self, frame: Any) -> None:
        """Start from the sensed configuration: memory = current arm, latch = current gripper."""
        self.memory_ = np.array(frame.joint_pos["arm"], dtype=float)
        self.arm_command_ = self.memory_.copy()
        self.stress_, self.returning_, self.empty_time_ = 0.0, False, 0.0
        self.closed_ = self.holding(frame)  # closed only on something; a neutral or empty hand starts open
        self.reflex_armed_ = self._ir_clear(frame)

    def holding(self, frame: Any) -> bool:
        return grip_force(frame) > self.grip_force_threshold

    def at_rest(self, arm: np.ndarray, tolerance: float | None = None) -> bool:
        tolerance = self.rest_tolerance if tolerance is None else tolerance
        return bool(np.abs(np.asarray(arm, dtype=float) - self.rest_pose).max() <= tolerance)

    def _ir_near(self, frame: Any) -> bool:
        r = float(frame.ir_range.get("centre", -1.0))
        return 0.0 <= r <= self.ir_grasp_range

    @staticmethod
    def _ir_clear(frame: Any) -> bool:
        return float(frame.ir_range.get("centre", -1.0)) < 0.0

    def step(
        self, frame: Any, target: np.ndarray | None = None, release: bool = False, dt: float = 0.01
    ) -> MotorOutput:
        """One control step: the arm and gripper commands for `frame`, given the map's target (or None)."""
        arm = np.array(frame.joint_pos["arm"], dtype=float)
        if self.memory_ is None:
            self.reset(frame)
        events: list[str] = []
        if "arm" in frame.held:
            mode, self.memory_, self.stress_, self.returning_ = "held", arm, 0.0, False
        elif target is not None:
            mode, self.memory_, self.stress_, self.returning_ = "target", np.array(target, dtype=float), 0.0, False
        else:
            self.stress_ += self.stress_rate * dt
            if self.stress_ >= self.stress_threshold:
                if not self.returning_:
                    events.append("return_to_rest")
                self.memory_, self.stress_, self.returning_ = self.rest_pose.copy(), 0.0, True
            mode = "rest" if self.returning_ else "memory"
        if mode == "held":
            self.arm_command_ = arm.copy()
        else:
            step = self.max_speed * dt
            error = self.memory_ - self.arm_command_
            self.arm_command_ = self.arm_command_ + np.minimum(np.maximum(error, -step), step)  # np.clip's values
        events += self._gripper(frame, release and mode == "target", dt)
        return MotorOutput(self.command(), mode, self.stress_, tuple(events))

    def command(self) -> dict[str, np.ndarray]:
        """The current command: the memory for the arm, the latch for the gripper."""
        if self.memory_ is None:
            raise MotorControlError("no command before the first frame: call reset(frame) or step(frame)")
        return {
            "arm": self.arm_command_.copy(),
            "gripper": np.array([self.gripper_closed if self.closed_ else self.gripper_open]),
        }

    def _gripper(self, frame: Any, release: bool, dt: float) -> list[str]:
        near = self._ir_near(frame)
        if frame.buttons.get("gripper", False):
            was_closed, self.closed_, self.reflex_armed_ = self.closed_, False, False
            return ["button_open"] if was_closed else []
        if self._ir_clear(frame):
            self.reflex_armed_ = True
        if self.closed_ and release:
            self.closed_, self.reflex_armed_ = False, False
            return ["release"]
        if self.closed_ and not self.holding(frame) and self._ir_clear(frame):
            self.empty_time_ += dt
            if self.empty_time_ >= self.empty_grasp_timeout:
                self.closed_, self.empty_time_ = False, 0.0
                return ["empty_open"]
        else:
            self.empty_time_ = 0.0
        if not self.closed_ and self.reflex_armed_ and near:
            self.closed_ = True
            return ["grasp_reflex"]
        return []

    def state_dict(self) -> dict[str, Any]:
        return {
            "version": MOTOR_STATE_VERSION,
            "memory": None if self.memory_ is None else self.memory_.tolist(),
            "arm_command": None if self.arm_command_ is None else self.arm_command_.tolist(),
            "stress": self.stress_,
            "returning": self.returning_,
            "closed": self.closed_,
            "reflex_armed": self.reflex_armed_,
            "empty_time": self.empty_time_,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("version") != MOTOR_STATE_VERSION:
            raise MotorControlError(f"motor state version {state.get('version')}; expected {MOTOR_STATE_VERSION}")
        self.memory_ = None if state["memory"] is None else np.array(state["memory"], dtype=float)
        self.arm_command_ = None if state["arm_command"] is None else np.array(state["arm_command"], dtype=float)
        self.stress_, self.returning_ = float(state["stress"]), bool(state["returning"])
        self.closed_, self.reflex_armed_ = bool(state["closed"]), bool(state["reflex_armed"])
        self.empty_time_ = float(state["empty_time"])
