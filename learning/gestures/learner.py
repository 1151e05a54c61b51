"""GestureLearner: seed 000's Dexter, who repairs REACHGRAB by prospective learning and so learns to gaze
and to point at the object it wants (000 §IV-B, §V).

The program is REACHGRAB after SEARCH-TRACK: ST(obj) finds the object of interest (drawn at random by
the robot each round), RG(obj) reaches for it and grasps. A phase's `stage` param says what the robot
may do:

- `background`: the head looks around the empty scene (seed 001's look-around), once; later such
  episodes end at once.
- `arm_length`: no person; the program runs; a failure (RG ends in `-`) is retried with the other arm,
  then both arms (re-parameterisation); a trial is + when a hand touched the object. Once the trials
  hold both outcomes, the entropy decision tree finds f_j and g (`boundary_x_m`), back-tracking finds
  the earliest program state where f_j is observable (the object found: its position triangulated),
  and the sub-MDP for g: 0 -> 1 is made there. Later `arm_length` episodes end at once.
- `gaze` (head only) and `pointing` (head and arms): the program runs to the entry state; with g = 0
  the sub-MDP over {ST(human), ST(obj)} or {ST(human), ST(obj), RG(obj)} acts, its state the predicates
  of these actions and of the object monitor, until g: 0 -> 1 (success: the repaired program would now
  resume REACHGRAB) or `max_actions` (failure).
- `skeleton`: the learned gaze policy with ST(obj) swapped for RG(obj), no training (000 §V-B).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.control_basis.background import LookAround, LookAroundConfig
from learning.control_basis.controllers import (
    DEXTER_GROUPS,
    ControlBasisError,
    Predicate,
    StepContext,
    integrate,
    joint_limits,
)
from learning.gestures.actions import HUMAN_GRID, OBJECT_GRID, FeatureSearchTrack, ReachGrab, object_monitor
from learning.gestures.perception import FEATURES, GesturePerception, GesturePerceptionConfig
from learning.learner import EpisodeInfo, EpisodeOutcome, LearnerStep
from learning.prospective import ContextBoundary, Program, Reparameterisation, SubMDP, backtrack, find_context

STATE_VERSION = 1
LABELS = {"st_human": "ST(human)", "st_obj": "ST(obj)", "rg_obj": "RG(obj)"}
STAGE_ACTIONS = {"gaze": ("st_human", "st_obj"), "pointing": ("st_human", "st_obj", "rg_obj")}
STAGES = ("background", "arm_length", "gaze", "pointing", "skeleton")
# REACHGRAB over (p_st_obj, p_rg): find the object, reach and grasp; out of reach RG ends in "-".
START, FOUND, TOUCHED, FAILED = ("X", "X"), ("1", "X"), ("1", "1"), ("1", "-")
REACHGRAB = Program(
    "REACHGRAB",
    {START: "st_obj", FOUND: "rg_obj"},
    {(START, "st_obj"): FOUND, (FOUND, "rg_obj"): FAILED},
    START,
)


@dataclass(frozen=True)
class GestureConfig:
    alpha: float = 0.3
    gamma: float = 0.9
    epsilon: float = 0.1
    q_initial: float = 0.2  # untried actions look a little better: systematic exploration
    action_cost: float = -0.2
    goal_reward: float = 1.0
    lam: float = 0.6  # Q(λ) in the sub-MDP: the help that comes during a later look rewards the gesture too
    dt: float = 0.01
    max_actions: int = 8
    max_action_steps: int = 400
    look_s: float = 0.8  # ST(·) holds the feature centred this long before it counts as quiescent [s]
    reach_steps: int = 500  # a reach still short of the object after this long is at full stretch
    min_per_class: int = 3
    objects: tuple[str, ...] = ("red_block", "blue_cylinder", "yellow_ball", "green_box")
    # g as learned in an earlier session (feature, threshold [m], success below): a live session that
    # starts at the gestures, without its own arm-length trials. None: the robot learns it (arm_length).
    boundary: tuple[str, float, bool] | None = None
    perception: GesturePerceptionConfig = field(default_factory=GesturePerceptionConfig)
    look_around: LookAroundConfig = field(default_factory=LookAroundConfig)


def _labels(actions) -> list[str]:
    return [LABELS.get(a, a) for a in actions]


class GestureLearner:
    name = "prospective"

    def __init__(self, kinematics: Any, rng: np.random.Generator, config: GestureConfig | None = None):
        self.config = c = config or GestureConfig()
        self.kinematics, self.rng = kinematics, rng
        self.perception = GesturePerception(kinematics, c.perception)
        self.actions = {
            "st_human": FeatureSearchTrack("st_human", "human", dt=c.dt, dwell_s=c.look_s, **HUMAN_GRID),
            "st_obj": FeatureSearchTrack("st_obj", "object", dt=c.dt, dwell_s=c.look_s, **OBJECT_GRID),
            "rg_obj": ReachGrab(
                kinematics, c.dt, c.reach_steps, FeatureSearchTrack("rg_track", "object", dt=c.dt, **OBJECT_GRID)
            ),
        }
        self.reparameterisation = Reparameterisation()
        self.trials: list[tuple[list[float], bool]] = []  # (F at the entry state, touched)
        self.boundary: ContextBoundary | None = None
        self.entry: tuple[str, ...] | None = None
        if c.boundary is not None:
            feature, threshold, below = c.boundary
            if feature not in FEATURES:
                raise ControlBasisError(f"boundary feature {feature!r}; features: {list(FEATURES)}")
            self.boundary = ContextBoundary(feature, FEATURES.index(feature), float(threshold), bool(below),
                                            float("nan"), float("nan"), 0)  # fmt: skip
            self.entry = FOUND
        self.subs = {
            k: SubMDP(a, c.alpha, c.gamma, c.epsilon, c.q_initial, c.goal_reward, c.action_cost, c.lam)
            for k, a in STAGE_ACTIONS.items()
        }
        self.background_learned = False
        self.look_around = LookAround(c.look_around)
        free = {g: (np.full(len(j), -np.inf), np.full(len(j), np.inf)) for g, j in DEXTER_GROUPS.items()}
        self._limits = {
            g: joint_limits(kinematics, j) if kinematics is not None else free[g] for g, j in DEXTER_GROUPS.items()
        }
        self._info: EpisodeInfo | None = None

    # -- policies -------------------------------------------------------------------------------------
    def sub_state(self, stage: str) -> tuple[str, ...]:
        """The sub-MDP's state: the predicates of its own actions (X until it has started them: the
        program's ST(obj), which found the object, is the program's) and the object monitor."""
        names = STAGE_ACTIONS["pointing" if stage == "skeleton" else stage]
        m = "-" if self.monitor is None else str(self.monitor.predicate)
        return (*(str(self.actions[n].predicate) if n in self._sub_started else "X" for n in names), m)

    def sub_start(self, stage: str) -> tuple[str, ...]:
        """The repair's first state: none of its actions run yet, the object found beyond g."""
        return ("X", "X", "0") if stage == "gaze" else ("X", "X", "X", "0")

    def greedy_policy(self, stage: str = "gaze", max_len: int = 4) -> list[str]:
        if stage not in self.subs:
            raise ControlBasisError(f"no policy for stage {stage!r}; stages: {sorted(self.subs)}")
        return _labels(self.subs[stage].greedy_policy(self.sub_start(stage), max_len, through_goal=True))

    def skeleton_action(self, state: tuple[str, ...], last: str | None) -> str:
        """Structure reuse: the gaze policy with ST(obj) swapped for RG(obj). The gaze state is the one its
        own last action left (none yet: (X, X, m); ST(human) done: (1, X, m); ST(obj), or RG(obj) in its
        place, done: (X, 1, m)), the monitor as it reads now; the gaze policy's choice there, ST(obj) read
        as RG(obj)."""
        m = state[-1]
        gaze_state = ("X", "X", m) if last is None else ("1", "X", m) if last == "st_human" else ("X", "1", m)
        a = self.subs["gaze"].q.greedy(gaze_state)
        return "rg_obj" if a == "st_obj" else a

    # -- the Learner interface ------------------------------------------------------------------------
    def begin_episode(self, info: EpisodeInfo, frame: Any) -> None:
        stage = info.params.get("stage")
        if stage not in STAGES:
            raise ControlBasisError(f"phase {info.phase!r}: stage {stage!r}; stages: {list(STAGES)}")
        self._info, self.stage, self._learn = info, stage, info.exploration
        self.target = str(self.rng.choice(self.config.objects))  # the object of interest of this round
        self.perception.begin_episode(self.target)
        self.monitor = None if self.boundary is None else object_monitor(self.boundary)
        for a in self.actions.values():
            a.stop()
        self._hold = {g: np.asarray(q, float).copy() for g, q in frame.joint_pos.items() if g in DEXTER_GROUPS}
        self._fg, self._steps, self._prev, self._n, self._reward = None, 0, None, 0, 0.0
        self._trace: list[str] = []
        self._tried: list[str] = []
        self._sub_started: set[str] = set()
        self._closed, self._entry_F = False, None
        self._done: EpisodeOutcome | None = None
        self._mode = "program"
        if stage == "background":
            if self.background_learned:
                self._done = self._outcome("background_known", None)
            else:
                self._mode = "look"
                self.look_around.start(frame)
        elif stage == "arm_length" and self.boundary is not None:
            self._done = self._outcome("boundary_known", None)
        elif stage != "arm_length" and self.boundary is None:  # nothing to repair with: the program alone
            self._done = self._outcome("no_boundary", None)
        if self._done is None and self._mode == "program":
            self._start("st_obj", StepContext(frame, None, self.config.dt))

    def act(self, frame: Any) -> LearnerStep:
        if self._info is None:
            raise ControlBasisError("act() before begin_episode()")
        if self._done is not None:
            self._closed = True
            done, self._done = self._done, None
            return LearnerStep(self._command(), done=done, status="done")
        if self._closed:
            return LearnerStep(self._command(), status="done")
        if self._mode == "look":
            return self._look(frame)
        c = self.config
        p = self.perception.perceive(frame)
        ctx = StepContext(frame, p, c.dt)
        base_ctx = StepContext(frame, p.base, c.dt)
        g_before = None if self.monitor is None else self.monitor.predicate
        velocities: dict[str, np.ndarray] = {}
        for name, a in self.actions.items():
            if a.predicate is not Predicate.NOT_RUNNING or name == self._fg:
                velocities.update(a.step(ctx))
        if self.monitor is not None:
            self.monitor.observe(base_ctx)
        for g, dq in velocities.items():
            lo, hi = self._limits[g]
            self._hold[g] = integrate(self._hold[g], np.asarray(frame.joint_pos[g], float), dq, c.dt, lo, hi)
        self._steps += 1
        fg = self.actions[self._fg]
        goal = (
            self._mode == "repair"
            and g_before is Predicate.DESCENDING
            and self.monitor.predicate is Predicate.CONVERGED
        )
        absorbing = fg.predicate in (Predicate.CONVERGED, Predicate.NO_STIMULUS)
        limit = c.reach_steps + 400 if fg.name == "rg_obj" else c.max_action_steps
        if not (goal or absorbing or self._steps >= limit):
            return LearnerStep(self._command(), status=f"{LABELS[fg.name]}")
        return self._program_step(ctx, p) if self._mode == "program" else self._repair_step(ctx, p, goal)

    # -- the program (REACHGRAB) ----------------------------------------------------------------------
    def _program_step(self, ctx, p) -> LearnerStep:
        fg = self.actions[self._fg]
        if fg.name == "st_obj":
            if fg.predicate is not Predicate.CONVERGED or p.object_position is None:
                return self._finish("object_not_found", False)
            self._entry_F = [float(v) for v in p.features]
            if self.stage == "arm_length":
                return self._try_reach(ctx)
            self.monitor.observe(StepContext(ctx.frame, p.base, ctx.dt))
            if self.monitor.predicate is Predicate.CONVERGED:
                return self._finish("within_reach", True)
            self._mode = "repair"
            self.subs["gaze" if self.stage == "gaze" else "pointing"].begin_episode()
            return self._repair_step(ctx, p, False)
        touched = fg.predicate is Predicate.CONVERGED
        self.reparameterisation.record(self._tried[-1], touched)
        if touched:
            return self._label(True)
        return self._try_reach(ctx)

    def _try_reach(self, ctx) -> LearnerStep:
        option = self.reparameterisation.next_option(self._tried)
        if option is None:  # every parameterisation failed: the unrewarding absorbing state
            return self._label(False)
        self._tried.append(option)
        self.actions["rg_obj"].option = option
        self._start("rg_obj", ctx)
        return LearnerStep(self._command(), decision={"program": "REACHGRAB", "action": "rg_obj", "option": option})

    def _label(self, touched: bool) -> LearnerStep:
        self.trials.append((self._entry_F, touched))
        F = np.array([t[0] for t in self.trials], float)
        y = [t[1] for t in self.trials]
        found = find_context(F, y, FEATURES, self.config.min_per_class)
        if found is not None and found.feature.startswith("obj_"):
            self.boundary = found
            # back-track along REACHGRAB's failing trace: f_j (the object's position) is observable once
            # ST(obj) has found the object
            trace = REACHGRAB.trace()
            self.entry = trace[backtrack(trace, lambda s: s[0] == "1")]
        return self._finish("touched" if touched else "failed", touched)

    # -- the repair (sub-MDP) -------------------------------------------------------------------------
    def _repair_step(self, ctx, p, goal: bool) -> LearnerStep:
        c, stage = self.config, self.stage
        sub = self.subs["gaze" if stage == "gaze" else "pointing"]
        s = self.sub_state(stage)
        learn = self._learn and stage != "skeleton"
        reward = None
        if self._prev is not None:
            ps, pa, pg, pe = self._prev
            reward = sub.reward(0 if pg is not Predicate.CONVERGED else 1, 1 if goal else 0)
            self._reward += reward
            if stage != "skeleton":
                sub.update(ps, pa, reward, s, goal, learn, pe)
        if goal:
            return self._finish("helped", True)
        if self._n >= c.max_actions:
            return self._finish("no_help", False)
        if stage == "skeleton":
            last = self._trace[-1] if self._trace else None
            action, explored = self.skeleton_action(s, last), False
        else:
            action, explored = sub.choose(s, self.rng, explore=learn)
        self._prev = (s, action, self.monitor.predicate, explored)
        self._sub_started.add(action)
        self._trace.append(action)
        self._start(action, ctx)
        decision = {"state": list(s), "action": action, "explored": explored, "reward": reward,
                    "q": sub.q.value_dict(s), "target": self.target}  # fmt: skip
        return LearnerStep(self._command(), decision=decision, status=LABELS[action])

    def _start(self, name: str, ctx) -> None:
        new = self.actions[name]
        if name == "rg_obj" and self.stage != "arm_length":
            new.option = "by_side"
        new.stop()
        if ctx.percept is None:
            ctx = StepContext(ctx.frame, self.perception.perceive(ctx.frame), ctx.dt)
        preset = new.start(ctx, self.rng)
        for other in self.actions.values():
            if other is not new and set(other.effectors) & set(new.effectors):
                other.stop()
        self._hold.update({g: np.asarray(v, float).copy() for g, v in preset.items()})
        self._fg, self._steps, self._n = name, 0, self._n + 1

    def _look(self, frame) -> LearnerStep:
        head = self.look_around.step(frame, self.perception)
        if head is not None:
            self._hold["head"] = np.asarray(head, float).copy()
            return LearnerStep(self._command(), status="looking at the empty scene")
        self.background_learned, self._closed = True, True
        done = self._outcome("background_learned", None, {"views": self.look_around.views})
        return LearnerStep(self._command(), done=done, status="done")

    def _finish(self, outcome: str, success: bool | None) -> LearnerStep:
        self._closed = True
        done = self._outcome(outcome, success)
        return LearnerStep(
            self._command(), decision={"outcome": outcome, "target": self.target}, done=done, status="done"
        )

    def _outcome(self, outcome: str, success: bool | None, extra: dict | None = None) -> EpisodeOutcome:
        pos = self.perception._position
        data = {
            "stage": self.stage,
            "object_of_interest": self.target,
            "actions": _labels(self._trace),
            "reparameterisation": list(self._tried),
            "object_position": None if pos is None else [round(float(v), 4) for v in pos],
            "boundary": None if self.boundary is None else self.boundary.to_dict(),
            "entry_state": None if self.entry is None else list(self.entry),
            "greedy_policy": {k: self.greedy_policy(k) for k in self.subs} if self.boundary is not None else {},
            "trials": len(self.trials),
            "entry_features": None if self._entry_F is None else dict(zip(FEATURES, self._entry_F, strict=True)),
            **(extra or {}),
        }
        return EpisodeOutcome(outcome, round(self._reward, 6), success, data)

    def _command(self) -> dict[str, np.ndarray]:
        return {g: q.copy() for g, q in self._hold.items()}

    def update(self, frame: Any) -> None:
        """Nothing between steps: the next act() perceives this frame."""

    def end_episode(self, outcome: EpisodeOutcome) -> None:
        if not self._closed and self._prev is not None and self._learn and self.stage in STAGE_ACTIONS:
            s, a, _, _ = self._prev  # ended by the session (a timeout): the last action cost, nothing came
            self.subs[self.stage].q.update(s, a, self.config.action_cost, terminal=True)
        for a in self.actions.values():
            a.stop()
        self._closed, self._prev = True, None

    def summary(self) -> dict[str, Any]:
        """What it has learned so far, in a few JSON-ready values cheap enough for a status pushed several
        times a second: the stage of this round, the trials it learns its context boundary from, that
        boundary (None until found) and whether it knows the empty scene."""
        boundary = self.boundary
        return {"stage": getattr(self, "stage", None), "trials": len(self.trials),
                "boundary": None if boundary is None else boundary.to_dict(),
                "background_learned": self.background_learned}  # fmt: skip

    # -- persistence ----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "version": STATE_VERSION,
            "trials": [[[None if not np.isfinite(v) else v for v in F], ok] for F, ok in self.trials],
            "boundary": None if self.boundary is None else self.boundary.to_dict(),
            "entry": None if self.entry is None else list(self.entry),
            "subs": {k: s.state_dict() for k, s in self.subs.items()},
            "background_learned": self.background_learned,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("version") != STATE_VERSION:
            raise ControlBasisError(f"state version {state.get('version')!r}; this learner reads {STATE_VERSION}")
        self.trials = [([np.nan if v is None else v for v in F], ok) for F, ok in state["trials"]]
        b = state["boundary"]
        self.boundary = None if b is None else ContextBoundary(**{k: np.nan if v is None else v for k, v in b.items()})
        self.entry = None if state["entry"] is None else tuple(state["entry"])
        for k, s in state["subs"].items():
            self.subs[k].load_state_dict(s)
        # the background model is perception state, not kept: a restored robot looks around again
        self.background_learned = False
