"""Prospective learning (seed 000 §III-E, §IV-B, Figs. 3 and 4): repair a program that fails in a new context.

1. Re-parameterisation first: a program that ends in the unrewarding absorbing state `-` is retried with
   the other resources (the other arm, then both arms); only when every parameterisation has failed is
   the failure the program's own (`Reparameterisation`).
2. From the trials' features F and outcomes, a decision tree with the entropy criterion (C4.5's) finds
   the context feature f_j and the boundary g that predicts failure (g = 0) and success (g = 1):
   `find_context`, a one-split tree per feature, so f_j is the feature of highest information gain.
3. `backtrack`: along the policy's trace to the failure, back to the earliest state from which f_j has
   been observable without a break: there the repair begins.
4. `SubMDP`: a separate Q-learning problem over the available actions whose goal is the transition
   g: 0 → 1 (one unit of reward, the action cost otherwise).
5. `merge`: the sub-policy is spliced into the program at the back-tracked state: while g = 0 there the
   sub-policy acts; once g = 1 the original policy resumes (`MergedProgram`).

Pure: numpy and scikit-learn (imported where used), no simulator, no clock, no disk.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.control_basis.controllers import ControlBasisError
from learning.q_learning import QLearner

State = tuple[str, ...]
FAILED = "-"  # the unrewarding absorbing predicate value


@dataclass(frozen=True)
class ContextBoundary:
    """g on one context feature: 1 (success predicted) on the `success_below` side of `threshold`."""

    feature: str
    index: int
    threshold: float
    success_below: bool
    accuracy: float  # training accuracy of the split
    information_gain: float  # [bits]
    samples: int

    def g(self, value: float | None) -> int | None:
        """1 where the program is predicted to succeed, 0 where it fails, None where f_j is not observed."""
        if value is None or not np.isfinite(value):
            return None
        return int(value <= self.threshold) if self.success_below else int(value > self.threshold)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: a statistic not known (a boundary given, not fitted) is None."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        return {k: None if isinstance(v, float) and not np.isfinite(v) else v for k, v in out.items()}


def _entropy(v: np.ndarray) -> float:
    p = np.array([v.mean(), 1 - v.mean()])
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def find_context(
    features: np.ndarray, labels: Sequence[bool], names: Sequence[str], min_per_class: int = 3, tie: float = 0.05
) -> ContextBoundary | None:
    """f_j and g from trials (F, success): on each feature observed in every trial, the root split of an
    entropy decision tree; the split of highest information gain wins, a later feature having to beat an
    earlier one by more than `tie` [bits] (as Algorithm 1's boundary does: with few trials several
    features may separate them, and F lists the object's position first). None without `min_per_class`
    trials of each outcome or any split."""
    from sklearn.tree import DecisionTreeClassifier  # imported where used: `import learning` stays light

    X, y = np.asarray(features, float), np.asarray(labels, bool)
    if X.ndim != 2 or X.shape != (len(y), len(names)):
        raise ControlBasisError(f"features must be (trials, {len(names)}), got {X.shape} for {len(y)} labels")
    if min(int(y.sum()), int((~y).sum())) < min_per_class:
        return None
    best = None
    for j in np.flatnonzero(np.isfinite(X).all(axis=0)):
        t = DecisionTreeClassifier(criterion="entropy", max_depth=1, random_state=0).fit(X[:, [j]], y).tree_
        if t.node_count < 3:
            continue
        left = X[:, j] <= t.threshold[0]
        gain = _entropy(y) - (left.mean() * _entropy(y[left]) + (~left).mean() * _entropy(y[~left]))
        if best is None or gain > best[0] + tie:
            best = (gain, int(j), float(t.threshold[0]), left)
    if best is None:
        return None
    gain, j, threshold, left = best
    success_below = bool(y[left].mean() > y[~left].mean())
    pred = left if success_below else ~left
    return ContextBoundary(str(names[j]), j, threshold, success_below, float((pred == y).mean()), float(gain), len(y))


class Reparameterisation:
    """The procedural alternatives of a program, tried in order after a failure (000 §III-E (1))."""

    def __init__(self, options: Sequence[str] = ("by_side", "other_arm", "both_arms")):
        if not options:
            raise ControlBasisError("re-parameterisation needs at least one option")
        self.options = tuple(options)
        self.failures: Counter = Counter()  # option -> failures, over all trials
        self.successes: Counter = Counter()

    def next_option(self, tried: Sequence[str]) -> str | None:
        """The first option not yet tried in this trial; None when all failed (the program's `-`)."""
        return next((o for o in self.options if o not in tried), None)

    def record(self, option: str, success: bool) -> None:
        if option not in self.options:
            raise ControlBasisError(f"unknown option {option!r}; options: {list(self.options)}")
        (self.successes if success else self.failures)[option] += 1


def backtrack(trace: Sequence[State], observable: Callable[[State], bool]) -> int | None:
    """The index in `trace` (the policy's states up to the failure) of the earliest state from which the
    context has been observable in every later state; None if it is not observable at the failure."""
    if not trace or not observable(trace[-1]):
        return None
    i = len(trace) - 1
    while i > 0 and observable(trace[i - 1]):
        i -= 1
    return i


class SubMDP:
    """The repair problem: Q-learning over `actions` with the goal g: 0 → 1 (`goal_reward`, `action_cost`
    per action). States are the predicates of the available actions and the monitor of g."""

    def __init__(
        self,
        actions: Sequence[str],
        alpha: float = 0.3,
        gamma: float = 0.9,
        epsilon: float = 0.1,
        initial: float = 0.0,
        goal_reward: float = 1.0,
        action_cost: float = -0.2,
        lam: float = 0.0,
    ):
        self.q = QLearner(actions, alpha, gamma, epsilon, initial)
        self.goal_reward, self.action_cost, self.lam = goal_reward, action_cost, lam
        self.successors: dict[tuple[State, str], Counter] = {}
        self.trace: list[tuple[State, str]] = []  # Watkins' Q(λ): the greedy pairs of this episode so far

    @property
    def actions(self) -> tuple[str, ...]:
        return self.q.actions

    def reward(self, g_before: int | None, g_after: int | None) -> float:
        goal = g_before == 0 and g_after == 1
        return self.action_cost + (self.goal_reward if goal else 0.0)

    def choose(self, state: State, rng: np.random.Generator, explore: bool = True) -> tuple[str, bool]:
        return self.q.choose(state, rng, explore)

    def begin_episode(self) -> None:
        self.trace = []

    def update(
        self, s: State, a: str, r: float, s2: State, goal: bool, learn: bool = True, explored: bool = False
    ) -> None:
        """One backup of (s, a); with λ > 0 its TD error also reaches the earlier pairs of the episode,
        (γλ)^k for the pair k steps back (Watkins: an exploratory action cuts the trace)."""
        self.successors.setdefault((tuple(s), a), Counter())["goal" if goal else tuple(s2)] += 1
        if not learn:
            return
        if explored:
            self.trace = []
        delta = self.q.update(s, a, r, s2, terminal=goal)
        if self.lam > 0:
            w = 1.0
            for ps, pa in reversed(self.trace):
                w *= self.q.gamma * self.lam
                self.q.values(ps)[self.q.actions.index(pa)] += self.q.alpha * delta * w
            self.trace.append((tuple(s), a))

    def greedy_policy(self, start: State, max_len: int = 6, through_goal: bool = False) -> list[str]:
        """The greedy actions from `start` along each pair's most frequent successor; with `through_goal`,
        along the most frequent successor other than the goal (the cycle the policy keeps up while the
        goal has not come, 000 Figs. 5 and 9)."""
        s, out = tuple(start), []
        for _ in range(max_len):
            a = self.q.greedy(s)
            out.append(a)
            seen = Counter(self.successors.get((s, a), {}))
            if through_goal:
                seen.pop("goal", None)
            if not seen:
                break
            nxt = seen.most_common(1)[0][0]
            if nxt == "goal":
                break
            s = nxt
        return out

    def policy(self) -> dict[State, str]:
        return {s: self.q.greedy(s) for s in self.q.q_}

    def state_dict(self) -> dict[str, Any]:
        return {
            "q": self.q.state_dict(),
            "successors": [[list(s), a, [[n if n == "goal" else list(n), k] for n, k in c.items()]]
                           for (s, a), c in self.successors.items()],
        }  # fmt: skip

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.successors = {
            (tuple(s), a): Counter({(n if n == "goal" else tuple(n)): k for n, k in c})
            for s, a, c in state["successors"]
        }


@dataclass(frozen=True)
class Program:
    """A learned program as a policy over predicate states and the successor each step led to."""

    name: str
    policy: Mapping[State, str]
    successors: Mapping[tuple[State, str], State]
    start: State

    def trace(self, start: State | None = None, max_len: int = 20) -> list[State]:
        """The states the policy passes through from `start` until a state without a policy or successor."""
        s, out = tuple(start or self.start), []
        for _ in range(max_len):
            out.append(s)
            a = self.policy.get(s)
            if a is None or (s, a) not in self.successors:
                break
            s = tuple(self.successors[(s, a)])
        return out


@dataclass
class MergedProgram:
    """The program with the sub-policy spliced in at `entry` (000 Fig. 3, right): in the entry state the
    sub-policy acts while g = 0; with g = 1 the original policy goes on."""

    program: Program
    entry: State
    sub_policy: dict[State, str]
    sub_start: State
    log: list[str] = field(default_factory=list)

    def action(self, state: State, g: int | None, sub_state: State | None = None) -> str | None:
        if tuple(state) == tuple(self.entry) and g == 0:
            return self.sub_policy.get(tuple(sub_state or self.sub_start))
        return self.program.policy.get(tuple(state))

    def describe(self) -> list[str]:
        """The merged program in words: the original steps, the repair inserted at the entry state."""
        out = []
        for s in self.program.trace():
            if tuple(s) == tuple(self.entry):
                out.append(f"repair while g = 0: {sorted(set(self.sub_policy.values()))}")
            a = self.program.policy.get(tuple(s))
            if a is not None:
                out.append(a)
        return out


def merge(program: Program, entry: State, sub: SubMDP, sub_start: State) -> MergedProgram:
    """Splice the sub-MDP's greedy policy into `program` at `entry` (a state of its trace)."""
    if tuple(entry) not in (tuple(s) for s in program.trace()):
        raise ControlBasisError(f"entry state {entry} is not on the program's trace {program.trace()}")
    return MergedProgram(program, tuple(entry), sub.policy(), tuple(sub_start))
