"""ControlBasisLearner on a toy Dexter: kinematic joints, the ball drawn into two pinhole views through
the real head kinematics, fingertips that press when the hand closes around the ball."""

import json
from dataclasses import dataclass, field

import numpy as np
import pytest

from learning.control_basis.controllers import DEXTER_GROUPS, ControlBasisError
from learning.control_basis.learner import ACTIONS, ControlBasisConfig, ControlBasisLearner
from learning.control_basis.perception import PerceptionConfig, PinholeCamera, camera_pose
from learning.hidden_state import DecisionBoundary
from learning.kinematics import RobotKinematics
from learning.learner import EpisodeInfo, EpisodeOutcome, SensorFrame
from sim.robots import robot_mjcf

BALL_RADIUS, GREY, ORANGE = 0.0635, 90, (242, 115, 20)


@dataclass
class Frame:
    time: float
    joint_pos: dict
    joint_vel: dict
    fingertip_force: dict
    images: dict
    image_time: float | None
    ir_range: dict = field(default_factory=dict)
    ir_reflectance: dict = field(default_factory=dict)
    finger_force: dict = field(default_factory=dict)
    buttons: dict = field(default_factory=dict)
    held: tuple = ()


class ToyDexter:
    """Servos reach their targets at `speed` [rad/s]; images at 10 Hz; a hand whose grasp point is within
    5 cm of the ball stops closing at 1 rad and presses with 20 N/rad beyond it."""

    def __init__(self, kin, cameras, dt=0.01, speed=2.0, size=(160, 120)):
        self.kin, self.cameras, self.dt, self.speed, self.size = kin, cameras, dt, speed, size

    def reset(self, ball):
        self.t, self.ball = 0.0, None if ball is None else np.asarray(ball, float)
        self.q = {g: np.zeros(len(j)) for g, j in DEXTER_GROUPS.items()}
        self.q["head"] = np.zeros(2)  # as in sim: level, far from any view of the table it has learned
        self.target = {g: q.copy() for g, q in self.q.items()}
        self.images, self.image_time = self._render(), 0.0
        return self._frame(np.zeros(2))

    def _near(self, side):
        joints = dict(zip(DEXTER_GROUPS[f"{side}_arm"], self.q[f"{side}_arm"], strict=True))
        grasp = self.kin.position(f"{side}_hand_palm", joints, (0, 0, 0.12))
        return self.ball is not None and np.linalg.norm(grasp - self.ball) < 0.05

    def _render(self):
        W, H = self.size
        cam = PinholeCamera(W, H)
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        out = {}
        for name, offset in self.cameras.items():
            img = np.full((H, W, 3), GREY, np.uint8)
            if self.ball is not None:
                R, p = camera_pose(self.kin, self.q["head"], offset)
                pc = R.T @ (self.ball - p)
                if pc[2] > 0.1:
                    c, r = cam.project(pc), cam.focal * BALL_RADIUS / pc[2]
                    img[(u - c[0]) ** 2 + (v - c[1]) ** 2 <= r**2] = ORANGE
            out[name] = img
        return out

    def step(self, command):
        old_head = self.q["head"].copy()
        for g, target in command.items():
            self.target[g] = np.asarray(target, float)
            self.q[g] = self.q[g] + np.clip(self.target[g] - self.q[g], -self.speed * self.dt, self.speed * self.dt)
        forces = {}
        for side in ("left", "right"):
            hand = f"{side}_hand"
            if self._near(side):
                self.q[hand][1:] = np.minimum(self.q[hand][1:], 1.0)
            for i in (1, 2, 3):
                press = 20.0 * max(0.0, self.target[hand][i] - 1.0) if self._near(side) else 0.0
                forces[f"{hand}_f{i}"] = np.array([press, 0, 0, 0, 0, 0])
        self.t += self.dt
        if round(self.t / self.dt) % 10 == 0:
            self.images, self.image_time = self._render(), self.t
        return self._frame((self.q["head"] - old_head) / self.dt, forces)

    def _frame(self, head_vel, forces=None):
        vel = {g: np.zeros(len(q)) for g, q in self.q.items()}
        vel["head"] = head_vel
        return Frame(self.t, {g: q.copy() for g, q in self.q.items()}, vel, forces or {}, self.images, self.image_time)


@pytest.fixture(scope="module")
def kin(tmp_path_factory):
    path = tmp_path_factory.mktemp("dexter") / "dexter.xml"
    path.write_text(robot_mjcf("dexter"))
    return RobotKinematics(str(path))


def make(kin, seed=0):
    config = ControlBasisConfig(max_actions=5, max_action_steps=500)
    learner = ControlBasisLearner(kin, np.random.default_rng(seed), config)
    world = ToyDexter(kin, PerceptionConfig().cameras)
    search = learner.actions["search_track"]
    for head in search.grid:  # views of the empty table at the saccade targets
        world.reset(None)
        world.q["head"] = head
        world.images = world._render()
        learner.perception.learn_background(world._frame(np.zeros(2)))
    return learner, world


def run_episode(learner, world, ball, exploration, index=0, max_steps=4000):
    frame = world.reset(ball)
    learner.begin_episode(EpisodeInfo("test", index, exploration), frame)
    decisions = []
    for _ in range(max_steps):
        step = learner.act(frame)
        assert set(step.command) == set(DEXTER_GROUPS)
        assert all(step.command[g].shape == (len(j),) for g, j in DEXTER_GROUPS.items())
        if step.decision is not None:
            decisions.append(json.loads(json.dumps(step.decision, allow_nan=False)))  # JSON-ready
        if step.done is not None:
            learner.end_episode(step.done)
            return decisions, step.done
        frame = world.step(step.command)
        learner.update(frame)
    outcome = EpisodeOutcome("timeout", 0.0)
    learner.end_episode(outcome)
    return decisions, outcome


def test_a_greedy_learner_searches_reaches_and_grasps_the_ball(kin):
    learner, world = make(kin)
    assert isinstance(world.reset(None), SensorFrame)
    prefer = {("X", "X", "X"): "search_track", ("1", "X", "X"): "reach", ("1", "X", "1"): "grasp"}
    for s, a in prefer.items():
        learner.q.values(s)[ACTIONS.index(a)] = 1.0
    decisions, done = run_episode(learner, world, (0.8, 0.2, 0.8635), exploration=False)
    assert [d["action"] for d in decisions] == ["search_track", "reach", "grasp", None]
    assert [d["state"] for d in decisions] == [["X", "X", "X"], ["1", "X", "X"], ["1", "X", "1"], ["1", "1", "1"]]
    assert done.outcome == "grasped" and done.success
    assert [d["reward"] for d in decisions] == [None, pytest.approx(0.8), pytest.approx(-0.2), pytest.approx(0.8)]
    assert done.reward == pytest.approx(1.4)  # found (+1), touched (+1), three actions (−0.6)
    assert learner.actions["reach"].side == "left" and decisions[0]["classifier_version"] == 0
    assert set(decisions[0]["q"]) == set(ACTIONS)


def test_exploring_episodes_learn_and_the_state_round_trips_through_json(kin):
    learner, world = make(kin, seed=1)
    before = json.dumps(learner.state_dict())
    for i in range(2):
        decisions, done = run_episode(learner, world, (0.7, -0.25, 0.8635), exploration=True, index=i)
        assert decisions and decisions[-1]["action"] in (None, "stop") and done.outcome != "timeout"
    state = json.loads(json.dumps(learner.state_dict(), allow_nan=False))
    assert json.dumps(state) != before
    other, _ = make(kin, seed=2)
    other.load_state_dict(state)
    assert other.state_dict() == state
    with pytest.raises(ControlBasisError, match="version"):
        other.load_state_dict({**state, "version": 99})


def test_an_adopted_boundary_adds_its_monitor_to_the_state(kin):
    learner, world = make(kin)
    learner.q.values(("1", "X", "X"))[ACTIONS.index("reach")] = 2.0
    learner.add_monitor(DecisionBoundary("obj_x", 0, 1.1, True, 1.0, 10))
    assert learner.predicate_names[-1].startswith("g:obj_x<1.1") and len(learner.state()) == 4
    assert learner.q.values(("1", "X", "X", "0"))[ACTIONS.index("reach")] == 2.0
    learner.q.values(("X", "X", "X", "-"))[ACTIONS.index("search_track")] = 3.0
    learner.q.values(("1", "X", "X", "0"))[ACTIONS.index("stop")] = 3.0  # beyond reach: stop
    decisions, done = run_episode(learner, world, (1.4, 0.3, 0.8635), exploration=False)
    assert [(d["state"], d["action"]) for d in decisions] == [
        (["X", "X", "X", "-"], "search_track"),
        (["1", "X", "X", "0"], "stop"),
    ]
    assert done.outcome == "stopped" and not done.success and done.reward == pytest.approx(0.8)
    learner.discovery.boundaries[0] = DecisionBoundary("obj_x", 0, 1.09, True, 1.0, 20)  # a refinement
    learner._sync_monitors()
    assert learner.predicate_names[-1] == "g:obj_x<1.090" and len(next(iter(learner.q.q_))) == 4
    restored, _ = make(kin, seed=3)
    restored.load_state_dict(json.loads(json.dumps(learner.state_dict(), allow_nan=False)))
    assert restored.predicate_names == learner.predicate_names and restored.q.q_.keys() == learner.q.q_.keys()


def test_a_background_episode_looks_around_the_empty_table_and_keeps_its_views_as_trusted(kin):
    learner = ControlBasisLearner(kin, np.random.default_rng(0), ControlBasisConfig())
    world = ToyDexter(kin, PerceptionConfig().cameras)
    frame = world.reset(None)
    learner.begin_episode(EpisodeInfo("background", 0, False, {"background": True}), frame)
    for _ in range(10000):
        step = learner.act(frame)
        if step.done is not None:
            break
        frame = world.step(step.command)
    assert step.done.outcome == "background_learned" and step.done.data["views"] == len(learner.look_around.grid)
    assert len(learner.perception.background.trusted) == 2 * len(learner.look_around.grid)  # both cameras
    learner.end_episode(step.done)
    assert learner.q.q_ == {} and learner.discovery.history == {}  # no trial: nothing learned


def test_the_greedy_policy_reads_as_the_action_sequence_and_a_touch_rewards_once(kin):
    learner, world = make(kin)
    prefer = {("X", "X", "X"): "search_track", ("1", "X", "X"): "reach", ("1", "X", "1"): "grasp"}
    for s, a in prefer.items():
        learner.q.values(s)[ACTIONS.index(a)] = 1.0
    assert learner.greedy_policy() == ["search_track"]  # nothing known yet of what follows
    _, done = run_episode(learner, world, (0.8, -0.2, 0.8635), exploration=False)
    assert learner.greedy_policy() == ["search_track", "reach", "grasp"] == done.data["greedy_policy"]
    assert done.data["task_reward"] == pytest.approx(1.0 - 0.6) and done.reward == pytest.approx(1.4)


def test_the_protocol_config_is_read_strictly():
    from learning.control_basis.config import config_from_mapping
    from learning.learner_config import LearnerConfigError

    c = config_from_mapping({"alpha": 0.2, "perception": {"learn_background": False}})
    assert c.alpha == 0.2 and not c.perception.learn_background
    with pytest.raises(LearnerConfigError, match=r"learner\.config\.camera: unknown key"):  # the [world] says that
        config_from_mapping({"camera": {"width": 320}})
    with pytest.raises(LearnerConfigError, match=r"learner\.config\.alhpa: unknown key"):
        config_from_mapping({"alhpa": 0.2})
    with pytest.raises(LearnerConfigError, match=r"learner\.config\.perception\.treshold: unknown key"):
        config_from_mapping({"perception": {"treshold": 3}})
