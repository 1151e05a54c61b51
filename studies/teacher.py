"""The kinesthetic teacher of seed 002, simulated: it hands cans over, moves the Katana by the wrist,
presses the gripper button and shows the white card, through HumanInput only.

Modes, per episode (the phase's `teacher` param), each starting by putting the episode's can on the
pick-up place (taking it from wherever it is: storage, a box):
- `demonstrate`: take the wrist, guide the gripper around the can, wait for the grasp reflex, guide it
  over the target box, press the gripper button, show the card once the can has dropped, let go;
- `teach`: watch the robot; if it carries the can towards the other box, take the wrist mid-way, guide
  it over the target box and press the button (a correction); show the card after a drop in the target box;
- `watch`: hand the can over and only watch (a test: no card, no correction).
The teacher sees what a person sees (PersonView): where the cans, the gripper and the wrist are.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from sim.inputs import Drag, Grab, HideCard, HumanInput, Press, Release, ShowCard
from studies.participant import PersonView
from studies.schedule import ScheduledEpisode
from studies.simulated import carry_path

WRIST = "katana_link5"
TOOL = 0.166  # TCP beyond the wrist along the gripper axis [m]
TILT = np.radians(50)  # the teacher holds the gripper tilted down by this
HAND_SPEED = 0.25  # [m/s] of the wrist while guiding
BOXES = {"box1": (0.18, 0.34), "box2": (0.18, -0.34)}
PICKUP = (0.40, 0.0)
CAN_GRASP_Z = 0.80
ABOVE_BOX_Z = 0.93
CARD_SECONDS = 1.2


def gripper_quat(yaw: float, tilt: float = TILT) -> tuple[float, float, float, float]:
    """Gripper axis pointing out at `yaw`, tilted down by `tilt`, the fingers closing horizontally."""
    z = np.array([np.cos(yaw) * np.cos(tilt), np.sin(yaw) * np.cos(tilt), -np.sin(tilt)])
    x = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    R = np.column_stack([x, np.cross(z, x), z])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.flatten())
    return tuple(float(v) for v in q)


def _yaw(xy) -> float:
    return float(np.arctan2(xy[1], xy[0]))


class KinestheticTeacher:
    profile = "kinesthetic_teacher"

    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01):
        self.code, self.rng, self.dt = code, rng, dt
        self._plan: Iterator[list[HumanInput]] = iter(())
        self.corrections = 0  # corrections given in this session
        self.rewards = 0

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        params = dict(episode.params)
        self._plan = self._episode(params.get("teacher", "watch"), params["can"], params.get("box"), view)

    def poll(self, view: PersonView) -> list[HumanInput]:
        return next(self._plan, [])

    def end_episode(self, outcome: str) -> None:
        self._plan = iter(())

    # -- the episode ---------------------------------------------------------------------------------
    def _episode(self, mode: str, can: str, box: str | None, view: PersonView) -> Iterator[list[HumanInput]]:
        yield from self._wait(0.3)
        yield from self._hand_over(can, view)
        if mode == "demonstrate":
            yield from self._demonstrate(can, box, view)
        elif mode == "teach":
            yield from self._teach(can, box, view)
        while True:
            yield []

    def _hand_over(self, can: str, view: PersonView) -> Iterator[list[HumanInput]]:
        start = view.object_position(can)
        goal = np.array([PICKUP[0], PICKUP[1], 0.75 + 0.05 + 0.001])
        if np.linalg.norm(start[:2] - goal[:2]) < 0.01:
            return
        lifted = start + [0.0, 0.0, 0.05] if start[2] < 0.9 else start
        yield [Grab(can, tuple(start), tuple(start), (1.0, 0.0, 0.0, 0.0))]
        path = [start + (lifted - start) * s for s in np.linspace(0, 1, 10)[1:]]
        path += carry_path(lifted, goal, self.dt)
        for p in path:
            yield [Drag(tuple(p), (1.0, 0.0, 0.0, 0.0))]
        yield from self._wait(0.3)
        yield [Release()]
        yield from self._wait(0.5)

    def _guide(self, view: PersonView, tcp_goal, quat) -> Iterator[list[HumanInput]]:
        """Move the held wrist so that the TCP reaches `tcp_goal` with the gripper at `quat`."""
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.array(quat))
        goal = np.asarray(tcp_goal, dtype=float) - R.reshape(3, 3)[:, 2] * TOOL
        start = view.body_position(WRIST)
        n = max(2, int(np.linalg.norm(goal - start) / (HAND_SPEED * self.dt)))
        for s in np.linspace(0.0, 1.0, n)[1:]:
            yield [Drag(tuple(start + (goal - start) * s), quat)]
        yield from self._wait(0.3)

    def _take_wrist(self, view: PersonView) -> list[HumanInput]:
        p = view.body_position(WRIST)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, view.body_axes(WRIST).flatten())
        return [Grab(WRIST, tuple(p), tuple(p), tuple(q))]

    def _demonstrate(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        yield self._take_wrist(view)
        down = gripper_quat(0.0)
        yield from self._guide(view, (PICKUP[0] - 0.10, PICKUP[1], CAN_GRASP_Z + 0.15), down)
        yield from self._guide(view, (PICKUP[0], PICKUP[1], CAN_GRASP_Z), down)
        yield from self._wait(1.0)  # the grasp reflex closes the gripper on the can
        yield from self._carry_to_box(can, box, view)

    def _carry_to_box(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        here = view.body_position(WRIST)
        yield from self._guide(view, (here[0] + 0.05, here[1], ABOVE_BOX_Z), gripper_quat(_yaw(here[:2])))
        bx, by = BOXES[box]
        yield from self._guide(view, (bx, by, ABOVE_BOX_Z), gripper_quat(_yaw((bx, by))))
        yield [Press("gripper")]
        yield from self._wait(0.8)
        yield [Release()]
        yield from self._reward_if_in(can, box, view, timeout=2.0)

    def _teach(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        target_side = np.sign(BOXES[box][1])
        lifted_at = None
        for _ in range(int(30.0 / self.dt)):
            pos = view.object_position(can)
            wrist = view.body_position(WRIST)
            if pos[2] > CAN_GRASP_Z + 0.08 and lifted_at is None:
                lifted_at = view.time
            if lifted_at is not None and abs(wrist[1]) > 0.08 and np.sign(wrist[1]) != target_side:
                self.corrections += 1  # heading for the other box: take the arm mid-way
                yield self._take_wrist(view)
                yield from self._carry_to_box(can, box, view)
                return
            if self._in_box(pos, box):
                yield from self._reward_if_in(can, box, view, timeout=1.0)
                return
            if lifted_at is not None and pos[2] < 0.83 and not self._over_any_box(pos):
                return  # dropped on the table: nothing to reward
            yield []

    def _reward_if_in(self, can: str, box: str, view: PersonView, timeout: float) -> Iterator[list[HumanInput]]:
        for _ in range(int(timeout / self.dt)):
            if self._in_box(view.object_position(can), box):
                self.rewards += 1
                yield [ShowCard("white")]
                yield from self._wait(CARD_SECONDS)
                yield [HideCard()]
                return
            yield []

    @staticmethod
    def _in_box(pos: np.ndarray, box: str) -> bool:
        bx, by = BOXES[box]
        return abs(pos[0] - bx) < 0.07 and abs(pos[1] - by) < 0.07 and pos[2] < 0.84

    @staticmethod
    def _over_any_box(pos: np.ndarray) -> bool:
        return any(abs(pos[0] - bx) < 0.09 and abs(pos[1] - by) < 0.09 for bx, by in BOXES.values())

    def _wait(self, seconds: float) -> Iterator[list[HumanInput]]:
        for _ in range(int(seconds / self.dt)):
            yield []
