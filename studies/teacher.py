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
REST_TCP = (0.42, 0.0, 1.34)  # where the tool is with the Katana at rest (gripper level, pointing out)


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
        self.history: list[dict] = []  # per episode: {"mode", "corrected", "rewarded"}
        self._last_drop: dict[str, str | None] = {}  # where each can last landed, as the teacher saw
        self._episode = {"mode": "", "corrected": False, "rewarded": False}

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        params = dict(episode.params)
        self._episode = {"mode": params.get("teacher", "watch"), "corrected": False, "rewarded": False}
        self._plan = self._run(params.get("teacher", "watch"), params["can"], params.get("box"), view)

    def poll(self, view: PersonView) -> list[HumanInput]:
        return next(self._plan, [])

    def end_episode(self, outcome: str) -> None:
        self._plan = iter(())
        self.history.append(dict(self._episode))

    # -- the episode ---------------------------------------------------------------------------------
    def _run(self, mode: str, can: str, box: str | None, view: PersonView) -> Iterator[list[HumanInput]]:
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

    def _guide(self, view: PersonView, tcp_goal, quat, watch: str | None = None) -> Iterator[list[HumanInput]]:
        """Move the held wrist so that the TCP reaches `tcp_goal` with the gripper at `quat`; when
        `watch` names an object (the can being carried), the final nudges bring that object there."""
        if quat is None:  # holding only a point: the gripper points where it points
            axis = view.body_axes(WRIST)[:, 2]
        else:
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, np.array(quat))
            axis = R.reshape(3, 3)[:, 2]
        goal = np.asarray(tcp_goal, dtype=float) - axis * TOOL
        start = view.body_position(WRIST)
        n = max(2, int(np.linalg.norm(goal - start) / (HAND_SPEED * self.dt)))
        for s in np.linspace(0.0, 1.0, n)[1:]:
            yield [Drag(tuple(start + (goal - start) * s), quat)]
        # Then, as a person would, look where the gripper is and nudge the hand until it is there.
        hand = goal.copy()
        for _ in range(int(1.0 / self.dt)):
            if watch is None:
                seen = view.body_position(WRIST) + view.body_axes(WRIST)[:, 2] * TOOL
            else:
                seen = view.object_position(watch)
            error = np.asarray(tcp_goal, dtype=float) - seen
            if np.linalg.norm(error) < 0.004:
                break
            hand = hand + 0.05 * error
            yield [Drag(tuple(hand), quat)]
        yield from self._wait(0.2)

    def _take_wrist(self, view: PersonView) -> list[HumanInput]:
        p = view.body_position(WRIST)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, view.body_axes(WRIST).flatten())
        return [Grab(WRIST, tuple(p), tuple(p), tuple(q))]

    def _demonstrate(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        yield [Press("gripper")]  # make sure the gripper is open before showing the grasp
        yield from self._wait(0.5)
        yield self._take_wrist(view)
        down = gripper_quat(0.0)
        here = view.body_position(WRIST) + view.body_axes(WRIST)[:, 2] * TOOL
        if here[2] < CAN_GRASP_Z + 0.2:  # the gripper is low, maybe by the can: lift it clear first
            yield from self._guide(view, (here[0] - 0.08, here[1], CAN_GRASP_Z + 0.25), gripper_quat(_yaw(here[:2])))
        yield from self._guide(view, (PICKUP[0] - 0.10, PICKUP[1], CAN_GRASP_Z + 0.15), down)
        yield from self._guide(view, (PICKUP[0], PICKUP[1], CAN_GRASP_Z), down)
        yield from self._wait(1.0)  # the grasp reflex closes the gripper on the can
        self._last_drop[can] = box  # what the teacher has shown is what it now expects
        yield from self._carry_to_box(can, box, view)

    def _carry_to_box(
        self, can: str, box: str, view: PersonView, hold_orientation: bool = True
    ) -> Iterator[list[HumanInput]]:
        here = view.body_position(WRIST)
        hold = (lambda q: q) if hold_orientation else (lambda q: None)
        yield from self._guide(view, (here[0] + 0.05, here[1], ABOVE_BOX_Z), hold(gripper_quat(_yaw(here[:2]))))
        bx, by = BOXES[box]
        yield from self._guide(view, (bx, by, ABOVE_BOX_Z), hold(gripper_quat(_yaw((bx, by)))))
        yield [Press("gripper")]
        yield from self._wait(0.8)
        yield from self._reward_if_in(can, box, view, timeout=2.0)
        # "The robot then waits until the teacher demonstrates how to move from the box to its initial
        # position" (002 §III): the teacher shows the way back to rest, which closes the loop.
        here = view.body_position(WRIST)
        yield from self._guide(
            view, (here[0] + 0.1, here[1] * 0.5, REST_TCP[2] - 0.1), hold(gripper_quat(_yaw(here[:2]), 0.3))
        )
        yield from self._guide(view, REST_TCP, hold(gripper_quat(0.0, 0.0)))
        yield [Release()]

    def _teach(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        """Reward a drop in `box`; if the robot's last drop of this can went elsewhere, take the arm as
        it sets off with the can and show it the way. (The seed's teacher grabs the arm mid-way; taking
        a fast-moving arm brakes it so hard in the simulator that the can is shaken out, so this teacher
        takes it as the carry begins, which teaches the same transitions out of the grasp.)"""
        expect_wrong = self._last_drop.get(can) != box
        lifted_at = None
        for _ in range(int(30.0 / self.dt)):
            pos = view.object_position(can)
            carrying = view.robot_status.startswith("taking the")
            if expect_wrong and carrying and pos[2] > CAN_GRASP_Z + 0.005:
                self.corrections += 1
                self._episode["corrected"] = True
                p = view.body_position(WRIST)
                yield [Grab(WRIST, tuple(p), tuple(p))]
                self._last_drop[can] = None  # until the robot drops it in `box` by itself
                for _ in range(int(0.3 / self.dt)):  # move with the arm, bringing it to a stop
                    yield [Drag(tuple(view.body_position(WRIST)))]
                q = np.zeros(4)  # then close the hand around the wrist as it now is
                mujoco.mju_mat2Quat(q, view.body_axes(WRIST).flatten())
                yield [Drag(tuple(view.body_position(WRIST)), tuple(float(v) for v in q))]
                yield from self._carry_to_box(can, box, view)
                return
            if pos[2] > CAN_GRASP_Z + 0.08 and lifted_at is None:
                lifted_at = view.time
            if self._in_box(pos, box):
                self._last_drop[can] = box
                yield from self._reward_if_in(can, box, view, timeout=1.0)
                return
            if lifted_at is not None and pos[2] < 0.84:
                where = next((b for b in BOXES if self._in_box(pos, b)), None)
                if where is not None or not self._over_any_box(pos):
                    self._last_drop[can] = where or "table"
                    return
            yield []

    def _reward_if_in(self, can: str, box: str, view: PersonView, timeout: float) -> Iterator[list[HumanInput]]:
        for _ in range(int(timeout / self.dt)):
            if self._in_box(view.object_position(can), box):
                self.rewards += 1
                self._episode["rewarded"] = True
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
