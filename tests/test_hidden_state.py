"""Algorithm 1: transition entropy and its trigger, the SVM boundary in F, and the monitor that lets
re-learned Q stop reaching for a ball beyond the arm's reach (001 stage 2) on an abstract MDP."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from learning.control_basis.controllers import ControlBasisError, Predicate
from learning.hidden_state import HiddenStateDiscovery, TransitionModel, entropy_bits, fit_boundary
from learning.q_learning import IntrinsicReward, QLearner

ACTIONS = ("search_track", "reach", "grasp", "stop")
NAMES = ("obj_x", "obj_y", "noise", "missing")
REACH_LIMIT = 1.1  # [m], the abstract world's ground truth
R = IntrinsicReward()


def features(x, rng):
    return np.array([x + rng.normal(0, 0.005), rng.uniform(-0.5, 0.5), rng.normal(), np.nan])


def test_entropy_of_deterministic_and_even_outcomes():
    assert entropy_bits([7]) == 0.0 and entropy_bits([]) == 0.0
    assert entropy_bits([5, 5]) == pytest.approx(1.0) and entropy_bits([1, 1, 1, 1]) == pytest.approx(2.0)
    d = HiddenStateDiscovery(NAMES, threshold=0.5, min_visits=8)
    s, a = ("1", "X", "1"), "grasp"
    for _ in range(20):
        d.observe(s, a, ("1", "1", "1"))
    assert d.transitions.entropy(s, a) == 0.0 and not d.triggers(s, a) and d.phase == "watching"
    s = ("1", "X", "X")  # a 50/50 outcome (the ball within reach or not)
    for i in range(20):
        d.observe(s, a, ("1", "1", "1") if i % 2 else ("1", "-", "1"))
        assert d.phase == ("collecting" if i >= 7 else "watching")  # after min_visits
    assert d.transitions.entropy(s, a) == pytest.approx(1.0) and d.triggers(s, a)
    assert d.trigger == (s, a)
    d.decision(s, a, features(1.0, np.random.default_rng(0)))  # collecting: F (with a NaN) and its label
    assert d.end_episode(goal=True) is None and len(d.samples) == 1
    restored = HiddenStateDiscovery(NAMES)
    restored.load_state_dict(json.loads(json.dumps(d.state_dict(), allow_nan=False)))
    assert restored.state_dict() == d.state_dict() and np.isnan(restored.samples[0][0][3])


def test_few_visits_do_not_trigger_and_the_window_forgets():
    t = TransitionModel(window=4)
    for n in ("a", "b", "a", "b", "c", "c", "c", "c"):
        t.record(("s",), "x", (n,))
    assert t.visits(("s",), "x") == 4 and t.entropy(("s",), "x") == 0.0
    d = HiddenStateDiscovery(NAMES, min_visits=8)
    for n in "abab":
        d.observe(("s",), "x", (n,))
    assert d.phase == "watching"


def test_the_svm_boundary_on_the_reach_limit():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.45, 1.55, 120)
    reached = x + rng.normal(0, 0.02, x.size) < REACH_LIMIT  # noisy near the limit
    F = np.array([features(v, rng) for v in x])
    b = fit_boundary(F, reached, NAMES)
    assert b.feature == "obj_x" and b.positive_below
    assert abs(b.threshold - REACH_LIMIT) < 0.03 and b.accuracy > 0.9
    assert b.positive(1.0) and not b.positive(1.2)
    monitor = b.monitor()
    for value, expected in ((0.9, Predicate.CONVERGED), (1.3, Predicate.DESCENDING), (np.nan, Predicate.NO_STIMULUS)):
        percept = SimpleNamespace(features=np.array([value, 0.0, 0.0, np.nan]))
        assert monitor.observe(SimpleNamespace(percept=percept)) is expected
    with pytest.raises(ControlBasisError, match="features"):
        fit_boundary(F[:, :2], reached, NAMES)
    assert fit_boundary(F, np.ones(len(x), bool), NAMES) is None  # one class: nothing to separate


def step(state, action, x):
    """001's task with the ball at x: the reach stalls short of a ball beyond REACH_LIMIT, still reading 1."""
    st, g, r = state[:3]
    if action == "stop":
        return (st, g, r), 0.0, True
    if action == "search_track":
        return ("1", g, r), R.events(new_regions=st != "1") + R.action_cost, False
    if action == "reach":
        return (st, g, "1" if st == "1" else "-"), R.action_cost, False
    if r == "1" and x < REACH_LIMIT:
        return (st, "1", r), R.events(tactile_events=1) + R.action_cost, True
    return (st, "-", r), R.action_cost, False


def episode(q, d, x, rng, learn=True, max_actions=6):
    def full(s):  # the monitors observe the ball's x once SEARCH-TRACK has found it
        return (*s, *(("-" if s[0] != "1" else "1" if b.positive(x) else "0") for b in d.boundaries))

    s, total, goal = ("X", "X", "X"), 0.0, False
    for _ in range(max_actions):
        a, _ = q.choose(full(s), rng, explore=learn)
        if learn:
            d.decision(full(s), a, features(x, rng))
        s2, r, done = step(s, a, x)
        total, goal = total + r, goal or (done and a == "grasp")
        if learn:
            q.update(full(s), a, r, full(s2), terminal=done)
            if a != "stop":
                d.observe(full(s), a, full(s2))
        s = s2
        if done:
            break
    if learn:
        n = len(d.boundaries)
        d.end_episode(goal)
        if len(d.boundaries) > n:  # a new predicate; a refined boundary keeps the state's shape
            q.add_predicate()
    return total


def test_algorithm_1_finds_the_reach_limit_and_the_new_state_stops_failed_reaches():
    rng = np.random.default_rng(4)
    q = QLearner(ACTIONS, alpha=0.3, gamma=0.9, epsilon=0.1, initial=0.5)
    d = HiddenStateDiscovery(NAMES, threshold=0.5, min_visits=8, samples_needed=10)
    for _ in range(30):  # stage 1: always within reach
        episode(q, d, rng.uniform(0.45, 1.0), rng)
    assert d.phase == "watching" and not d.boundaries
    test_x = np.linspace(0.6, 1.6, 40)
    before = np.mean([episode(q, d, x, rng, learn=False) for x in test_x])
    stage2 = 0
    while not d.boundaries and stage2 < 60:  # stage 2: out of reach half the time
        episode(q, d, rng.uniform(0.6, 1.6), rng)
        stage2 += 1
    assert d.boundaries, "the grasp's outcome never became uncertain enough"
    g = d.boundaries[0]
    assert g.feature == "obj_x" and g.positive_below and abs(g.threshold - REACH_LIMIT) < 0.2  # 10 samples
    for _ in range(150):
        episode(q, d, rng.uniform(0.6, 1.6), rng)
    assert len(d.boundaries) == 1 and len(next(iter(q.q_))) == 4  # refined, never duplicated
    assert abs(d.boundaries[0].threshold - REACH_LIMIT) < 0.1
    assert q.greedy(("1", "X", "X", "0")) == "stop" and q.greedy(("1", "X", "X", "1")) == "reach"
    after = np.mean([episode(q, d, x, rng, learn=False) for x in test_x])
    assert after > before + 0.1  # 001 Fig. 4: reward recovers once p5 is in the state
    restored = HiddenStateDiscovery(NAMES)
    restored.load_state_dict(json.loads(json.dumps(d.state_dict(), allow_nan=False)))
    assert restored.state_dict() == d.state_dict()


def test_a_monitor_that_only_becomes_defined_is_no_outcome_but_one_that_changes_is():
    d = HiddenStateDiscovery(NAMES)
    d.boundaries.append(fit_boundary(*_separable(), NAMES))
    assert d.outcome(("X", "X", "X", "-"), ("1", "X", "X", "0")) == ("1", "X", "X", "?")  # search revealed it
    assert d.outcome(("1", "X", "X", "0"), ("1", "X", "1", "1")) == ("1", "X", "1", "1")  # the world changed


def _separable(n=20, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.6, 1.6, n)
    return np.array([features(v, rng) for v in x]), x < REACH_LIMIT


def test_the_data_set_of_a_triggered_pair_starts_with_the_trials_that_made_it_uncertain():
    """001 used episodes 35-45 both to see the grasp's outcome become uncertain and to fit the boundary:
    every pair keeps its recent samples, so a boundary can follow right after the trigger."""
    rng = np.random.default_rng(5)
    d = HiddenStateDiscovery(NAMES, threshold=0.75, min_visits=6, samples_needed=10, window=12)
    s, a = ("1", "X", "1"), "grasp"
    adopted = None
    for i in range(30):
        x = 0.8 if i < 12 else rng.choice([0.9, 1.3])  # always reachable, then half the time not
        d.decision(s, a, features(x, rng))
        d.observe(s, a, ("1", "1" if x < REACH_LIMIT else "-", "1"))
        adopted = d.end_episode(goal=x < REACH_LIMIT) or adopted
        if adopted:
            break
    assert adopted is not None and adopted.feature == "obj_x" and 0.9 < adopted.threshold < 1.3
    assert i < 12 + 10  # within ten trials of the change
    assert d.phase == "watching" and len(d.adopted) == 1 and d.adopted[0]["trigger"] == [list(s), a]


def test_two_uncertain_pairs_collect_at_once_and_one_without_an_explanation_is_set_aside():
    rng = np.random.default_rng(6)
    d = HiddenStateDiscovery(NAMES, threshold=0.75, min_visits=4, samples_needed=6, max_samples=8, window=8)
    noise, signal = (("1", "X", "X"), "search_track"), (("1", "X", "1"), "grasp")
    for i in range(40):
        x = rng.uniform(0.6, 1.6)
        d.decision(*noise, features(x, rng))
        d.observe(*noise, ("1", "X", "X") if rng.random() < 0.5 else ("0", "X", "X"))  # coin flips
        if i >= 10:
            d.decision(*signal, features(x, rng))
            d.observe(*signal, ("1", "1" if x < REACH_LIMIT else "-", "1"))
        if d.end_episode(goal=i >= 10 and x < REACH_LIMIT) is not None:
            break
    assert d.boundaries and d.boundaries[0].feature == "obj_x"
    assert noise in d.given_up or noise not in d.triggered
