"""Algorithm 1 of 001: uncover hidden state from the entropy of transitions and a boundary in feature space.

1. Q-learning finds π* for the current state representation (the learner).
2. While π* runs, the distribution of outcomes of each state×action pair is kept over a window; a pair
   whose entropy rises above `threshold` [bits] (after `min_visits`) triggers. An outcome is the next
   state, except that a monitor predicate that was undefined (-) before the action reads "?": a monitor
   that merely becomes defined observed the context (a search that finds the ball sometimes within
   reach and sometimes not has one outcome), while one that changes from 0 to 1 saw the world change
   (the ball, out of reach, brought within it while the robot reached).
3. The episodes (ε-greedy π*) give samples (F, l): F at the first decision of an episode that takes a
   pair, l = + when the episode then reached a goal. Every pair keeps its last `max_samples`, so the
   data set D of a triggered pair starts with the trials that made its outcomes uncertain (001 used the
   ten episodes 35-45, whose own outcomes had changed), and grows until a boundary is found; it is first
   fitted `min_new` trials after the trigger, with at least `min_per_class` samples of each label.
4. A linear SVM on each feature of F alone gives a boundary g; the best-separating one (leave-one-out)
   becomes a monitor whose predicate (1 on g's + side, 0 on the other, - where the feature is undefined)
   is appended to the state. A boundary on a feature that already has one replaces it (a refinement: an
   imprecise first boundary leaves the pairs near it stochastic, and their samples place it better).
   A pair whose D reaches `max_samples` new samples without a boundary is set aside for `window` visits.
5. Back to 1 with a fresh transition model.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from learning.control_basis.controllers import ControlBasisError, Monitor

State = tuple[str, ...]


def entropy_bits(counts: Sequence[float]) -> float:
    p = np.asarray([c for c in counts if c > 0], float)
    if not len(p):
        return 0.0
    p = p / p.sum()
    return float(-(p * np.log2(p)).sum() + 0.0)


class TransitionModel:
    """Next-state outcomes of each state×action pair, the last `window` of them."""

    def __init__(self, window: int = 30):
        self.window = window
        self.outcomes: dict[tuple[State, str], deque[State]] = {}

    def record(self, state: Sequence[str], action: str, next_state: Sequence[str]) -> None:
        key = (tuple(state), action)
        self.outcomes.setdefault(key, deque(maxlen=self.window)).append(tuple(next_state))

    def visits(self, state, action) -> int:
        return len(self.outcomes.get((tuple(state), action), ()))

    def distribution(self, state, action) -> dict[State, float]:
        c = Counter(self.outcomes.get((tuple(state), action), ()))
        n = sum(c.values())
        return {s: k / n for s, k in c.items()}

    def entropy(self, state, action) -> float:
        return entropy_bits(list(Counter(self.outcomes.get((tuple(state), action), ())).values()))


@dataclass(frozen=True)
class DecisionBoundary:
    """g on one feature of F: the + side (where goals follow) is below `threshold` if `positive_below`."""

    feature: str
    index: int
    threshold: float
    positive_below: bool
    accuracy: float  # leave-one-out balanced accuracy on the samples it was fitted to
    samples: int

    def positive(self, value: float) -> bool:
        return bool(value < self.threshold) if self.positive_below else bool(value > self.threshold)

    def monitor(self) -> Monitor:
        """φ_m for g: reads the feature from the percept's F; undefined (NaN) → -."""

        def sigma(ctx: Any) -> float | None:
            v = float(ctx.percept.features[self.index]) if ctx.percept is not None else np.nan
            return None if not np.isfinite(v) else v

        side = "<" if self.positive_below else ">"
        return Monitor(f"g:{self.feature}{side}{self.threshold:.3f}", sigma, self.positive)


def _balanced_accuracy(pred: np.ndarray, t: np.ndarray) -> float:
    return float(0.5 * ((pred & t).sum() / t.sum() + (~pred & ~t).sum() / (~t).sum()))


def fit_boundary(
    features: np.ndarray,
    labels: Sequence[bool],
    names: Sequence[str],
    C: float = 10.0,
    min_per_class: int = 3,
    tie: float = 0.05,
) -> DecisionBoundary | None:
    """The linear SVM boundary on the single feature that separates the labels best, judged by the
    leave-one-out balanced accuracy (so that a feature which isolates one odd sample does not win); a
    later feature must beat an earlier one by more than `tie`. None when no feature has `min_per_class`
    of each label among its defined values."""
    from sklearn.svm import SVC  # scikit-learn is imported where it is used: `import learning` stays light

    X, y = np.asarray(features, float), np.asarray(labels, bool)
    if X.ndim != 2 or X.shape != (len(y), len(names)):
        raise ControlBasisError(f"features must be (samples, {len(names)}), got {X.shape} for {len(y)} labels")
    best = None
    for j, name in enumerate(names):
        ok = np.isfinite(X[:, j])
        x, t = X[ok, j], y[ok]
        if min(t.sum(), (~t).sum()) < min_per_class or np.ptp(x) == 0:
            continue
        z = ((x - x.mean()) / x.std())[:, None]
        loo = np.array(
            [
                SVC(kernel="linear", C=C).fit(np.delete(z, i, 0), np.delete(t, i)).predict(z[i : i + 1])[0]
                for i in range(len(t))
            ],
            bool,
        )
        acc = _balanced_accuracy(loo, t)
        if best is not None and acc <= best[0] + tie:
            continue
        svm = SVC(kernel="linear", C=C).fit(z, t)
        w, b = float(svm.coef_[0, 0]), float(svm.intercept_[0])
        if w != 0:
            best = (acc, DecisionBoundary(name, j, float(x.mean() - x.std() * b / w), w < 0, acc, int(ok.sum())))
    return None if best is None else best[1]


class HiddenStateDiscovery:
    """Steps 2–4 of Algorithm 1. Phases: "watching" the entropy, "collecting" samples for a triggered pair."""

    def __init__(
        self,
        feature_names: Sequence[str],
        threshold: float = 0.5,
        min_visits: int = 8,
        samples_needed: int = 10,
        max_samples: int = 40,
        min_accuracy: float = 0.8,
        window: int = 30,
        C: float = 10.0,
        min_per_class: int = 3,
        min_new: int = 1,
    ):
        self.feature_names = tuple(feature_names)
        self.threshold, self.min_visits, self.window, self.C = threshold, min_visits, window, C
        self.samples_needed, self.max_samples, self.min_accuracy = samples_needed, max_samples, min_accuracy
        self.min_per_class = min_per_class
        self.min_new = min_new  # trials of a triggered pair after its trigger before D is fitted (step 3)
        self.transitions = TransitionModel(window)
        self.triggered: dict[tuple[State, str], int] = {}  # uncertain pairs -> their samples since then
        self.history: dict[tuple[State, str], deque[tuple[list[float], bool]]] = {}
        self.boundaries: list[DecisionBoundary] = []
        self.version = 0  # boundaries adopted so far, refinements included: the classifier version
        self.given_up: dict[tuple[State, str], int] = {}  # pair -> its visits when it was set aside
        self.adopted: list[dict[str, Any]] = []  # each adoption: the boundary, its trigger and data set
        self._episode: dict[tuple[State, str], np.ndarray] = {}

    @property
    def samples(self) -> list[tuple[list[float], bool]]:
        """D of the (first) triggered pair (empty while watching)."""
        return [] if self.trigger is None else list(self.history.get(self.trigger, ()))

    @property
    def trigger(self) -> tuple[State, str] | None:
        return next(iter(self.triggered), None)

    @property
    def phase(self) -> str:
        return "collecting" if self.triggered else "watching"

    def triggers(self, state, action) -> bool:
        key = (tuple(state), action)
        visits = self.transitions.visits(*key)
        if key in self.given_up:
            if visits - self.given_up[key] < self.window:
                return False
            del self.given_up[key]
        return visits >= self.min_visits and self.transitions.entropy(*key) > self.threshold

    def outcome(self, state, next_state) -> State:
        """The next state, with the monitors that were undefined before the action read as "?"."""
        state, next_state = tuple(state), tuple(next_state)
        first = len(next_state) - len(self.boundaries)
        return tuple("?" if first <= i < len(state) and state[i] == "-" else p for i, p in enumerate(next_state))

    def observe(self, state, action: str, next_state) -> None:
        key = (tuple(state), action)
        self.transitions.record(state, action, self.outcome(state, next_state))
        if key not in self.triggered and self.triggers(state, action):
            self.triggered[key] = 0  # several pairs may be uncertain at once: each collects its D

    def decision(self, state, action: str, features: np.ndarray) -> None:
        """Called at each decision: keeps F of the first decision of the episode that takes each pair."""
        self._episode.setdefault((tuple(state), action), np.array(features, float))

    def end_episode(self, goal: bool) -> DecisionBoundary | None:
        """Label the episode's samples (+ when it reached a goal); the boundary when one is adopted (appended
        to `boundaries`, or replacing the one on the same feature)."""
        episode, self._episode = self._episode, {}
        for key, F in episode.items():
            self.history.setdefault(key, deque(maxlen=self.max_samples)).append(([float(v) for v in F], bool(goal)))
        for key in [k for k in self.triggered if k in episode]:
            self.triggered[key] += 1
            D = list(self.history[key])
            b = None
            if len(D) >= self.samples_needed and self.triggered[key] >= self.min_new:
                X = np.array([f for f, _ in D])
                b = fit_boundary(X, [lab for _, lab in D], self.feature_names, self.C, self.min_per_class)
            if b is not None and b.accuracy >= self.min_accuracy:
                return self._adopt(b, key, D)
            if self.triggered[key] >= self.max_samples:  # nothing in F explains this pair's outcomes
                self.given_up[key] = self.transitions.visits(*key)
                del self.triggered[key]
        return None

    def _adopt(self, b: DecisionBoundary, key: tuple[State, str], D) -> DecisionBoundary:
        same = [i for i, old in enumerate(self.boundaries) if old.feature == b.feature]
        if same:
            self.boundaries[same[0]] = b
        else:
            self.boundaries.append(b)
        self.version += 1
        self.adopted.append(
            {
                "boundary": asdict(b),
                "trigger": [list(key[0]), key[1]],
                "samples": [[[v if np.isfinite(v) else None for v in f], lab] for f, lab in D],
            }
        )
        self.triggered = {}
        self.transitions = TransitionModel(self.window)  # the state representation changes
        return b

    def state_dict(self) -> dict[str, Any]:
        def json_f(f):
            return [v if np.isfinite(v) else None for v in f]  # strict JSON

        return {
            "version": self.version,
            "triggered": [[list(s), a, n] for (s, a), n in self.triggered.items()],
            "history": [[list(s), a, [[json_f(f), lab] for f, lab in d]] for (s, a), d in self.history.items()],
            "boundaries": [asdict(b) for b in self.boundaries],
            "adopted": self.adopted,
            "given_up": [[list(s), a, n] for (s, a), n in self.given_up.items()],
            "transitions": [[list(s), a, [list(n) for n in q]] for (s, a), q in self.transitions.outcomes.items()],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version = state["version"]
        self.triggered = {(tuple(s), a): int(n) for s, a, n in state["triggered"]}
        self.history = {
            (tuple(s), a): deque(
                [([np.nan if v is None else float(v) for v in f], bool(lab)) for f, lab in d], maxlen=self.max_samples
            )
            for s, a, d in state["history"]
        }
        self.boundaries = [DecisionBoundary(**b) for b in state["boundaries"]]
        self.adopted = list(state.get("adopted", []))
        self.given_up = {(tuple(s), a): int(n) for s, a, n in state["given_up"]}
        self.transitions = TransitionModel(self.window)
        for s, a, outcomes in state["transitions"]:
            for n in outcomes:
                self.transitions.record(s, a, n)
