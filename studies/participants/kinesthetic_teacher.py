"""The kinesthetic teacher of seed 002, simulated: it hands cans over, moves the Katana by the wrist,
presses the gripper button and shows the white card, through HumanInput only.

Every episode starts with the teacher emptying the box the episode's can should go to (a can standing in
a box is a pedestal for the next one) and putting the episode's can on the pick-up place (slid in low
from the front, let go as soon as the robot takes it). Then, by the phase's `teacher` param:
- `demonstrate`: take the wrist, guide the gripper around the can, wait for the grasp reflex, guide it
  over the target box, press the gripper button, show the card once the can has dropped, show the way
  back to rest and let go;
- `teach`: watch the robot; if it carries the can towards another box, take the wrist mid-way, guide
  it over the target box and press the button (a correction: only the way to the box, 002 §IV); show
  the card after a drop in the target box;
- `watch`: hand the can over and only watch (a test: no card, no correction).
In every mode, when the robot stands still beside the can with its gripper open, the teacher pushes the
can into the gripper (`helps`). The session's seed varies the person from episode to episode (`_vary`).
The teacher sees what a person sees (PersonView): the cans, the gripper, the wrist, the robot's status.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from sim.inputs import Drag, Grab, HideCard, HumanInput, Press, Release, ShowCard
from sim.scenarios import CAN_HALF_HEIGHT, CAN_STORAGE, KATANA_TABLE_TOP
from studies.participants.hand_motions import CARRY_SPEED, LIFT, carry_path, line

if TYPE_CHECKING:
    from studies.participants.participant import PersonView
    from studies.protocols.schedule import ScheduledEpisode

WRIST = "katana_link5"
TOOL = 0.166  # TCP beyond the wrist along the gripper axis [m]
TILT = np.radians(50)  # the teacher holds the gripper tilted down by this
HAND_SPEED = 0.25  # [m/s] of the wrist while guiding
BOXES = {"box1": (0.18, 0.34), "box2": (0.18, -0.34)}
PICKUP = (0.40, 0.0)
CAN_GRASP_Z = 0.80
GRASP_DEPTH = 0.02  # [m] the demonstrated grasp puts the TCP this far past the can's centre
ABOVE_BOX_Z = 0.93
CARD_SECONDS = 1.2
SLIDE_IN = 0.12  # [m] the hand-over sets the can down this far in front of the pick-up place
SLIDE_SPEED = 0.2  # [m/s] and slides it in
SLIDE_HEIGHT = 0.015  # [m] above its place: the hand's spring lets the can sag 1 cm, so it clears the pad by 2 mm
WAIT_BEFORE_HELP = 1.5  # [s] the robot has stood still by the can this long: the teacher helps
PLACE_SCATTER = 0.003  # [m] a hand sets the can down within this of the pick-up place's centre (x and y)
HEADING = 0.08  # [m] sideways from the pick-up place: where the can is going is plain to see
CAN_REST_Z = KATANA_TABLE_TOP + CAN_HALF_HEIGHT + 0.001  # a can's centre standing on the table [m]
REST_TCP = (0.42, 0.0, 1.34)  # where the tool is with the Katana at rest (gripper level, pointing out)


def gripper_quat(yaw: float, tilt: float = TILT) -> tuple[float, float, float, float]:
    """Gripper axis pointing out at `yaw`, tilted down by `tilt`, the fingers closing horizontally."""
    z = np.array([np.cos(yaw) * np.cos(tilt), np.sin(yaw) * np.cos(tilt), -np.sin(tilt)])
    x = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    R = np.column_stack([x, np.cross(z, x), z])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.flatten())
    return tuple(float(v) for v in q)


def _axis(quat) -> np.ndarray:
    """The gripper axis (the body's z) of orientation `quat` (wxyz)."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=float))
    return R.reshape(3, 3)[:, 2]


def _yaw(xy) -> float:
    return float(np.arctan2(xy[1], xy[0]))


class KinestheticTeacher:
    profile = "kinesthetic_teacher"

    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01):
        self.code, self.rng, self.dt = code, rng, dt
        self._plan: Iterator[list[HumanInput]] = iter(())
        self.corrections = 0  # corrections given in this session
        self.rewards = 0
        self.helps = 0  # times the teacher pushed a can into the waiting gripper
        self.history: list[dict] = []  # per episode: {"mode", "corrected", "rewarded"}
        self._episode = {"mode": "", "corrected": False, "rewarded": False}
        self._still_at: tuple[float, np.ndarray] | None = None  # since when, and where, the wrist stands
        self._vary()

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        params = dict(episode.params)
        self._vary()
        self._episode = {"mode": params.get("teacher", "watch"), "corrected": False, "rewarded": False}
        self._plan = self._run(params.get("teacher", "watch"), params["can"], params.get("box"), view)

    def _vary(self) -> None:
        """This episode's person: hand speed, card time, where the can is set down and how far the arm
        must have swung before it is corrected vary from episode to episode (the session's seed)."""
        r = self.rng
        self.hand_speed = HAND_SPEED * float(r.uniform(0.85, 1.15))
        self.card_seconds = CARD_SECONDS * float(r.uniform(0.75, 1.25))
        self.place_offset = r.uniform(-PLACE_SCATTER, PLACE_SCATTER, size=2)
        self.heading = HEADING * float(r.uniform(0.75, 1.25))

    def poll(self, view: PersonView) -> list[HumanInput]:
        return next(self._plan, [])

    def end_episode(self, outcome: str) -> None:
        self._plan = iter(())
        self.history.append(dict(self._episode))

    # -- the episode ---------------------------------------------------------------------------------
    def _run(self, mode: str, can: str, box: str | None, view: PersonView) -> Iterator[list[HumanInput]]:
        yield from self._wait(0.3)
        for other in view.objects():  # the box this can should go to must be empty
            if other != can and box is not None and self._near_box(view.object_position(other), box):
                yield from self._put_away(other, view)
        yield from self._hand_over(can, view)
        if mode == "demonstrate":
            yield from self._demonstrate(can, box, view)
        elif mode == "teach":
            yield from self._teach(can, box, view)
        while True:
            yield from self._help_if_waiting(can, view)
            yield []

    def _hand_over(self, can: str, view: PersonView) -> Iterator[list[HumanInput]]:
        """Put the can on the pick-up place, sliding it in low from the front (+x): the robot may be
        waiting there with its gripper open, and a can lowered from above meets the IR beam, and the
        closing fingers, a few centimetres above its place."""
        goal = np.array([PICKUP[0] + self.place_offset[0], PICKUP[1] + self.place_offset[1], CAN_REST_Z])
        yield from self._carry(can, goal, view, approach=np.array([SLIDE_IN, 0.0, SLIDE_HEIGHT]))

    def _put_away(self, can: str, view: PersonView) -> Iterator[list[HumanInput]]:
        """Take a can out of a box and set it aside: a can left standing in a box is a pedestal that
        the next can dropped there lands on (and stays on, above the box floor)."""
        yield from self._carry(can, np.array([*CAN_STORAGE[can], CAN_REST_Z]), view)

    def _carry(
        self, can: str, goal: np.ndarray, view: PersonView, approach: np.ndarray | None = None
    ) -> Iterator[list[HumanInput]]:
        """Lift the can, carry it over the goal (or over goal + `approach`, then set it down there and
        slide it to the goal) and let go."""
        start = view.object_position(can)
        if np.linalg.norm(start[:2] - goal[:2]) < 0.01:
            return
        lifted = start + [0.0, 0.0, 0.05] if start[2] < 0.9 else start
        upright = (1.0, 0.0, 0.0, 0.0)
        yield [Grab(can, tuple(start), tuple(start), upright)]
        if approach is None:
            path = line(start, lifted, CARRY_SPEED, self.dt) + carry_path(lifted, goal, self.dt)
        else:
            up, front = lifted + [0.0, 0.0, LIFT], goal + approach
            above_front = np.array([front[0], front[1], up[2]])
            legs = ((start, up, CARRY_SPEED), (up, above_front, CARRY_SPEED), (above_front, front, CARRY_SPEED))
            legs += (
                (front, goal + [0.0, 0.0, approach[2]], SLIDE_SPEED),
                (goal + [0.0, 0.0, approach[2]], goal, SLIDE_SPEED),
            )
            path = [p for a, b, v in legs for p in line(a, b, v, self.dt)]
        for p in path:
            if view.robot_status.startswith("taking the"):
                break  # the robot has taken it from the hand: let go
            yield [Drag(tuple(p), upright)]
        else:
            yield from self._wait(0.3)
        yield [Release()]
        yield from self._wait(0.5)

    def _guide(self, view: PersonView, tcp_goal, quat, watch: str | None = None) -> Iterator[list[HumanInput]]:
        """Move the held wrist so that the TCP reaches `tcp_goal` with the gripper at `quat`; when
        `watch` names an object (the can being carried), the final nudges bring that object there."""
        # holding only a point, the gripper points where it points
        axis = view.body_axes(WRIST)[:, 2] if quat is None else _axis(quat)
        goal = np.asarray(tcp_goal, dtype=float) - axis * TOOL
        start = view.body_position(WRIST)
        n = max(2, int(np.linalg.norm(goal - start) / (self.hand_speed * self.dt)))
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
        # the TCP a little past the can's centre, so the can sits between the fingers, not at their tips
        yield from self._guide(view, np.array([PICKUP[0], PICKUP[1], CAN_GRASP_Z]) + _axis(down) * GRASP_DEPTH, down)
        yield from self._wait(1.0)  # the grasp reflex closes the gripper on the can
        yield from self._carry_to_box(can, box, view)

    def _carry_to_box(
        self, can: str, box: str, view: PersonView, show_way_back: bool = True
    ) -> Iterator[list[HumanInput]]:
        """Guide the held wrist over `box`, press the button, show the card once the can is in, then
        show the way back to rest (demonstrations) or let go there (corrections: "only the part of the
        movement to the box was shown", 002 §IV; the robot finds its way back)."""
        here = view.body_position(WRIST)  # the hand, closed around the wrist, sets its orientation
        yield from self._guide(view, (here[0] + 0.05, here[1], ABOVE_BOX_Z), gripper_quat(_yaw(here[:2])))
        bx, by = BOXES[box]
        yield from self._guide(view, (bx, by, ABOVE_BOX_Z), gripper_quat(_yaw((bx, by))))
        yield [Press("gripper")]
        yield from self._wait(0.8)
        yield from self._reward_if_in(can, box, view, timeout=2.0)
        if not show_way_back:
            yield [Release()]
            return
        # "The robot then waits until the teacher demonstrates how to move from the box to its initial
        # position" (002 §III): the teacher shows the way back to rest, which closes the loop.
        # The way back is a plain up-and-over movement: straight to rest.
        yield from self._guide(view, REST_TCP, gripper_quat(0.0, 0.0))
        yield [Release()]

    def _teach(self, can: str, box: str, view: PersonView) -> Iterator[list[HumanInput]]:
        """Reward a drop in `box`; when the robot carries the can towards another box, take the arm
        mid-way (once it has swung HEADING m towards that box), guide it over `box` and press the
        button: a correction, rewarded once the can has dropped in `box` (002 §III, the reversal)."""
        lifted_at = None
        for _ in range(int(30.0 / self.dt)):
            pos = view.object_position(can)
            carrying = view.robot_status.startswith("taking the")
            if carrying and pos[2] > CAN_GRASP_Z + 0.03 and self._heading_elsewhere(pos, box):
                self.corrections += 1
                self._episode["corrected"] = True
                yield from self._take_moving_arm(view)
                yield from self._carry_to_box(can, box, view, show_way_back=False)
                return
            if pos[2] > CAN_GRASP_Z + 0.08 and lifted_at is None:
                lifted_at = view.time
            if self._in_box(pos, box):
                yield from self._reward_if_in(can, box, view, timeout=1.0)
                return
            yield from self._help_if_waiting(can, view)
            if lifted_at is not None and pos[2] < 0.84 and not self._over_any_box(pos):
                return  # dropped elsewhere: no card
            yield []

    def _heading_elsewhere(self, pos: np.ndarray, box: str) -> bool:
        """The can has left the pick-up place sideways towards a box other than `box`."""
        return any(name != box and np.sign(by) * (pos[1] - PICKUP[1]) > self.heading for name, (_, by) in BOXES.items())

    def _help_if_waiting(self, can: str, view: PersonView) -> Iterator[list[HumanInput]]:
        """The robot has stopped by the can with its gripper open: push the can into the gripper, as a
        person would (a can set down a few millimetres off where it stood in the demonstration lies just
        beyond the IR's reach, or the reflex's, from the pose the robot learned), and let go once it
        takes it."""
        pos, wrist = view.object_position(can), view.body_position(WRIST)
        by_can = np.linalg.norm(pos[:2] - PICKUP) < 0.03 and pos[2] < CAN_REST_Z + 0.01
        open_by_can = by_can and not view.robot_status.startswith(("taking the", "following"))
        still = self._still_at is not None and np.linalg.norm(wrist - self._still_at[1]) < 0.002
        if not (open_by_can and still):
            self._still_at = (view.time, wrist) if open_by_can else None
            return
        if view.time - self._still_at[0] < WAIT_BEFORE_HELP:
            return
        self._still_at = None
        self.helps += 1
        tcp = view.body_position(WRIST) + view.body_axes(WRIST)[:, 2] * TOOL
        goal = np.array([tcp[0], tcp[1], pos[2] + SLIDE_HEIGHT])
        yield [Grab(can, tuple(pos), tuple(pos), (1.0, 0.0, 0.0, 0.0))]
        for p in line(pos + [0.0, 0.0, SLIDE_HEIGHT], goal, SLIDE_SPEED / 2, self.dt):
            if view.robot_status.startswith("taking the"):
                break
            yield [Drag(tuple(p), (1.0, 0.0, 0.0, 0.0))]
        yield [Release()]

    def _take_moving_arm(self, view: PersonView) -> Iterator[list[HumanInput]]:
        """Take the wrist by the point, move with it while bringing it to a stop, then close the hand
        around it (hold its orientation as it now is)."""
        p = view.body_position(WRIST)
        yield [Grab(WRIST, tuple(p), tuple(p))]
        for _ in range(int(0.3 / self.dt)):
            yield [Drag(tuple(view.body_position(WRIST)))]
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, view.body_axes(WRIST).flatten())
        yield [Drag(tuple(view.body_position(WRIST)), tuple(float(v) for v in q))]

    def _reward_if_in(self, can: str, box: str, view: PersonView, timeout: float) -> Iterator[list[HumanInput]]:
        for _ in range(int(timeout / self.dt)):
            if self._in_box(view.object_position(can), box):
                self.rewards += 1
                self._episode["rewarded"] = True
                yield [ShowCard("white")]
                yield from self._wait(self.card_seconds)
                yield [HideCard()]
                return
            yield []

    @staticmethod
    def _in_box(pos: np.ndarray, box: str) -> bool:
        bx, by = BOXES[box]
        return abs(pos[0] - bx) < 0.07 and abs(pos[1] - by) < 0.07 and pos[2] < 0.84

    @staticmethod
    def _near_box(pos: np.ndarray, box: str) -> bool:
        bx, by = BOXES[box]
        return abs(pos[0] - bx) < 0.09 and abs(pos[1] - by) < 0.09

    @staticmethod
    def _over_any_box(pos: np.ndarray) -> bool:
        return any(abs(pos[0] - bx) < 0.09 and abs(pos[1] - by) < 0.09 for bx, by in BOXES.values())

    def _wait(self, seconds: float) -> Iterator[list[HumanInput]]:
        for _ in range(int(seconds / self.dt)):
            yield []
