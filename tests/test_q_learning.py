"""Q-learning: one backup by hand, ε-greedy rates, the search-reach-grasp chain of 001 stage 1, persistence."""

import json

import numpy as np
import pytest

from learning.control_basis.controllers import ControlBasisError
from learning.q_learning import IntrinsicReward, QLearner

ACTIONS = ("search_track", "reach", "grasp", "stop")
START = ("X", "X", "X")  # (p_search_track, p_grasp, p_reach)
R = IntrinsicReward()


def chain_step(state, action):
    """001 stage 1 as a deterministic MDP: +1 for finding the ball, +1 for touching it in a grasp, −0.2 per
    action; reaching needs the ball found, grasping needs the hand at the ball; the grasp ends the episode."""
    st, g, r = state
    if action == "stop":
        return state, 0.0, True
    if action == "search_track":
        return ("1", g, r), R.events(new_regions=st != "1") + R.action_cost, False
    if action == "reach":
        return (st, g, "1" if st == "1" else "-"), R.action_cost, False
    if r == "1":
        return (st, "1", r), R.events(tactile_events=1) + R.action_cost, True
    return (st, "-", r), R.action_cost, False


def greedy_rollout(q, start=START, steps=6):
    s, seq = start, []
    for _ in range(steps):
        a = q.greedy(s)
        seq.append(a)
        s, _, done = chain_step(s, a)
        if done:
            break
    return seq


def train(q, rng, episodes, max_actions=6):
    returns = []
    for _ in range(episodes):
        s, total = START, 0.0
        for _ in range(max_actions):
            a, _ = q.choose(s, rng)
            s2, r, done = chain_step(s, a)
            q.update(s, a, r, s2, terminal=done)
            s, total = s2, total + r
            if done:
                break
        returns.append(total)
    return returns


def test_one_backup_matches_the_hand_computed_value():
    q = QLearner(("a", "b"), alpha=0.5, gamma=0.9)
    q.q_[("1",)] = np.array([1.0, 2.0])
    q.q_[("0",)] = np.array([0.4, 0.0])
    delta = q.update(("0",), "a", 1.0, ("1",))
    assert delta == pytest.approx(1.0 + 0.9 * 2.0 - 0.4)
    assert q.values(("0",))[0] == pytest.approx(0.4 + 0.5 * (1.0 + 1.8 - 0.4))  # 1.6
    q.update(("0",), "b", -0.2, ("1",), terminal=True)
    assert q.values(("0",))[1] == pytest.approx(0.5 * -0.2)


def test_epsilon_greedy_explores_at_rate_epsilon_and_breaks_ties_at_random():
    q = QLearner(ACTIONS, epsilon=0.1)
    q.q_[START] = np.array([0.0, 1.0, 0.0, 0.0])
    rng = np.random.default_rng(0)
    draws = [q.choose(START, rng) for _ in range(20000)]
    assert np.mean([e for _, e in draws]) == pytest.approx(0.1, abs=0.01)
    assert all(a == "reach" for a, e in draws if not e)
    assert all(q.choose(START, rng, explore=False) == ("reach", False) for _ in range(100))
    ties = {q.greedy(("0", "0", "0"), rng) for _ in range(200)}
    assert ties == set(ACTIONS)


@pytest.mark.parametrize("seed", range(5))
def test_the_greedy_policy_learns_search_reach_grasp_on_the_stage_1_chain(seed):
    """Untried actions start at 0.5, a little above stopping (0): without that optimism, ε = 0.1 rarely
    gets past "search, then stop" (0.8), which the −0.2 costs make look better early than reaching."""
    q = QLearner(ACTIONS, alpha=0.3, gamma=0.9, epsilon=0.1, initial=0.5)
    rng = np.random.default_rng(seed)
    returns = train(q, rng, 15)
    assert greedy_rollout(q) == ["search_track", "reach", "grasp"]  # 001: "about ten trials"
    returns += train(q, rng, 45)
    assert greedy_rollout(q) == ["search_track", "reach", "grasp"]
    assert np.mean(returns[-10:]) > 1.0  # 1 + 1 − 3 × 0.2 = 1.4 when optimal
    v = q.value_dict(START)
    assert v["search_track"] == max(v.values())


def test_seeded_learning_is_deterministic():
    a, b = QLearner(ACTIONS), QLearner(ACTIONS)
    train(a, np.random.default_rng(3), 20)
    train(b, np.random.default_rng(3), 20)
    assert a.state_dict() == b.state_dict()


def test_a_new_predicate_refines_every_state_with_its_values():
    q = QLearner(ACTIONS)
    q.q_[("1", "X", "X")] = np.array([0.1, 0.5, -0.2, 0.0])
    q.add_predicate()
    assert set(q.q_) == {("1", "X", "X", v) for v in "-01"}
    for v in "-01":
        np.testing.assert_allclose(q.values(("1", "X", "X", v)), (0.1, 0.5, -0.2, 0.0))
    q.values(("1", "X", "X", "0"))[1] = -1.0
    assert q.values(("1", "X", "X", "1"))[1] == 0.5  # copies, not views


def test_state_dict_round_trips_through_json():
    q = QLearner(ACTIONS)
    train(q, np.random.default_rng(1), 5)
    r = QLearner(ACTIONS)
    r.load_state_dict(json.loads(json.dumps(q.state_dict(), allow_nan=False)))
    assert r.state_dict() == q.state_dict()
    with pytest.raises(ControlBasisError, match="actions"):
        QLearner(("a",)).load_state_dict(q.state_dict())


def test_bad_hyperparameters_and_actions_are_refused():
    with pytest.raises(ControlBasisError):
        QLearner(ACTIONS, alpha=1.5)
    with pytest.raises(ControlBasisError):
        QLearner(("a", "a"))
    with pytest.raises(ControlBasisError, match="actions"):
        QLearner(ACTIONS).update(START, "wave", 0.0)


def test_a_known_action_value_is_not_optimistic():
    q = QLearner(ACTIONS, initial=0.5, known={"stop": 0.0})
    assert q.value_dict(START) == {"search_track": 0.5, "reach": 0.5, "grasp": 0.5, "stop": 0.0}
    restored = QLearner(ACTIONS)
    restored.load_state_dict(json.loads(json.dumps(q.state_dict())))
    assert restored.values(("1", "X", "X"))[ACTIONS.index("stop")] == 0.0
    with pytest.raises(ControlBasisError, match="unknown action"):
        QLearner(ACTIONS, known={"jump": 0.0})


def test_a_floor_on_refinement_gives_avoided_actions_another_try_and_keeps_known_values():
    q = QLearner(ACTIONS, initial=0.2, known={"stop": 0.0})
    q.values(START)[:] = [1.0, -0.5, 0.1, 0.0]
    q.add_predicate(floor=0.2)
    np.testing.assert_allclose(q.values((*START, "1")), [1.0, 0.2, 0.2, 0.0])
