"""CognitiveMapLearner: seed 002's pick-and-place learner (vision + cognitive map + motor control).

Every sensor frame (each distinct `frame.time` is processed once, whether it comes through `act` or
`update`): the pick-up camera sets the goal (red/green) and the reward (white card); proprioception is
categorised into states and transitions; while the card is shown eq. 3 links the active goal to the
transition just performed; the highest-potential transition out of the current state gives the motor
target; motor control applies it unless a person holds the arm. Learning never stops except in episodes
with `exploration=False`, which only act. Additions to the seed, each configurable:
- `goal_pause` [s]: after performing a transition linked to the active goal (the drop), the planner waits
  this long before moving on, so a card shown just after the drop rewards the drop and not the first step
  back (0 gives the seed's behaviour);
- a learned release: when the selected transition goes from holding the can to not holding it, and the
  arm is within `release_tolerance` (normalised) of its target and slower than `release_speed`, the
  gripper opens (the seed's robot opens it above the box in reproduction; how is not described);
- the rest pose is a landmark: when the rest attractor has brought the arm within `rest_landmark` [rad]
  of rest, a state is recruited there unless one is within λ/10, so a demonstration that starts from rest
  and the stress return that ends there meet in one state and close the loop;
- inhibition of return (`inhibit_return`, see CognitiveMap.select).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learning.cognitive_map.graph import GOALS, CognitiveMap, CognitiveMapError, ProprioceptionEncoder
from learning.cognitive_map.motor_control import REST_POSE, MotorControl
from learning.cognitive_map.vision import (
    COLOUR_FRACTION,
    DEFAULT_REGION,
    REWARD_WHITE_FRACTION,
    colour_category,
    white_fraction,
)
from learning.learner import EpisodeInfo, EpisodeOutcome, LearnerStep, SensorFrame
from learning.learner_config import EACH_UNIT, NON_NEGATIVE, NOT_EMPTY, POSITIVE, UNIT, Check, parse_config

LEARNER_STATE_VERSION = 1
MAX_DT = 0.1  # [s]: a longer gap between frames is integrated as one control step
E = ProprioceptionEncoder  # its input indices: E.GRIPPER_CLOSED, E.IR_PRESENCE, E.GRIP


class CognitiveMapLearner:
    name = "cognitive_map"

    def __init__(
        self,
        vigilance: float = 0.05,  # λ, on inputs normalised to [0, 1] (0.3 rad on j1, 0.12 rad on j2)
        alpha: float = 1.0,  # α [1/s]: learning rate of eq. 3
        gamma: float = 0.2,  # γ [1/s]: decay rate of eq. 3 (steady state 1 − γ/α = 0.8)
        link_weight: float = 0.95,  # w < 1: goal activity kept per link of the map
        stress_rate: float = 0.2,  # [1/s]
        stress_threshold: float = 1.0,
        ir_grasp_range: float = 0.06,  # [m]: the grasp reflex fires within this
        grip_force_threshold: float = 0.5,  # [N]: closed on an object above this (four pads summed)
        gripper_closed_below: float = 0.2,  # [rad]: the gripper input reads closed below this finger angle
        reward_white_fraction: float = REWARD_WHITE_FRACTION,
        colour_min_fraction: float = COLOUR_FRACTION,
        colour_region: tuple[float, float, float, float] = DEFAULT_REGION,
        goal_pause: float = 1.5,  # [s]
        release_tolerance: float = 0.008,  # normalised joint error to the release target (0.05 rad on j1)
        release_speed: float = 0.05,  # [rad/s]: … and every joint slower than this (a flung can misses the box)
        inhibit_return: bool = True,  # never select the reverse of the transition just performed
        rest_landmark: float = 0.01,  # [rad]: arrived at rest within this, the map gets a state exactly there
        empty_grasp_timeout: float = 1.0,  # [s]
        rest_pose: tuple[float, ...] = REST_POSE,
        max_speed: float = 1.0,  # [rad/s] per joint, of the arm command
        camera: str = "pickup_camera",
        dt: float = 0.01,  # [s]: the control step, used for the first frame of an episode
        goals: tuple[str, ...] = GOALS,
        rng: np.random.Generator | None = None,  # unused: the cognitive map is deterministic
    ):
        params = {k: v for k, v in locals().items() if k not in ("self", "rng")}
        self.config = {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}  # JSON-ready
        self.encoder = ProprioceptionEncoder(
            gripper_closed_below=gripper_closed_below, grip_force_threshold=grip_force_threshold
        )
        self.map_ = CognitiveMap(
            self.encoder.n_inputs, vigilance, alpha, gamma, link_weight, goals, inhibit_return=inhibit_return
        )
        self.motor = MotorControl(
            rest_pose=rest_pose,
            stress_rate=stress_rate,
            stress_threshold=stress_threshold,
            ir_grasp_range=ir_grasp_range,
            grip_force_threshold=grip_force_threshold,
            empty_grasp_timeout=empty_grasp_timeout,
            max_speed=max_speed,
        )
        self.rng = rng
        self.learning_ = True
        self.episode_weights_: list[dict[str, Any]] = []  # the goal weights W at each episode's end (Fig. 5)
        self._reset_runtime()

    def _reset_runtime(self) -> None:
        self.last_time_: float | None = None
        self.image_time_: float | None = None
        self.reward_ = False
        self.selected_: int | None = None
        self.pause_until_: float | None = None
        self.episode_reward_ = 0.0  # time the reward was on during the episode [s]
        self.rewards_ = 0  # reward presentations (card onsets) during the episode
        self.status_ = ""
        self._command: dict[str, np.ndarray] | None = None
        self._decision: dict[str, Any] | None = None

    # -- the Learner interface -------------------------------------------------------------------------
    def begin_episode(self, info: EpisodeInfo, frame: SensorFrame) -> None:
        self.learning_ = bool(info.exploration)
        self.map_.reset_trajectory()  # no transition across an episode boundary
        self.motor.reset(frame)
        self._reset_runtime()

    def act(self, frame: SensorFrame) -> LearnerStep:
        self._observe(frame)
        decision, self._decision = self._decision, None
        return LearnerStep(
            command={k: v.copy() for k, v in self._command.items()}, decision=decision, status=self.status_
        )

    def update(self, frame: SensorFrame) -> None:
        self._observe(frame)

    def episode_reward(self) -> float:
        """The episode's reward: r(t) = 1 while white fills the view (002), integrated over time [s]."""
        return round(self.episode_reward_, 6)

    def end_episode(self, outcome: EpisodeOutcome) -> None:
        self.map_.reset_trajectory()
        self.episode_weights_.append(
            {"transitions": len(self.map_.transitions_), **{g: w.tolist() for g, w in self.map_.goal_weights_.items()}}
        )

    # -- one frame -------------------------------------------------------------------------------------
    def _observe(self, frame: SensorFrame) -> None:
        t = float(frame.time)
        if self.last_time_ is not None and t == self.last_time_:
            return
        gap = None if self.last_time_ is None else t - self.last_time_
        if gap is not None and gap < 0.0:  # time went back without begin_episode: a new trajectory
            self.map_.reset_trajectory()
        dt = gap if gap is not None and 0.0 < gap <= MAX_DT else self.config["dt"]
        self.last_time_ = t
        events: list[dict[str, Any]] = []
        self._see(frame, events)
        e = self.encoder.encode_frame(frame)
        at_rest = self.motor.returning_ and self.motor.at_rest(frame.joint_pos["arm"], self.config["rest_landmark"])
        winner = self._categorise(e, t, events, landmark=at_rest)
        if self.reward_:
            self.episode_reward_ += dt
            if self.learning_:
                self.map_.learn_goals(1.0, dt)
        selected = None if self.pause_until_ is not None and t < self.pause_until_ else self.map_.select(winner)
        if selected != self.selected_:
            events.append(
                {
                    "event": "transition_selected" if selected is not None else "selection_cleared",
                    "transition": None if selected is None else self.map_.transition_name(selected),
                    "potential": None if selected is None else float(self.map_.potentials()[selected]),
                }
            )
            self.selected_ = selected
        target, release, at_target = None, False, False
        if selected is not None:
            source, dest = (self.map_.prototypes_[s] for s in self.map_.transitions_[selected])
            target = self.encoder.arm_configuration(dest)
            at_target = float(np.abs(e[:5] - dest[:5]).max()) <= self.config["release_tolerance"]
            opens = (source[E.GRIP] > 0.5 > dest[E.GRIP]) or (source[E.GRIPPER_CLOSED] > 0.5 > dest[E.GRIPPER_CLOSED])
            release = bool(opens and at_target and self._arm_still(frame))
        out = self.motor.step(frame, target, release, dt)
        events += [{"event": name} for name in out.events]
        self._command = out.command
        self.status_ = self._status(out.mode, e, selected, release, at_target, t)
        if events:
            self._emit(t, winner, events, out.mode)

    def _arm_still(self, frame: SensorFrame) -> bool:
        velocity = frame.joint_vel.get("arm") if frame.joint_vel else None
        return velocity is None or float(np.abs(velocity).max()) <= self.config["release_speed"]

    def _see(self, frame: SensorFrame, events: list[dict[str, Any]]) -> None:
        image = frame.images.get(self.config["camera"]) if frame.images else None
        if image is None:
            reward = False
        elif frame.image_time is not None and frame.image_time == self.image_time_:
            reward = self.reward_  # the same picture as last step
        else:
            self.image_time_ = None if frame.image_time is None else float(frame.image_time)
            colour = colour_category(image, self.config["colour_region"], self.config["colour_min_fraction"])
            if self.map_.see_colour(colour):
                events.append({"event": "goal_changed", "goal": colour})
            reward = white_fraction(image) >= self.config["reward_white_fraction"]
        if reward != self.reward_:
            t = self.map_.current_transition_
            events.append(
                {
                    "event": "reward" if reward else "reward_end",
                    "goal": self.map_.active_goal,
                    "transition": None if t is None else self.map_.transition_name(t),
                    "weight": None
                    if t is None or self.map_.active_goal is None
                    else float(self.map_.goal_weights_[self.map_.active_goal][t]),
                }
            )
            self.rewards_ += int(reward)
        self.reward_ = reward

    def _categorise(self, e: np.ndarray, t: float, events: list[dict[str, Any]], landmark: bool) -> int | None:
        if not self.learning_ and self.map_.n_states == 0:
            return None
        step = self.map_.observe(e, learn=self.learning_, landmark=landmark)
        if step.recruited:
            events.append(
                {
                    "event": "state_recruited",
                    "state": step.winner,
                    "joints": self.encoder.arm_configuration(e).tolist(),
                    "inputs": e.tolist(),
                }
            )
        if step.transition is not None:
            name = self.map_.transition_name(step.transition)
            events.append(
                {"event": "transition_learned" if step.new_transition else "state_changed", "transition": name}
            )
            goal = self.map_.active_goal
            if (
                goal is not None
                and self.map_.goal_weights_[goal][step.transition] > 0.01
                and self.config["goal_pause"] > 0
            ):
                self.pause_until_ = t + self.config["goal_pause"]
                events.append({"event": "goal_reached", "goal": goal, "transition": name})
        return step.winner

    def _status(self, mode: str, e: np.ndarray, selected: int | None, release: bool, at_target: bool, t: float) -> str:
        goal = self.map_.active_goal
        if mode == "held":
            return "following your hand"
        if mode == "rest":
            return "resting" if self.motor.at_rest(self.encoder.arm_configuration(e)) else "returning to rest"
        if mode == "memory":
            if self.pause_until_ is not None and t < self.pause_until_:
                return "waiting for a reward"
            if goal is None:
                return "waiting for a can"
            return f"holding still: no plan for the {goal} can yet"
        dest = self.map_.prototypes_[self.map_.transitions_[selected][1]]
        source = self.map_.prototypes_[self.map_.transitions_[selected][0]]
        if release or (e[E.GRIP] < 0.5 and source[E.IR_PRESENCE] > 0.5 > dest[E.IR_PRESENCE]):
            return "dropping the can"
        if e[E.GRIP] > 0.5:
            return f"taking the {goal} can to its box"
        if at_target and dest[E.IR_PRESENCE] > 0.5 and e[E.IR_PRESENCE] < 0.5:
            return "waiting for a can"
        return "going to the pick-up place"

    def _emit(self, t: float, winner: int | None, events: list[dict[str, Any]], mode: str) -> None:
        """One JSON-ready decision per step: what happened (`events`, the first also as `event`) and the
        map's state after it, with the potentials of the transitions out of the current state."""
        events = ([] if self._decision is None else self._decision["events"]) + events  # not yet returned by act
        self._decision = {
            "event": events[0]["event"],
            "time": t,
            "events": events,
            "motor": mode,
            "state": winner,
            "goal": self.map_.active_goal,
            "reward": self.reward_,
            "selected": None if self.selected_ is None else self.map_.transition_name(self.selected_),
            "potentials": self.map_.outgoing_potentials(winner),
            "stress": self.motor.stress_,
            "n_states": self.map_.n_states,
            "n_transitions": len(self.map_.transitions_),
        }

    # -- analysis --------------------------------------------------------------------------------------
    def potentials_after(self, episode: int, goal: str) -> dict[str, float]:
        """Transition potentials ("i->j") with `goal` driving, from the goal weights at the end of
        `episode` (0-based, of this learner's episodes) and the map's transitions then (002 Fig. 5)."""
        record = self.episode_weights_[episode]
        past = CognitiveMap(
            self.map_.n_inputs, self.map_.vigilance, self.map_.alpha, self.map_.gamma, self.map_.link_weight,
            self.map_.goals,
        )  # fmt: skip
        state = self.map_.state_dict()
        n = record["transitions"]
        state["transitions"] = state["transitions"][:n]
        state["goal_weights"] = {g: record[g] for g in self.map_.goals}
        state["drives"] = {g: float(g == goal) for g in self.map_.goals}
        state["winner"] = state["current_transition"] = None
        past.load_state_dict(state)
        return past.transition_potentials()

    def transition_potentials(self, names: list[str] | None = None) -> dict[str, float]:
        """Potentials of the named transitions ("i->j"), or of all (seed 002 Figs. 5, 6)."""
        return self.map_.transition_potentials(names)

    def states(self) -> list[dict[str, Any]]:
        """The recruited states: index, joint configuration [rad] and the gripper inputs (Figs. 6, 7)."""
        return [
            {
                "state": i,
                "joints": self.encoder.arm_configuration(p).tolist(),
                "gripper_closed": bool(p[E.GRIPPER_CLOSED] > 0.5),
                "ir_presence": bool(p[E.IR_PRESENCE] > 0.5),
                "grip": bool(p[E.GRIP] > 0.5),
            }
            for i, p in enumerate(self.map_.prototypes_)
        ]

    def summary(self) -> dict[str, Any]:
        """What it has learned so far, in a few JSON-ready numbers cheap enough for a status pushed several
        times a second: the goal driving it, the map's states and transitions, the card onsets seen this
        episode, and each goal's largest eq. 3 weight."""
        m = self.map_
        weights = {g: float(np.max(w)) if len(w) else 0.0 for g, w in list(m.goal_weights_.items())}
        return {"active_goal": m.active_goal, "states": m.n_states, "transitions": len(m.transitions_),
                "rewards": self.rewards_, "max_goal_weight": weights, "learning": self.learning_}  # fmt: skip

    # -- persistence -----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The learned map and the loop's state, as plain JSON-ready values (round-trips exactly)."""
        return {
            "version": LEARNER_STATE_VERSION,
            "learner": self.name,
            "config": dict(self.config),
            "map": self.map_.state_dict(),
            "motor": self.motor.state_dict(),
            "episode_weights": [dict(w) for w in self.episode_weights_],
            "runtime": {
                "learning": self.learning_,
                "last_time": self.last_time_,
                "image_time": self.image_time_,
                "reward": self.reward_,
                "selected": self.selected_,
                "pause_until": self.pause_until_,
                "episode_reward": self.episode_reward_,
                "rewards": self.rewards_,
                "status": self.status_,
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` saved (the hyperparameters stay this learner's own)."""
        if state.get("version") != LEARNER_STATE_VERSION or state.get("learner") != self.name:
            raise CognitiveMapError(
                f"not a {self.name} state of version {LEARNER_STATE_VERSION}: "
                f"learner {state.get('learner')!r}, version {state.get('version')}"
            )
        self.map_.load_state_dict(state["map"])
        self.motor.load_state_dict(state["motor"])
        self.episode_weights_ = [dict(w) for w in state.get("episode_weights", [])]
        run = state["runtime"]
        self.learning_, self.last_time_, self.image_time_ = bool(run["learning"]), run["last_time"], run["image_time"]
        self.reward_, self.selected_, self.pause_until_ = bool(run["reward"]), run["selected"], run["pause_until"]
        self.episode_reward_, self.rewards_, self.status_ = (
            float(run["episode_reward"]),
            int(run["rewards"]),
            run["status"],
        )
        self._command = None if self.motor.memory_ is None else self.motor.command()
        self._decision = None


CHECKS: dict[str, Check] = {
    **dict.fromkeys(("vigilance", "alpha", "stress_threshold", "ir_grasp_range", "max_speed", "dt"), POSITIVE),
    "link_weight": ("a number in (0, 1)", lambda v: 0 < v < 1),
    **dict.fromkeys(("reward_white_fraction", "colour_min_fraction"), UNIT),
    "colour_region": EACH_UNIT,
    **dict.fromkeys(
        (
            "gamma",
            "stress_rate",
            "grip_force_threshold",
            "goal_pause",
            "release_tolerance",
            "release_speed",
            "rest_landmark",
            "empty_grasp_timeout",
        ),
        NON_NEGATIVE,
    ),
    "goals": NOT_EMPTY,
}


def cognitive_map_config_from_mapping(table: Mapping[str, Any]) -> dict[str, Any]:
    """CognitiveMapLearner's keyword arguments from a protocol's `[learner.config]`, strictly
    (learning.learner_config); `rng` is the session's, never the protocol's."""
    return parse_config(CognitiveMapLearner, table, {CognitiveMapLearner: CHECKS}, skip=("rng",))
