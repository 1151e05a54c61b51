"""Tabular Q-learning over predicate states, ε-greedy, with the intrinsic reward of 001 §II-B.

Q(s, a) ← Q(s, a) + α (r + γ max_a' Q(s', a') − Q(s, a)); at a terminal transition the max term is 0.
States are tuples of predicate strings ("X", "-", "0", "1"), so the table is JSON-ready as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from learning.control_basis.controllers import ControlBasisError

State = tuple[str, ...]


@dataclass(frozen=True)
class IntrinsicReward:
    """+1 when a new foreground region appears, +1 on a tactile event, −0.2 per action taken (001)."""

    new_region: float = 1.0
    tactile: float = 1.0
    action_cost: float = -0.2

    def events(self, new_regions: int = 0, tactile_events: int = 0) -> float:
        return self.new_region * new_regions + self.tactile * tactile_events


class QLearner:
    """A table of action values over the predicate states met so far (unseen states start at `initial`)."""

    def __init__(
        self,
        actions: Sequence[str],
        alpha: float = 0.3,
        gamma: float = 0.9,
        epsilon: float = 0.1,
        initial: float = 0.0,
        known: dict[str, float] | None = None,
    ):
        if not actions or len(set(actions)) != len(actions):
            raise ControlBasisError(f"actions must be distinct and non-empty, got {list(actions)}")
        if not (0 <= alpha <= 1 and 0 <= gamma <= 1 and 0 <= epsilon <= 1):
            raise ControlBasisError(f"alpha, gamma, epsilon must lie in [0, 1], got {alpha}, {gamma}, {epsilon}")
        self.actions = tuple(actions)
        self.alpha, self.gamma, self.epsilon, self.initial = alpha, gamma, epsilon, initial
        # Actions whose value is known before trying them (STOP ends the episode with nothing: 0), so
        # optimism about the untried ones is not optimism about stopping.
        self.known = dict(known or {})
        for a in self.known:
            self._index(a)
        self._initial = np.array([self.known.get(a, initial) for a in self.actions], float)
        self.q_: dict[State, np.ndarray] = {}

    def _index(self, action: str) -> int:
        try:
            return self.actions.index(action)
        except ValueError:
            raise ControlBasisError(f"unknown action {action!r}; actions: {list(self.actions)}") from None

    def values(self, state: Sequence[str]) -> np.ndarray:
        state = tuple(state)
        if state not in self.q_:
            self.q_[state] = self._initial.copy()
        return self.q_[state]

    def value_dict(self, state: Sequence[str]) -> dict[str, float]:
        return {a: float(v) for a, v in zip(self.actions, self.values(state), strict=True)}

    def greedy(self, state: Sequence[str], rng: np.random.Generator | None = None) -> str:
        """The best action; ties are broken by `rng` (the first of them without one)."""
        q = self.values(state)
        best = np.flatnonzero(q >= q.max() - 1e-12)
        return self.actions[int(best[0] if rng is None else rng.choice(best))]

    def choose(self, state: Sequence[str], rng: np.random.Generator, explore: bool = True) -> tuple[str, bool]:
        """ε-greedy: (action, whether it was an exploratory draw)."""
        if explore and rng.random() < self.epsilon:
            return self.actions[int(rng.integers(len(self.actions)))], True
        return self.greedy(state, rng), False

    def update(self, state, action: str, reward: float, next_state=None, terminal: bool = False) -> float:
        """One Q-learning backup; returns the TD error."""
        q = self.values(state)
        i = self._index(action)
        future = 0.0 if terminal or next_state is None else float(self.values(next_state).max())
        delta = reward + self.gamma * future - q[i]
        q[i] += self.alpha * delta
        return float(delta)

    def add_predicate(self, values: Sequence[str] = ("-", "0", "1"), floor: float | None = None) -> None:
        """Append a predicate to every state (a new monitor, Algorithm 1 step 4). Each refined state starts
        from the values of the state it refines, so re-learning only corrects where the split matters.
        With `floor`, a value below it is raised to it (known values aside): an action the coarse state
        learned to avoid (reaching, when the ball was beyond reach half the time) gets tried again in the
        refined states, where it may pay."""
        lift = np.array([a not in self.known for a in self.actions])
        out = {}
        for s, q in self.q_.items():
            q = q.copy() if floor is None else np.where(lift, np.maximum(q, floor), q)
            out.update({(*s, v): q.copy() for v in values})
        self.q_ = out

    def state_dict(self) -> dict[str, Any]:
        return {
            "actions": list(self.actions),
            "alpha": self.alpha,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "initial": self.initial,
            "known": dict(self.known),
            "q": [[list(s), [float(v) for v in q]] for s, q in self.q_.items()],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if list(state["actions"]) != list(self.actions):
            raise ControlBasisError(f"saved actions {state['actions']} differ from {list(self.actions)}")
        self.alpha, self.gamma, self.epsilon = state["alpha"], state["gamma"], state["epsilon"]
        self.initial, self.known = state["initial"], dict(state.get("known", {}))
        self._initial = np.array([self.known.get(a, self.initial) for a in self.actions], float)
        self.q_ = {tuple(s): np.array(q, float) for s, q in state["q"]}
