"""Prospective learning (000 §III-E): the decision tree's context, re-parameterisation, back-tracking,
the sub-MDP's search for g: 0 -> 1 and the merge of its policy into the program."""

import numpy as np
import pytest

from learning.control_basis.controllers import ControlBasisError
from learning.prospective import (
    MergedProgram,
    Program,
    Reparameterisation,
    SubMDP,
    backtrack,
    find_context,
    merge,
)

NAMES = ("obj_x", "obj_y", "other_area")


def _trials(rng, n=40, limit=1.12):
    x = rng.uniform(0.8, 1.5, n)
    y = rng.uniform(-0.45, 0.45, n)
    area = rng.uniform(0, 0.1, n)
    return np.column_stack((x, y, area)), x < limit


def test_the_tree_finds_the_reach_limit_on_x():
    F, ok = _trials(np.random.default_rng(0))
    c = find_context(F, ok, NAMES)
    assert c.feature == "obj_x" and c.success_below
    assert abs(c.threshold - 1.12) < 0.05 and c.accuracy == 1.0 and c.information_gain > 0.9
    assert c.g(0.9) == 1 and c.g(1.3) == 0 and c.g(None) is None and c.g(float("nan")) is None


def test_the_tree_ignores_unobserved_features_and_needs_both_outcomes():
    F, ok = _trials(np.random.default_rng(1))
    F[3, 1] = np.nan  # y not observed in one trial: the tree uses x and the area only
    assert find_context(F, ok, NAMES).feature == "obj_x"
    assert find_context(F[ok], ok[ok], NAMES) is None
    with pytest.raises(ControlBasisError):
        find_context(F[:, :2], ok, NAMES)


def test_reparameterisation_tries_the_other_arm_then_both():
    r = Reparameterisation()
    assert r.next_option([]) == "by_side"
    assert r.next_option(["by_side"]) == "other_arm"
    assert r.next_option(["by_side", "other_arm"]) == "both_arms"
    assert r.next_option(["by_side", "other_arm", "both_arms"]) is None
    with pytest.raises(ControlBasisError):
        r.record("third_arm", False)


# REACHGRAB over (p_st, p_reach, p_grasp): search, reach, grasp; out of reach the grasp ends in "-".
START, FOUND, REACHED, FAILED = ("X", "X", "X"), ("1", "X", "X"), ("1", "1", "X"), ("1", "1", "-")
REACHGRAB = Program(
    "reachgrab",
    {START: "search_track", FOUND: "reach", REACHED: "grasp"},
    {(START, "search_track"): FOUND, (FOUND, "reach"): REACHED, (REACHED, "grasp"): FAILED},
    START,
)


def test_backtracking_goes_to_the_earliest_state_where_the_position_is_seen():
    trace = REACHGRAB.trace()
    assert trace == [START, FOUND, REACHED, FAILED]

    def seen(s):  # the object's position is known once SEARCH-TRACK found it
        return s[0] == "1"

    assert backtrack(trace, seen) == 1
    # a break in observability: back-tracking stops after it
    assert backtrack([START, FOUND, ("-", "1", "X"), FAILED], seen) == 3
    assert backtrack(trace, lambda s: False) is None


def _gaze_world(rng, sub: SubMDP, explore: bool, episodes: int):
    """A toy person who brings the object after an alternation of gazes (human, then object) and never
    after staring at the object: states (p_st_human, p_st_obj, g)."""
    successes = 0
    for _ in range(episodes):
        s, last, g = ("X", "1", "0"), "st_obj", 0
        for _ in range(6):
            a, _ = sub.choose(s, rng, explore)
            alternated = a == "st_obj" and last == "st_human"
            g2 = 1 if alternated and rng.random() < 0.9 else 0
            s2 = ("1", "X", str(g2)) if a == "st_human" else ("X", "1", str(g2))
            sub.update(s, a, sub.reward(g, g2), s2, goal=g2 == 1, learn=explore)
            s, last, g = s2, a, g2
            if g:
                successes += 1
                break
    return successes


def test_the_sub_mdp_finds_the_alternating_gaze():
    rng = np.random.default_rng(3)
    sub = SubMDP(("st_human", "st_obj"), epsilon=0.2, initial=0.2)
    _gaze_world(rng, sub, True, 60)
    assert sub.greedy_policy(("X", "1", "0"))[:2] == ["st_human", "st_obj"]
    assert _gaze_world(rng, sub, False, 20) >= 15
    assert sub.reward(0, 1) == pytest.approx(0.8) and sub.reward(0, 0) == pytest.approx(-0.2)
    copy = SubMDP(("st_human", "st_obj"))
    copy.load_state_dict(sub.state_dict())
    assert copy.policy() == sub.policy()


def test_the_merge_runs_the_repair_at_the_entry_while_g_is_0():
    rng = np.random.default_rng(4)
    sub = SubMDP(("st_human", "st_obj"), epsilon=0.2, initial=0.2)
    _gaze_world(rng, sub, True, 60)
    merged = merge(REACHGRAB, FOUND, sub, ("X", "1", "0"))
    assert isinstance(merged, MergedProgram)
    assert merged.action(FOUND, 0, ("X", "1", "0")) == "st_human"
    assert merged.action(FOUND, 0, ("1", "X", "0")) == "st_obj"
    assert merged.action(FOUND, 1) == "reach"  # within reach: the original program goes on
    assert merged.action(START, 0) == "search_track"
    assert merged.describe()[:2] == ["search_track", "repair while g = 0: ['st_human', 'st_obj']"]
    with pytest.raises(ControlBasisError):
        merge(REACHGRAB, ("0", "0", "0"), sub, ("X", "1", "0"))


def test_a_tie_between_features_goes_to_the_earlier_one():
    rng = np.random.default_rng(5)
    F, ok = _trials(rng, n=8)
    F[:, 2] = np.where(ok, 0.0, 1.0) + rng.normal(0, 0.01, 8)  # a later feature that separates as well
    c = find_context(F, ok, NAMES)
    assert c.feature == "obj_x" and c.information_gain == pytest.approx(
        find_context(F[:, 2:], ok, NAMES[2:]).information_gain
    )


def test_q_lambda_passes_a_late_goal_back_to_the_gesture_that_caused_it():
    plain, traced = (SubMDP(("st_human", "st_obj"), lam=lam) for lam in (0.0, 0.8))
    path = [(("X", "X", "0"), "st_human"), (("1", "X", "0"), "st_obj"), (("X", "1", "0"), "st_obj")]
    for sub in (plain, traced):
        sub.begin_episode()
        for k, (s, a) in enumerate(path):
            last = k == len(path) - 1
            s2 = ("X", "1", "1") if last else path[k + 1][0]
            sub.update(s, a, sub.reward(0, 1 if last else 0), s2, goal=last)
    first = ("X", "X", "0")
    assert plain.q.value_dict(first)["st_human"] == pytest.approx(0.3 * -0.2)  # one step back: only its cost
    gain = traced.q.value_dict(first)["st_human"] - plain.q.value_dict(first)["st_human"]
    assert gain > 0.05 and traced.q.value_dict(first)["st_human"] > 0  # the help at the end reaches the first look
    traced.begin_episode()
    traced.update(first, "st_obj", -0.2, ("X", "1", "0"), goal=False, explored=True)
    assert traced.trace == [(first, "st_obj")]  # an exploratory action cut the trace
