"""Seed 002's cognitive-map learner in a closed loop: a small stand-in world (demonstration,
reproduction, persistence, test episodes), then seed 002's experiment in the MuJoCo world."""

import dataclasses
import json
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pytest

from learning.cognitive_map.graph import KATANA_ARM_RANGES, CognitiveMapError
from learning.cognitive_map.learner import CognitiveMapLearner
from learning.cognitive_map.motor_control import REST_POSE
from learning.learner import EpisodeInfo
from sim.inputs import HideCard, Press, ShowCard

# -- the learner in a closed loop ------------------------------------------------------------------
REST = np.array(REST_POSE)
PICKUP = np.array([0.0, 0.75, -1.2, -1.0, 0.0])
BOX1 = np.array([1.3, 1.2, -1.4, -1.2, 0.0])


def _image(kind: str) -> np.ndarray:
    img = np.empty((60, 80, 3), np.uint8)
    img[:] = (125, 90, 60)
    if kind in ("red", "green"):
        img[23:36, 37:43] = (204, 20, 15) if kind == "red" else (25, 166, 38)
    elif kind == "card":
        img[6:54, 8:72] = 255
    return img


IMAGES = {k: _image(k) for k in ("empty", "red", "green", "card")}


@dataclass
class Frame:
    time: float
    joint_pos: dict
    ir_range: dict
    finger_force: dict
    buttons: dict
    held: tuple
    images: dict
    image_time: float | None
    joint_vel: dict = field(default_factory=dict)
    fingertip_force: dict = field(default_factory=dict)
    ir_reflectance: dict = field(default_factory=dict)


class MiniWorld:
    """A kinematic stand-in for the Katana scene: servos, a can, the IR, the pads, the button, the camera."""

    def __init__(self):
        self.t, self.arm, self.gripper = 0.0, REST.copy(), 0.30
        self.can, self.colour, self.card, self.held, self.button_until = None, "red", False, False, -1.0

    def frame(self) -> Frame:
        d = np.max(np.abs(self.arm - PICKUP))
        ir = 0.02 if self.can == "hand" else (0.03 if d <= 0.03 else 0.09 if d <= 0.15 else -1.0)
        ir = ir if self.can in ("hand", "pickup") else -1.0
        grip = 4.0 if self.can == "hand" and self.gripper <= -0.07 else 0.0
        view = "card" if self.card else self.colour if self.can == "pickup" else "empty"
        return Frame(
            time=round(self.t, 6),
            joint_pos={"arm": self.arm.copy(), "gripper": np.array([self.gripper])},
            ir_range={"centre": ir},
            finger_force={k: grip / 4 for k in ("left_front", "left_rear", "right_front", "right_rear")},
            buttons={"gripper": self.t < self.button_until},
            held=("arm",) if self.held else (),
            images={"pickup_camera": IMAGES[view]},
            image_time=np.floor(self.t * 10 + 1e-9) / 10,
        )

    def step(self, command, hand_target=None) -> None:
        goal = hand_target if self.held else command["arm"]
        self.arm = self.arm + np.clip(goal - self.arm, -0.01, 0.01)
        floor = -0.08 if self.can in ("hand", "pickup") and self.frame().ir_range["centre"] == 0.03 else -0.44
        self.gripper = float(np.clip(command["gripper"][0], self.gripper - 0.03, self.gripper + 0.03).clip(floor, 0.30))
        if self.can == "pickup" and self.gripper <= -0.07 and np.max(np.abs(self.arm - PICKUP)) <= 0.03:
            self.can = "hand"
        if self.can == "hand" and self.gripper > 0.0:
            self.can = "box1" if np.max(np.abs(self.arm - BOX1)) < 0.1 else "table"
        self.t += 0.01


def run(world, learner, seconds, hand_target=None, log=None, until=None):
    for _ in range(round(seconds / 0.01)):
        step = learner.act(world.frame())
        if log is not None:
            log.append(step)
        world.step(step.command, hand_target)
        learner.update(world.frame())
        if until is not None and until(world, step):
            return True
    return False


def demonstrate(world, learner, log):
    world.can = "pickup"
    run(world, learner, 0.3, log=log)  # the robot sees the red can
    world.held = True
    run(world, learner, 1.5, PICKUP, log)  # the person brings the gripper to the can: the reflex grasps it
    run(world, learner, 1.6, BOX1, log)  # … and above box 1
    world.button_until = world.t + 0.3
    run(world, learner, 0.5, BOX1, log)  # the button opens the gripper: the can drops
    world.held = False
    world.card = True
    run(world, learner, 1.0, log=log)  # the white card
    world.card = False


def test_learner_reproduces_a_demonstrated_pick_and_place():
    world, learner, log = MiniWorld(), CognitiveMapLearner(), []
    learner.begin_episode(EpisodeInfo("teach", 0, True), world.frame())
    demonstrate(world, learner, log)
    assert world.can == "box1"
    assert {"following your hand"} <= {s.status for s in log}
    events = [e["event"] for s in log if s.decision for e in s.decision["events"]]
    for name in ("goal_changed", "state_recruited", "transition_learned", "grasp_reflex", "button_open", "reward"):
        assert name in events
    assert max(learner.map_.goal_weights_["red"]) > 0.4  # 0.8 (1 − e^−α t) after about a second of card
    # no plan yet from above the box: the stress brings the arm to rest, which closes the loop, then the
    # map plans the way to the pick-up place, where it waits for a can
    assert run(
        world,
        learner,
        20.0,
        log=log,
        until=lambda w, s: s.status == "waiting for a can" and s.command["arm"] is not None,
    )
    statuses = [s.status for s in log]
    assert "returning to rest" in statuses and "going to the pick-up place" in statuses
    assert np.max(np.abs(world.arm - PICKUP)) < 0.2
    world.can = "pickup"
    assert run(world, learner, 20.0, log=log, until=lambda w, s: w.can == "box1")  # grasp, carry, drop
    statuses = [s.status for s in log]
    assert "taking the red can to its box" in statuses and "dropping the can" in statuses
    decisions = [s.decision for s in log if s.decision]
    json.dumps(decisions)
    selected = [d for d in decisions if any(e["event"] == "transition_selected" for e in d["events"])]
    assert selected and all(d["selected"] in d["potentials"] for d in selected if d["selected"])
    assert all(s.done is None for s in log)


def test_state_dict_through_json_gives_a_learner_that_behaves_identically():
    world, learner, log = MiniWorld(), CognitiveMapLearner(), []
    learner.begin_episode(EpisodeInfo("teach", 0, True), world.frame())
    demonstrate(world, learner, log)
    run(world, learner, 2.0)
    state = json.loads(json.dumps(learner.state_dict()))
    twin = CognitiveMapLearner()
    twin.load_state_dict(state)
    assert json.dumps(twin.state_dict()) == json.dumps(learner.state_dict())
    for _ in range(800):  # the stress return to rest and the planned way to the pick-up place
        frame = world.frame()
        a, b = learner.act(frame), twin.act(frame)
        assert a.status == b.status and a.decision == b.decision
        np.testing.assert_array_equal(a.command["arm"], b.command["arm"])
        np.testing.assert_array_equal(a.command["gripper"], b.command["gripper"])
        world.step(a.command)
        learner.update(world.frame())
        twin.update(world.frame())
    assert learner.state_dict() == twin.state_dict()
    with pytest.raises(CognitiveMapError, match="version"):
        twin.load_state_dict({**state, "version": 0})


def test_test_episodes_act_but_learn_nothing():
    world, learner = MiniWorld(), CognitiveMapLearner()
    learner.begin_episode(EpisodeInfo("teach", 0, True), world.frame())
    demonstrate(world, learner, [])
    before = json.dumps(learner.map_.state_dict()["prototypes"]), list(learner.map_.transitions_)
    weights = {g: w.copy() for g, w in learner.map_.goal_weights_.items()}
    learner.begin_episode(EpisodeInfo("test", 0, False), world.frame())
    world.held = True
    run(world, learner, 1.0, BOX1 + 0.5)  # somewhere never shown
    world.held, world.card = False, True
    run(world, learner, 1.0)
    assert (json.dumps(learner.map_.state_dict()["prototypes"]), learner.map_.transitions_) == before
    for g, w in weights.items():
        np.testing.assert_array_equal(learner.map_.goal_weights_[g], w)


def test_a_green_can_has_no_plan_after_a_red_demonstration():
    world, learner, log = MiniWorld(), CognitiveMapLearner(), []
    learner.begin_episode(EpisodeInfo("teach", 0, True), world.frame())
    demonstrate(world, learner, log)
    world.can, world.colour = "pickup", "green"
    run(world, learner, 1.0, log=log)
    assert learner.map_.active_goal == "green" and learner.selected_ is None
    assert log[-1].status.startswith("holding still: no plan for the green can")


# -- seed 002's experiment in the MuJoCo world -----------------------------------------------------
# The teacher's hand is stood in for by joint commands along IK configurations while the frames say the
# arm is held; the grasp, IR, pads, falling cans, camera and card are the simulator's.
def tool_ik(world, target, q0, iterations=300):
    """Joint angles (j5 = 0) that put the Katana's tool point at `target` [m]: damped least squares."""
    m, data = world.model, mujoco.MjData(world.model)
    group, site = world.index.groups["arm"], m.site("katana_tcp").id
    lo, hi = np.array(KATANA_ARM_RANGES).T + [[0.01], [-0.01]]
    q, jac = np.array(q0, float), np.zeros((3, m.nv))
    for _ in range(iterations):
        data.qpos[group.qpos] = q
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        err = target - data.site_xpos[site]
        mujoco.mj_jacSite(m, data, jac, None, site)
        J = jac[:, group.qvel[:4]]
        q[:4] = np.clip(q[:4] + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err), lo[:4], hi[:4])
    assert np.linalg.norm(err) < 1e-3, f"IK missed {target} by {np.linalg.norm(err):.4f} m"
    return q, data.site_xmat[site].reshape(3, 3)[:, 2].copy()


def teaching_poses(world):
    """Above the pick-up place, at the can, 2.5 cm further in along the tool (IR ≤ 6 cm), lifted, above
    box 1 and above box 2."""
    from sim.scenarios import BOX1_XY, BOX2_XY, CAN_HALF_HEIGHT, KATANA_TABLE_TOP, PICKUP_XY

    can = np.array([*PICKUP_XY, KATANA_TABLE_TOP + CAN_HALF_HEIGHT])
    above, _ = tool_ik(world, can + [0, 0, 0.12], (0.0, 1.0, -1.0, -1.5, 0.0))
    at_can, axis = tool_ik(world, can, above)
    grasp, _ = tool_ik(world, can + 0.025 * axis, at_can)
    lift, _ = tool_ik(world, can + [0, 0, 0.2], grasp)
    box1, _ = tool_ik(world, np.array([*BOX1_XY, can[2] + 0.2]), lift)
    box2, _ = tool_ik(world, np.array([*BOX2_XY, can[2] + 0.2]), lift)
    return above, at_can, grasp, lift, box1, box2


class Teacher:
    def __init__(self, world, learner):
        from sim.scenarios import BOX1_XY, BOX2_XY, KATANA_TABLE_TOP, PICKUP_XY

        self.world, self.learner, self.held, self.inputs = world, learner, False, []
        self.boxes, self.top, self.pickup = {"box1": BOX1_XY, "box2": BOX2_XY}, KATANA_TABLE_TOP, PICKUP_XY
        self.obs = world.reset("katana_pick_place", 0)  # the cans in storage, the arm straight up
        learner.begin_episode(EpisodeInfo("teach", 0, True), self.obs)

    def _frame(self):
        return dataclasses.replace(self.obs, held=("arm",)) if self.held else self.obs

    def tick(self, arm=None):
        step = self.learner.act(self._frame())
        command = dict(step.command) if arm is None else {**step.command, "arm": np.asarray(arm, float)}
        self.obs, self.inputs = self.world.step(command, self.inputs), []
        self.learner.update(self._frame())
        return step

    def guide(self, q, speed=0.8):
        """Move the held arm to q at `speed` [rad/s] on the joint furthest to go, then hold a moment."""
        q0, q = self.obs.joint_pos["arm"].copy(), np.asarray(q, float)
        n = int(np.ceil(np.max(np.abs(q - q0)) / (speed * 0.01)))
        for i in range(1, n + 1):
            self.tick(q0 + (q - q0) * i / n)
        for _ in range(30):
            self.tick(q)

    def drop_with_button(self, q):
        self.inputs = [Press("gripper")]
        for _ in range(60):
            self.tick(q)

    def card(self):
        self.inputs = [ShowCard("white")]
        for _ in range(100):
            self.tick()
        self.inputs = [HideCard()]

    def can_box(self):
        p = self.world.ground_truth().object_pos["red_can"]
        return next((b for b, xy in self.boxes.items() if max(abs(p[:2] - xy)) < 0.07 and p[2] < self.top + 0.12), None)

    def new_can(self):  # a person sets a new red can on the pick-up place
        adr = self.world.index.free_qpos["red_can"]
        self.world.data.qpos[adr : adr + 7] = (*self.pickup, self.top + 0.051, 1.0, 0.0, 0.0, 0.0)
        self.world.data.qvel[:] = 0.0
        mujoco.mj_forward(self.world.model, self.world.data)

    def until(self, condition, seconds):
        return any(condition(self.tick()) for _ in range(round(seconds / 0.01)))

    def cycle(self, correct_to_box2: bool, reward: bool = True):
        """The robot goes to the pick-up place and waits; a new can; it grasps and carries it; the teacher
        either lets it drop the can or takes the arm to box 2 and presses the button; then the card."""
        assert self.until(lambda s: s.status == "waiting for a can", 30.0)
        self.new_can()
        assert self.until(lambda s: s.status.startswith("taking the red can"), 10.0)
        if correct_to_box2:
            self.until(lambda s: False, 0.2)
            self.held = True
            self.guide(self.above_box2)
            self.drop_with_button(self.above_box2)
            self.held = False
        else:
            assert self.until(lambda s: self.can_box() is not None, 10.0)
            self.until(lambda s: False, 0.3)
        where = self.can_box()
        if reward:
            self.card()
        return where


@pytest.mark.slow
def test_seed_experiment_in_the_simulator(camera_world):
    """002 secs. III–IV and Fig. 5: one demonstration (red can → box 1) and two rewarded reproductions, then
    one correction to box 2 is not enough (an unrewarded test still drops in box 1), two are."""
    learner = CognitiveMapLearner()
    t = Teacher(camera_world, learner)
    above, at_can, grasp, lift, above_box1, above_box2 = teaching_poses(camera_world)
    t.above_box2 = above_box2
    assert t.until(lambda s: s.status == "resting", 10.0)  # from straight up, the stress takes the arm to rest
    t.new_can()
    t.until(lambda s: False, 0.3)  # the robot sees the red can
    assert learner.map_.active_goal == "red"
    t.held = True
    for q, speed in ((above, 0.8), (at_can, 0.3), (grasp, 0.1)):
        t.guide(q, speed)
    assert t.obs.finger_force and sum(t.obs.finger_force.values()) > 1.0  # the reflex closed on the can
    t.guide(lift)
    t.guide(above_box1)
    t.drop_with_button(above_box1)
    t.held = False
    assert t.can_box() == "box1"
    t.card()
    assert [t.cycle(False) for _ in range(2)] == ["box1", "box1"]  # stress → rest closes the loop; reproduced
    assert t.cycle(True) == "box2"  # first correction, rewarded
    assert t.cycle(False, reward=False) == "box1"  # box 1's transitions still have the higher potential
    assert t.cycle(True) == "box2"  # second correction
    assert [t.cycle(False) for _ in range(2)] == ["box2", "box2"]  # the reversal is learned
