"""Seed 002's cognitive map: recruited proprioceptive states, transitions, goal association, planning.

States (eq. 1, 2). The input e is proprioception normalised to [0, 1] (see `ProprioceptionEncoder`). A
recruited state i keeps its prototype w_i (the input when it was recruited) and has activity
    A_i = 1 − (1/N) Σ_j |w_ij − e_j|                                                              (1)
The most active state is the winner (the current state). Recruitment, our reading: the seed's sentence
says a new state is recruited when the difference between the winner's prototype Θ and the current value θ
is "below" the vigilance λ, but eq. (2) recruits on H(λ − |Θ − θ|) summed over joints, and a state per
step would make the map useless; what the seed describes (granularity set by λ, more states where more
joints moved, Fig. 6) is recruitment when the difference is BEYOND λ on some input:
    recruit  ⇔  no state yet, or  max_j |Θ_j − e_j| > λ   (Θ = prototype of the winner)
and the new state's prototype is e (eq. 2: Δw_kj = e_j for the new neuron k); prototypes are not moved after.

Transitions. A change of winner i → j learns the transition neuron i→j (once; later traversals reuse it),
whose motor target is the prototype of j. Goals ("red", "green") are drives x_g ∈ {0, 1}: the colour
seen at the pick-up place activates its goal and inhibits the other until the other colour is seen.

Goal–transition learning, eq. 3, per goal g and transition t:
    dW_gt/dt = r(t) · x_g(t) · (α · (1 − W_gt) · x_t(t) − γ)                                      (3)
r ∈ {0, 1} is the reward (the white card), α the learning rate [1/s], γ the decay rate [1/s]. x_t, our
reading: the activity of the transition neuron just performed, 1 for the last transition (whose target is
the current state) and 0 for every other. So while the card is shown W of the rewarded transition rises
at rate α towards 1 − γ/α, and every other transition of the active goal decays by γ per second (clipped
at 0): that decay is what lets a reversal win. Each control step is integrated exactly for its constant
inputs (W → W_ss + (W − W_ss) e^(−α dt)), so the result does not depend on the step.
Defaults α = 1 /s, γ = 0.2 /s (W_ss = 0.8): with the card up 0.3–1 s per reward, after three rewards of
one box the other box needs two rewards to take precedence, as in the seed's Fig. 5 (a card held 1.5 s or
longer reverses in one; each reward's effect scales with α × the card's duration).

Planning. The potential of a transition is the larger of its own association and w times the best
potential of the transitions leaving its target state (w < 1 per link, a max operator):
    P_t = max( max_g x_g W_gt ,  w · max_{u : src(u) = dst(t)} P_u )
so potentials fall by w per link from the goal and the max picks the shortest path to the strongest goal.
Default w = 0.95: long demonstrations (tens of links) keep a usable potential, and two branches that
differ by a few links compare mostly by their goal weights.
From the current state the transition with the highest positive potential is selected, except the reverse
of the transition just performed (inhibition of return, our addition: see `select`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

# Katana 6M180 joint ranges [rad] (j1 … j5) and the gripper's finger range (closed … open).
KATANA_ARM_RANGES = ((-3.0255, 3.0255), (-0.327, 2.168), (-2.2218, 2.1415), (-2.0333, 2.0333), (-2.993, 3.0107))
KATANA_GRIPPER_RANGE = (-0.44, 0.30)
GOALS = ("red", "green")
STATE_VERSION = 1


class CognitiveMapError(ValueError):
    """An input of the wrong size, an unknown goal, transition or state, or an incompatible state dict."""


class ProprioceptionEncoder:
    """Sensor readings → the map's input e ∈ [0, 1]^N (N = 5 joints + 3 gripper inputs).

    e = (joint angles normalised by their ranges, gripper closed (finger angle below `gripper_closed_below`),
    IR presence (something within the sensor's range), grip (closed, with the total pad force above
    `grip_force_threshold`)).
    The gripper inputs are binary, so opening, closing, seeing and holding the can each recruit a state.
    """

    INPUT_NAMES = ("j1", "j2", "j3", "j4", "j5", "gripper_closed", "ir_presence", "grip")
    GRIPPER_CLOSED, IR_PRESENCE, GRIP = 5, 6, 7

    def __init__(
        self,
        arm_ranges: Sequence[tuple[float, float]] = KATANA_ARM_RANGES,
        gripper_closed_below: float = 0.2,  # [rad]: open reads 0.30; closed on a can 0.04 … 0.12 (measured)
        grip_force_threshold: float = 0.5,  # [N], summed over the four pads
    ):
        self.lo = np.array([r[0] for r in arm_ranges], dtype=float)
        self.hi = np.array([r[1] for r in arm_ranges], dtype=float)
        self._span = self.hi - self.lo
        self.gripper_closed_below = float(gripper_closed_below)
        self.grip_force_threshold = float(grip_force_threshold)
        self.n_inputs = len(self.lo) + 3

    def encode(self, arm: np.ndarray, gripper: float, ir_range: float, grip_force: float) -> np.ndarray:
        arm = np.asarray(arm, dtype=float)
        if arm.shape != self.lo.shape:
            raise CognitiveMapError(f"expected {len(self.lo)} joint angles, got shape {arm.shape}")
        joints = np.minimum(np.maximum((arm - self.lo) / self._span, 0.0), 1.0)  # np.clip's values, without its cost
        closed = gripper < self.gripper_closed_below
        # grip: closed on something. An open finger brushed by the can falling out is not a grip, and a
        # state recruited on that brush could never be reached again by moving the arm.
        bits = (float(closed), float(ir_range >= 0.0), float(closed and grip_force > self.grip_force_threshold))
        return np.concatenate([joints, bits])

    def encode_frame(self, frame: Any) -> np.ndarray:
        """From a SensorFrame: joint_pos["arm"], joint_pos["gripper"], ir_range["centre"], finger_force."""
        gripper = frame.joint_pos.get("gripper")
        return self.encode(
            frame.joint_pos["arm"],
            float(gripper[0]) if gripper is not None and len(gripper) else KATANA_GRIPPER_RANGE[1],
            float(frame.ir_range.get("centre", -1.0)),
            float(sum(frame.finger_force.values())) if frame.finger_force else 0.0,
        )

    def arm_configuration(self, e: np.ndarray) -> np.ndarray:
        """The joint angles [rad] of an input (a prototype's motor configuration)."""
        return self.lo + np.asarray(e, dtype=float)[: len(self.lo)] * (self.hi - self.lo)


@dataclass(frozen=True)
class MapStep:
    """What one observation did to the map."""

    winner: int
    recruited: bool  # a new state was recruited (and is the winner)
    transition: int | None  # the transition performed at this step (the winner changed), else None
    new_transition: bool  # that transition was learned now


class CognitiveMap:
    def __init__(
        self,
        n_inputs: int,
        vigilance: float = 0.05,
        alpha: float = 1.0,
        gamma: float = 0.2,
        link_weight: float = 0.95,
        goals: Sequence[str] = GOALS,
        min_potential: float = 1e-6,
        inhibit_return: bool = True,
    ):
        if not 0.0 < link_weight < 1.0:
            raise CognitiveMapError(f"link_weight w must be in (0, 1), got {link_weight}")
        self.n_inputs, self.vigilance, self.alpha, self.gamma = (
            int(n_inputs),
            float(vigilance),
            float(alpha),
            float(gamma),
        )
        self.link_weight, self.goals, self.min_potential = float(link_weight), tuple(goals), float(min_potential)
        self.inhibit_return = bool(inhibit_return)
        self.prototypes_ = np.zeros((0, self.n_inputs))
        self.transitions_: list[tuple[int, int]] = []
        self.goal_weights_ = {g: np.zeros(0) for g in self.goals}
        self.drives_ = {g: 0.0 for g in self.goals}
        self.winner_: int | None = None
        self.current_transition_: int | None = None  # x_trans: the transition just performed
        self._index: dict[tuple[int, int], int] = {}
        self._outgoing: dict[int, list[int]] = {}  # state -> its transitions, in the order learned
        self._potentials: np.ndarray | None = None  # cache, cleared by anything that changes it

    # -- states (eq. 1, 2) -----------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return len(self.prototypes_)

    def activity(self, e: np.ndarray) -> np.ndarray:
        """Eq. 1 for every recruited state."""
        e = self._check_input(e)
        return 1.0 - np.abs(self.prototypes_ - e).sum(axis=1) / self.n_inputs  # .mean's values, without its cost

    def observe(self, e: np.ndarray, learn: bool = True, landmark: bool = False) -> MapStep:
        """Categorise e: the winner, recruitment beyond vigilance, a transition on a change of winner.

        `landmark`: e is a place the map must know exactly (the rest pose): recruit unless the winner's
        prototype is within vigilance / 10 of it, so paths that end there meet in one state.
        """
        e = self._check_input(e)
        recruited = False
        winner = int(np.argmax(self.activity(e))) if self.n_states else None
        vigilance = self.vigilance / 10 if landmark else self.vigilance
        if learn and (winner is None or np.abs(self.prototypes_[winner] - e).max() > vigilance):
            self.prototypes_ = np.vstack([self.prototypes_, e])
            winner, recruited = self.n_states - 1, True
        if winner is None:  # nothing recruited and not learning
            raise CognitiveMapError("the map has no state yet: observe with learn=True first")
        transition, new = None, False
        if self.winner_ is not None and winner != self.winner_:
            transition = self._index.get((self.winner_, winner))
            if transition is None and learn:
                transition, new = self._add_transition(self.winner_, winner), True
            self.current_transition_ = transition
        self.winner_ = winner
        return MapStep(winner, recruited, transition, new)

    def reset_trajectory(self) -> None:
        """Forget the current state, so the next observation learns no transition (a new episode)."""
        self.winner_, self.current_transition_ = None, None

    # -- transitions -----------------------------------------------------------------------------------
    def _add_transition(self, source: int, target: int) -> int:
        self.transitions_.append((source, target))
        self._index[(source, target)] = len(self.transitions_) - 1
        self._outgoing.setdefault(source, []).append(len(self.transitions_) - 1)
        for g in self.goals:
            self.goal_weights_[g] = np.append(self.goal_weights_[g], 0.0)
        self._potentials = None
        return len(self.transitions_) - 1

    def transition_name(self, t: int) -> str:
        source, target = self.transitions_[t]
        return f"{source}->{target}"

    def transition_index(self, name: str | tuple[int, int]) -> int:
        key = tuple(int(s) for s in name.split("->")) if isinstance(name, str) else tuple(name)
        if key not in self._index:
            known = [self.transition_name(t) for t in range(len(self.transitions_))]
            raise CognitiveMapError(f"no transition {name!r}; transitions: {known}")
        return self._index[key]

    def transitions_from(self, state: int) -> list[int]:
        return list(self._outgoing.get(state, ()))

    # -- drives and goal learning (eq. 3) --------------------------------------------------------------
    def see_colour(self, category: str | None) -> bool:
        """The colour seen at the pick-up place activates its goal and inhibits the others; True if changed."""
        if category is None:
            return False
        if category not in self.goals:
            raise CognitiveMapError(f"unknown goal {category!r}; goals: {list(self.goals)}")
        drives = {g: float(g == category) for g in self.goals}
        changed, self.drives_ = drives != self.drives_, drives
        if changed:
            self._potentials = None
        return changed

    @property
    def active_goal(self) -> str | None:
        return next((g for g in self.goals if self.drives_[g] > 0.0), None)

    def learn_goals(self, reward: float, dt: float, x_trans: np.ndarray | None = None) -> None:
        """Integrate eq. 3 over one step of dt [s]; x_trans defaults to the transition just performed."""
        if reward <= 0.0 or dt <= 0.0 or not self.transitions_:
            return
        if x_trans is None:
            x_trans = np.zeros(len(self.transitions_))
            if self.current_transition_ is not None:
                x_trans[self.current_transition_] = 1.0
        for g in self.goals:
            x_drive = self.drives_[g]
            if x_drive <= 0.0:
                continue
            a = reward * x_drive * self.alpha * np.asarray(x_trans, dtype=float)  # rate towards 1
            c = reward * x_drive * self.gamma  # decay
            W = self.goal_weights_[g]
            rising = a > 0.0
            w_ss = 1.0 - c / np.where(rising, a, 1.0)
            W = np.where(rising, w_ss + (W - w_ss) * np.exp(-a * dt), W - c * dt)
            self.goal_weights_[g] = np.maximum(W, 0.0)
        self._potentials = None

    def set_goal_weight(self, goal: str, transition: int | str, value: float) -> None:
        """Set one goal–transition association W directly (hand-built maps, analyses)."""
        if goal not in self.goals:
            raise CognitiveMapError(f"unknown goal {goal!r}; goals: {list(self.goals)}")
        t = transition if isinstance(transition, int) else self.transition_index(transition)
        self.goal_weights_[goal][t] = float(value)
        self._potentials = None

    # -- planning --------------------------------------------------------------------------------------
    def potentials(self) -> np.ndarray:
        """P_t for every transition: goal activity propagated back through the map (w per link, max)."""
        if self._potentials is not None:
            return self._potentials
        n = len(self.transitions_)
        direct = np.zeros(n)
        for g in self.goals:
            direct = np.maximum(direct, self.drives_[g] * self.goal_weights_[g])
        source = np.array([s for s, _ in self.transitions_], dtype=int)
        target = np.array([t for _, t in self.transitions_], dtype=int)
        P = direct.copy()
        for _ in range(n + 1):  # monotone and bounded: at most one new link per sweep
            best_out = np.zeros(self.n_states)
            np.maximum.at(best_out, source, P)
            new = np.maximum(direct, self.link_weight * best_out[target]) if n else P
            if np.array_equal(new, P):
                break
            P = new
        self._potentials = P
        return P

    def select(self, state: int | None = None) -> int | None:
        """The transition out of `state` (default the winner) with the highest positive potential.

        With `inhibit_return`, not the reverse of the transition just performed (i→j, then j→i): jitter
        across a state boundary learns both directions, and without this the robot, having just dropped
        the can (the goal transition i→j), would shuttle back to i to perform the goal transition again.
        """
        state = self.winner_ if state is None else state
        options = [] if state is None else self.transitions_from(state)
        if self.inhibit_return and state == self.winner_ and self.current_transition_ is not None:
            back = self._index.get(self.transitions_[self.current_transition_][::-1])
            options = [t for t in options if t != back]
        if not options:
            return None
        P = self.potentials()
        best = max(options, key=lambda t: (P[t], -t))  # ties: the transition learned first
        return best if P[best] > self.min_potential else None

    def target_prototype(self, t: int) -> np.ndarray:
        """The motor target of a transition: the prototype of its target state."""
        return self.prototypes_[self.transitions_[t][1]].copy()

    # -- analysis (seed 002 Figs. 5–7) -----------------------------------------------------------------
    def transition_potentials(self, names: Iterable[str | tuple[int, int]] | None = None) -> dict[str, float]:
        """Potentials by transition name "i->j" (all transitions, or those named)."""
        P = self.potentials()
        ts = range(len(self.transitions_)) if names is None else [self.transition_index(n) for n in names]
        return {self.transition_name(t): float(P[t]) for t in ts}

    def outgoing_potentials(self, state: int | None = None) -> dict[str, float]:
        state = self.winner_ if state is None else state
        P = self.potentials()
        return {} if state is None else {self.transition_name(t): float(P[t]) for t in self.transitions_from(state)}

    def state_prototypes(self) -> list[list[float]]:
        """The recruited states' prototypes (normalised inputs; decode joints with the encoder)."""
        return self.prototypes_.tolist()

    # -- persistence -----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "version": STATE_VERSION,
            "n_inputs": self.n_inputs,
            "prototypes": self.prototypes_.tolist(),
            "transitions": [list(t) for t in self.transitions_],
            "goal_weights": {g: self.goal_weights_[g].tolist() for g in self.goals},
            "drives": dict(self.drives_),
            "winner": self.winner_,
            "current_transition": self.current_transition_,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("version") != STATE_VERSION or state.get("n_inputs") != self.n_inputs:
            raise CognitiveMapError(
                f"cannot load map state version {state.get('version')} with {state.get('n_inputs')} inputs; "
                f"this map is version {STATE_VERSION} with {self.n_inputs} inputs"
            )
        if set(state["goal_weights"]) != set(self.goals):
            raise CognitiveMapError(f"state has goals {sorted(state['goal_weights'])}; this map: {list(self.goals)}")
        self.prototypes_ = np.array(state["prototypes"], dtype=float).reshape(-1, self.n_inputs)
        self.transitions_ = [(int(s), int(t)) for s, t in state["transitions"]]
        self._index = {t: i for i, t in enumerate(self.transitions_)}
        self._outgoing = {}
        for i, (source, _) in enumerate(self.transitions_):
            self._outgoing.setdefault(source, []).append(i)
        self.goal_weights_ = {g: np.array(state["goal_weights"][g], dtype=float) for g in self.goals}
        self.drives_ = {g: float(state["drives"][g]) for g in self.goals}
        self.winner_, self.current_transition_ = state["winner"], state["current_transition"]
        self._potentials = None

    def _check_input(self, e: np.ndarray) -> np.ndarray:
        e = np.asarray(e, dtype=float)
        if e.shape != (self.n_inputs,):
            raise CognitiveMapError(f"expected an input of {self.n_inputs} values, got shape {e.shape}")
        return e
