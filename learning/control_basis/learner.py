"""ControlBasisLearner: seed 001's learner. Schemas as actions, predicate states, Q-learning, Algorithm 1.

Each control step: perceive, step the running actions, integrate their velocities into servo targets.
A decision is taken when the foreground action's predicate becomes absorbing (1 or -), or after
`max_action_steps`: the state is (p_search_track, p_grasp, p_reach, *monitors), the reward of the action
just ended is its intrinsic events plus the action cost, Q is backed up, and the next action is drawn
ε-greedily. Starting an action stops the running ones that share an effector; the others go on (the
head keeps tracking while the arm reaches), and their predicates stay live. The episode ends when GRASP
reaches its goal, on STOP, or after `max_actions`. STOP (end the episode, cost 0) is our addition: 001
leaves the end of an episode implicit, and "not reaching" when the ball is out of reach needs it.
A touch (two fingertips pressing) rewards once per episode, like a region seen for the first time; the
goal is GRASP's absorbing 1 (an enveloping grasp), which also labels the episode + for Algorithm 1.

Episodes whose params say `background = true` are no trials: the head looks around the empty table for
the background model (control_basis_background) and the episode ends.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.control_basis.background import LookAround, LookAroundConfig
from learning.control_basis.controllers import (
    ABSORBING,
    DEXTER_GROUPS,
    ControlBasisError,
    StepContext,
    integrate,
    joint_limits,
)
from learning.control_basis.perception import FEATURE_NAMES, Perception, PerceptionConfig
from learning.control_basis.schemas import Grasp, Reach, SearchTrack, object_side
from learning.hidden_state import DecisionBoundary, HiddenStateDiscovery
from learning.learner import EpisodeInfo, EpisodeOutcome, LearnerStep, SensorFrame
from learning.q_learning import IntrinsicReward, QLearner

STATE_VERSION = 2
ACTIONS = ("search_track", "reach", "grasp", "stop")
PREDICATES = ("search_track", "grasp", "reach")  # 001's S = (p_st, p_g, p_4)
STATUS = {"search_track": "looking for the ball", "reach": "reaching for the ball", "grasp": "grasping"}
GOAL = "goal"  # the successor of the action that ended an episode in its goal, in the successor model


@dataclass(frozen=True)
class ControlBasisConfig:
    alpha: float = 0.3
    gamma: float = 0.9
    epsilon: float = 0.1  # 001; a phase's `epsilon` param overrides it for its episodes
    q_initial: float = 0.2  # untried actions look a little better than stopping (0): systematic exploration
    split_floor: float | None = 0.0  # a refined state's copied values below this are raised to it (STOP's 0)
    reward: IntrinsicReward = field(default_factory=IntrinsicReward)
    dt: float = 0.01  # control step [s]
    max_actions: int = 8
    max_action_steps: int = 800  # an action still running after this many steps forces a decision
    entropy_threshold: float = 0.75  # [bits]: above the grasp's own failure rate within reach (~5 %)
    min_visits: int = 6
    window: int = 12  # recent outcomes per state×action pair for the entropy
    samples_needed: int = 10  # 001 used the ten episodes 35-45
    max_samples: int = 40
    min_accuracy: float = 0.85
    min_per_class: int = 5  # a grasp fails now and then within reach: a boundary needs more than 3 failures
    min_new: int = 3  # trials after the trigger (Algorithm 1 step 3) before D is first fitted
    svm_c: float = 10.0
    reach_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # grasp point relative to the object [m]
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    look_around: LookAroundConfig = field(default_factory=LookAroundConfig)


class ControlBasisLearner:
    name = "control_basis"

    def __init__(self, kinematics: Any, rng: np.random.Generator, config: ControlBasisConfig | None = None):
        self.config = c = config or ControlBasisConfig()
        self.kinematics, self.rng = kinematics, rng
        self.perception = Perception(kinematics, c.perception)
        self.actions = {
            "search_track": SearchTrack(dt=c.dt),
            "reach": Reach(kinematics, offset=c.reach_offset, dt=c.dt),
            "grasp": Grasp(dt=c.dt),
        }
        self.q = QLearner(ACTIONS, c.alpha, c.gamma, c.epsilon, c.q_initial, known={"stop": 0.0})
        self.discovery = HiddenStateDiscovery(
            FEATURE_NAMES,
            c.entropy_threshold,
            c.min_visits,
            c.samples_needed,
            c.max_samples,
            c.min_accuracy,
            c.window,
            C=c.svm_c,
            min_per_class=c.min_per_class,
            min_new=c.min_new,
        )
        self.monitors: list = []
        self.successors: dict[tuple[tuple[str, ...], str], Counter] = {}  # what each pair led to, ever
        self.look_around = LookAround(c.look_around)
        self._limits = {
            g: joint_limits(kinematics, j)
            if kinematics is not None
            else (np.full(len(j), -np.inf), np.full(len(j), np.inf))
            for g, j in DEXTER_GROUPS.items()
        }
        self._info: EpisodeInfo | None = None

    # -- state --------------------------------------------------------------------------------------
    @property
    def predicate_names(self) -> tuple[str, ...]:
        return (*PREDICATES, *(m.name for m in self.monitors))

    def state(self) -> tuple[str, ...]:
        return (*(str(self.actions[n].predicate) for n in PREDICATES), *(str(m.predicate) for m in self.monitors))

    def initial_state(self) -> tuple[str, ...]:
        """The state an episode starts in: nothing running, no monitor has its feature yet."""
        return (*("X" for _ in PREDICATES), *("-" for _ in self.monitors))

    def add_monitor(self, boundary: DecisionBoundary) -> None:
        """Algorithm 1 step 4: the monitor for g joins the state; Q's states are refined by it."""
        if boundary not in self.discovery.boundaries:
            self.discovery.boundaries.append(boundary)
        self._sync_monitors()

    def _sync_monitors(self) -> None:
        """One monitor per boundary of the discovery; a new one splits Q's states, a refined one does not."""
        added = len(self.discovery.boundaries) - len(self.monitors)
        self.monitors = [b.monitor() for b in self.discovery.boundaries]
        for _ in range(added):
            self.q.add_predicate(floor=self.config.split_floor)
        if added:
            self.successors = {}  # the states it knew are refined: what follows what is learned anew

    def greedy_policy(self, start: tuple[str, ...] | None = None, max_len: int = 6) -> list[str]:
        """π* as an action sequence: greedy actions from `start` along each pair's most frequent successor,
        until STOP, the goal, or a pair never tried."""
        s, out = tuple(start or self.initial_state()), []
        for _ in range(max_len):
            a = self.q.greedy(s)
            if a == "stop":
                break
            out.append(a)
            seen = self.successors.get((s, a))
            if not seen:
                break
            s = seen.most_common(1)[0][0]
            if s == GOAL:
                break
        return out

    # -- the Learner interface ------------------------------------------------------------------------
    def begin_episode(self, info: EpisodeInfo, frame: SensorFrame) -> None:
        self._info, self._learn = info, info.exploration
        self._background = bool(info.params.get("background", False))
        self.q.epsilon = float(info.params.get("epsilon", self.config.epsilon))
        self.perception.begin_episode()
        for a in self.actions.values():
            a.stop()
        self._hold = {g: np.asarray(q, float).copy() for g, q in frame.joint_pos.items() if g in DEXTER_GROUPS}
        self._foreground, self._prev, self._steps = None, None, 0
        self._pending, self._episode_reward, self._task_reward, self._n_actions = 0.0, 0.0, 0.0, 0
        self._goal, self._closed, self._side, self._touched = False, False, None, False
        self._trace: list[dict[str, Any]] = []
        if self._background:
            self.look_around.start(frame)

    def act(self, frame: SensorFrame) -> LearnerStep:
        if self._info is None:
            raise ControlBasisError("act() before begin_episode()")
        if self._closed:
            return LearnerStep(self._command(), status="done")
        if self._background:
            return self._look(frame)
        c = self.config
        percept = self.perception.perceive(frame)
        ctx = StepContext(frame, percept, c.dt, self._side)
        touch = min(percept.tactile_events, 0 if self._touched else 1)  # a touch rewards once per episode
        self._touched |= touch > 0
        events = c.reward.events(percept.new_regions, touch)
        self._pending += events
        self._episode_reward += events
        self._task_reward += c.reward.events(0, touch)
        velocities: dict[str, np.ndarray] = {}
        for a in self.actions.values():
            if a.predicate is not a.predicate.NOT_RUNNING or a.name == self._foreground:
                velocities.update(a.step(ctx))
        for m in self.monitors:
            m.observe(ctx)
        for g, dq in velocities.items():
            lo, hi = self._limits[g]
            self._hold[g] = integrate(self._hold[g], np.asarray(frame.joint_pos[g], float), dq, c.dt, lo, hi)
        self._steps += 1
        fg = self.actions.get(self._foreground)
        if fg is not None and fg.predicate not in ABSORBING and self._steps < c.max_action_steps:
            return LearnerStep(self._command(), status=STATUS[fg.name])
        return self._decide(ctx, fg)

    def _look(self, frame: SensorFrame) -> LearnerStep:
        head = self.look_around.step(frame, self.perception)
        if head is not None:
            self._hold["head"] = np.asarray(head, float).copy()
            return LearnerStep(self._command(), status="looking at the empty table")
        self._closed = True
        views = self.look_around.views
        done = EpisodeOutcome("background_learned", 0.0, None, {"views": views})
        return LearnerStep(self._command(), decision={"background_views": views}, done=done, status="done")

    def _decide(self, ctx: StepContext, fg) -> LearnerStep:
        c, s = self.config, self.state()
        reward = None
        if self._prev is not None:
            reward = self._pending + c.reward.action_cost
            self._episode_reward += c.reward.action_cost
            self._task_reward += c.reward.action_cost
        self._pending = 0.0  # events before the first action are no action's doing
        if fg is not None and fg.name == "grasp" and fg.predicate is fg.predicate.CONVERGED:
            self._goal = True
            return self._finish(s, reward, "grasped", ctx)
        if self._n_actions >= c.max_actions:
            return self._finish(s, reward, "action_budget", ctx)
        if self._prev is not None:
            self._record(*self._prev, s)
            if self._learn:
                self.q.update(*self._prev, reward, s)
        action, explored = self.q.choose(s, self.rng, explore=self._learn)
        decision = self._decision(s, action, reward, explored)
        self._trace.append({"state": list(s), "action": action, "explored": explored})
        if self._learn:
            self.discovery.decision(s, action, ctx.percept.features)
        if action == "stop":
            if self._learn:
                self.q.update(s, "stop", 0.0, terminal=True)
            self._prev = None
            return self._finish(s, None, "stopped", ctx, decision)
        new = self.actions[action]
        if self._side is None and action in ("reach", "grasp") and ctx.percept.object_position is not None:
            self._side = ctx.side = object_side(ctx)  # the arm by the object's side, kept for the episode
        new.stop()
        preset = new.start(ctx, self.rng)
        for other in self.actions.values():  # effectors are known once started (the arm by the object's side)
            if other is not new and (set(other.effectors) & set(new.effectors) or other.name in new.preempts):
                other.stop()
        self._hold.update({g: np.asarray(v, float).copy() for g, v in preset.items()})
        self._foreground, self._prev, self._steps = action, (s, action), 0
        self._n_actions += 1
        return LearnerStep(self._command(), decision=decision, status=STATUS[action])

    def _record(self, s, a, s2, goal: bool = False) -> None:
        """The successor model (for π* as a sequence) and, while learning, Algorithm 1's transitions."""
        self.successors.setdefault((tuple(s), a), Counter())[GOAL if goal else tuple(s2)] += 1
        if self._learn:
            self.discovery.observe(s, a, s2)

    def _finish(self, s, reward, outcome: str, ctx: StepContext, decision=None) -> LearnerStep:
        if self._prev is not None:
            self._record(*self._prev, s, self._goal)
            if self._learn:
                self.q.update(*self._prev, reward, s, terminal=True)
        self._prev, self._closed = None, True
        decision = decision or self._decision(s, None, reward, False)
        done = EpisodeOutcome(outcome, self._episode_reward, self._goal, self._episode_data(s, ctx))
        return LearnerStep(self._command(), decision=decision, done=done, status=outcome)

    def _episode_data(self, s, ctx: StepContext) -> dict[str, Any]:
        pos = ctx.percept.object_position
        F = dict(zip(FEATURE_NAMES, ctx.percept.features, strict=True))
        return {
            "state": list(s),
            "predicates": list(self.predicate_names),
            "actions": [t["action"] for t in self._trace],
            "explored": [t["explored"] for t in self._trace],
            "task_reward": round(self._task_reward, 6),
            "object_position": None if pos is None else [round(float(v), 4) for v in pos],
            "other_area": float(F["other_area"]),
            "greedy_policy": self.greedy_policy(),
            "classifier_version": self.discovery.version,
            "boundaries": [
                {"feature": b.feature, "threshold": b.threshold, "positive_below": b.positive_below}
                for b in self.discovery.boundaries
            ],
        }

    def _decision(self, s, action, reward, explored) -> dict[str, Any]:
        return {
            "state": list(s),
            "predicates": list(self.predicate_names),
            "action": action,
            "explored": explored,
            "reward": reward,
            "q": self.q.value_dict(s),
            "classifier_version": self.discovery.version,
            "discovery": self.discovery.phase,
            "controllers": {n: a.controller_predicates() for n, a in self.actions.items()},
        }

    def _command(self) -> dict[str, np.ndarray]:
        return {g: q.copy() for g, q in self._hold.items()}

    def update(self, frame: SensorFrame) -> None:
        """Nothing to do between steps: the next act() perceives this frame."""

    def end_episode(self, outcome: EpisodeOutcome) -> None:
        if not self._closed and self._prev is not None and self._learn:  # ended by the session (a timeout)
            self.q.update(*self._prev, self._pending + self.config.reward.action_cost, terminal=True)
        if self._learn and not self._background and self.discovery.end_episode(self._goal) is not None:
            self._sync_monitors()
        for a in self.actions.values():
            a.stop()
        self._closed, self._prev = True, None

    def summary(self) -> dict[str, Any]:
        """What it has learned so far, in a few JSON-ready numbers cheap enough for a status pushed several
        times a second: the actions of this episode, the hidden-state boundaries found, the states Q knows
        and the state-action pairs whose successors it has seen."""
        return {"actions": getattr(self, "_n_actions", 0), "boundaries": len(self.discovery.boundaries),
                "q_states": len(self.q.q_), "successor_pairs": len(self.successors)}  # fmt: skip

    # -- persistence ----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Q, Algorithm 1's state, the successor model and the saccade memory. The background model is
        not kept: it is perception state, rebuilt from views of the empty scene (a look-around episode)."""
        return {
            "version": STATE_VERSION,
            "q": self.q.state_dict(),
            "discovery": self.discovery.state_dict(),  # with the boundaries, one monitor each
            "successors": [
                [list(s), a, [[n if n == GOAL else list(n), k] for n, k in c.items()]]
                for (s, a), c in self.successors.items()
            ],
            "saccade_found": [float(v) for v in self.actions["search_track"].found_counts],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("version") != STATE_VERSION:
            raise ControlBasisError(f"state version {state.get('version')!r}; this learner reads {STATE_VERSION}")
        self.q.load_state_dict(state["q"])
        self.discovery.load_state_dict(state["discovery"])
        self.monitors = [b.monitor() for b in self.discovery.boundaries]
        self.successors = {
            (tuple(s), a): Counter({(n if n == GOAL else tuple(n)): k for n, k in c}) for s, a, c in state["successors"]
        }
        self.actions["search_track"].found_counts = np.array(state["saccade_found"], float)
