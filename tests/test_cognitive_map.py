"""Seed 002's cognitive map: eq. 1 activity, recruitment, transitions, eq. 3, propagation, the reversal."""

import json
import subprocess
import sys

import numpy as np
import pytest

from learning.cognitive_map.graph import CognitiveMap, CognitiveMapError, ProprioceptionEncoder

N = 8
DT = 0.01


def point(k: int) -> np.ndarray:
    """Well-separated inputs: state k has component k % N at 1 and the rest at k / 100."""
    e = np.full(N, k / 100.0)
    e[k % N] = 1.0
    return e


def hand_built(edges, n_states, **params) -> CognitiveMap:
    """A map whose states 0 … n_states−1 are point(k) and whose transitions are `edges`, in that order."""
    m = CognitiveMap(N, vigilance=0.05, **params)
    for k in range(n_states):
        m.reset_trajectory()
        m.observe(point(k))
    for i, j in edges:
        m.reset_trajectory()
        m.observe(point(i))
        m.observe(point(j))
    assert m.n_states == n_states and m.transitions_ == list(edges)
    m.reset_trajectory()
    return m


def traverse(m: CognitiveMap, path) -> None:
    m.reset_trajectory()
    for k in path:
        m.observe(point(k))


def show_card(m: CognitiveMap, seconds: float = 1.0) -> None:
    for _ in range(round(seconds / DT)):
        m.learn_goals(1.0, DT)


# -- eq. 1 and recruitment -------------------------------------------------------------------------
def test_activity_is_eq1():
    m = CognitiveMap(3, vigilance=0.01)
    m.observe(np.array([0.2, 0.4, 0.6]))
    m.observe(np.array([1.0, 0.0, 0.5]))
    np.testing.assert_allclose(
        m.activity(np.array([0.3, 0.1, 0.6])), [1 - (0.1 + 0.3 + 0.0) / 3, 1 - (0.7 + 0.1 + 0.1) / 3]
    )


def test_recruitment_beyond_vigilance_on_some_input_and_not_within():
    m = CognitiveMap(N, vigilance=0.1)
    base = np.full(N, 0.5)
    assert m.observe(base).recruited  # the first input always recruits
    within = base + 0.09  # every input differs by less than λ: the same state, however many inputs moved
    step = m.observe(within)
    assert not step.recruited and step.winner == 0 and m.n_states == 1
    beyond = base.copy()
    beyond[3] += 0.11  # one input beyond λ: a new state with that prototype
    step = m.observe(beyond)
    assert step.recruited and step.winner == 1
    np.testing.assert_array_equal(m.prototypes_[1], beyond)
    np.testing.assert_array_equal(m.prototypes_[0], base)  # prototypes are not moved afterwards


def test_no_recruitment_when_not_learning():
    m = CognitiveMap(N, vigilance=0.1)
    m.observe(point(0))
    assert not m.observe(point(1), learn=False).recruited and m.n_states == 1
    with pytest.raises(CognitiveMapError, match="no state"):
        CognitiveMap(N).observe(point(0), learn=False)


def test_the_winner_is_the_most_active_state():
    m = hand_built([], 4)
    for k in range(4):
        e = point(k) + 0.01
        assert m.observe(e, learn=False).winner == int(np.argmax(m.activity(e))) == k


# -- transitions -----------------------------------------------------------------------------------
def test_transitions_are_learned_on_a_change_of_winner_and_only_then():
    m = CognitiveMap(N, vigilance=0.1)
    a, b = point(0), point(1)
    for e in (a, a + 0.02, a - 0.03, a):
        step = m.observe(e)
        assert step.transition is None
    assert m.transitions_ == []
    step = m.observe(b)
    assert step.recruited and step.new_transition and m.transitions_ == [(0, 1)]
    np.testing.assert_array_equal(m.target_prototype(step.transition), b)  # the target state's prototype
    assert m.observe(b + 0.01).transition is None  # staying in b learns nothing
    step = m.observe(a)
    assert step.new_transition and m.transitions_ == [(0, 1), (1, 0)]  # transitions are directed
    step = m.observe(b)
    assert step.transition == 0 and not step.new_transition and m.current_transition_ == 0  # reused, not duplicated
    assert m.transition_index("0->1") == 0 and m.transition_index((1, 0)) == 1


# -- eq. 3 -----------------------------------------------------------------------------------------
def euler_reference(W0, alpha, gamma, x_trans, seconds, h=1e-5):
    W = W0
    for _ in range(round(seconds / h)):
        W = max(W + h * (alpha * (1 - W) * x_trans - gamma), 0.0)
    return W


@pytest.mark.parametrize(("alpha", "gamma"), [(1.0, 0.1), (0.5, 0.05), (3.0, 0.6)])
def test_rewarded_transition_rises_towards_one_minus_gamma_over_alpha(alpha, gamma):
    m = hand_built([(0, 1), (1, 2)], 3, alpha=alpha, gamma=gamma)
    m.see_colour("red")
    traverse(m, [1, 2])  # the transition just performed is 1->2
    W = []
    for _ in range(300):
        m.learn_goals(1.0, DT)
        W.append(m.goal_weights_["red"][1])
    t = DT * np.arange(1, 301)
    w_ss = 1 - gamma / alpha
    np.testing.assert_allclose(W, w_ss * (1 - np.exp(-alpha * t)), rtol=1e-12, atol=1e-12)  # closed form
    assert W[0] / DT == pytest.approx(alpha - gamma, rel=0.02)  # the initial rate dW/dt = α − γ
    assert W[99] == pytest.approx(euler_reference(0.0, alpha, gamma, 1.0, 1.0), abs=1e-4)
    show_card(m, 40.0 / alpha)
    assert m.goal_weights_["red"][1] == pytest.approx(w_ss, abs=1e-12)
    assert m.goal_weights_["green"][1] == 0.0  # the inactive goal learns nothing


def test_no_reward_changes_nothing():
    m = hand_built([(0, 1), (1, 2)], 3)
    m.see_colour("red")
    m.goal_weights_["red"][:] = [0.4, 0.7]
    traverse(m, [1, 2])
    for _ in range(100):
        m.learn_goals(0.0, DT)
    np.testing.assert_array_equal(m.goal_weights_["red"], [0.4, 0.7])


def test_competing_transition_decays_by_gamma_while_the_other_is_rewarded():
    m = hand_built([(0, 1), (0, 2)], 3, alpha=1.0, gamma=0.1)
    m.see_colour("red")
    m.goal_weights_["red"][:] = [0.8, 0.0]
    traverse(m, [0, 2])
    show_card(m, 2.0)
    assert m.goal_weights_["red"][0] == pytest.approx(0.8 - 0.1 * 2.0)  # −γ per second of reward
    assert m.goal_weights_["red"][0] == pytest.approx(euler_reference(0.8, 1.0, 0.1, 0.0, 2.0), abs=1e-6)
    show_card(m, 10.0)
    assert m.goal_weights_["red"][0] == 0.0  # clipped at zero


# -- propagation and selection ---------------------------------------------------------------------
def test_potentials_fall_by_w_per_link_from_the_goal():
    m = hand_built([(0, 1), (1, 2), (2, 3)], 4, link_weight=0.8)
    m.see_colour("red")
    m.set_goal_weight("red", 2, 0.9)  # the goal transition 2->3
    np.testing.assert_allclose(list(m.transition_potentials().values()), [0.8**2 * 0.9, 0.8 * 0.9, 0.9])
    assert m.transition_potentials(["1->2"]) == {"1->2": pytest.approx(0.72)}
    m.see_colour("green")  # the goal is not active: nothing is propagated
    assert not any(m.potentials())


def test_max_operator_picks_the_shortest_path():
    # 0->1->2->3->5 (four links) and 0->4->3->5 (three links) to the goal transition 3->5
    edges = [(0, 1), (1, 2), (2, 3), (3, 5), (0, 4), (4, 3)]
    m = hand_built(edges, 6, link_weight=0.9)
    m.see_colour("red")
    m.set_goal_weight("red", 3, 1.0)
    P = m.transition_potentials()
    assert P["0->4"] == pytest.approx(0.9**2) and P["0->1"] == pytest.approx(0.9**3)
    assert P["2->3"] == P["4->3"] == pytest.approx(0.9)
    assert m.select(0) == m.transition_index("0->4")
    assert m.select(5) is None  # no way on from the goal's end


def test_selection_starts_the_shortest_path_to_the_strongest_goal():
    # from 0: two links to a goal worth 0.9 (via 1), one link to a goal worth 0.5 (via 3), a dead end (via 5)
    edges = [(0, 1), (1, 2), (2, 6), (0, 3), (3, 4), (0, 5)]
    m = hand_built(edges, 7, link_weight=0.9)
    m.see_colour("red")
    m.set_goal_weight("red", 2, 0.9)  # 2->6
    m.set_goal_weight("red", 4, 0.5)  # 3->4
    P = m.outgoing_potentials(0)
    assert pytest.approx({"0->1": 0.9**2 * 0.9, "0->3": 0.9 * 0.5, "0->5": 0.0}) == P
    assert m.select(0) == m.transition_index("0->1")
    m.set_goal_weight("red", 4, 0.85)  # now the nearer goal is the stronger after discounting
    assert m.select(0) == m.transition_index("0->3")


@pytest.mark.parametrize("card_seconds", [0.5, 1.0])
def test_reversal_needs_several_rewards_to_cross(card_seconds):
    """Seed 002 Fig. 5: A is rewarded three times, then B; after the first B reward A still leads, after the
    second B takes precedence (default α, γ, w; the card held up for `card_seconds` after each drop)."""
    # state 0 = A (the bifurcation), 1 = B and 2 = C (the two ways on), 3 and 4 above the boxes, 5 and 6 after the drop
    edges = [(0, 1), (1, 3), (3, 5), (0, 2), (2, 4), (4, 6)]
    m = hand_built(edges, 7)
    m.see_colour("red")
    for _ in range(3):
        traverse(m, [0, 1, 3, 5])
        show_card(m, card_seconds)
    ab, ac = m.transition_index("0->1"), m.transition_index("0->2")
    history = [(m.potentials()[ab], m.potentials()[ac])]
    crossing = None
    for n in range(1, 6):
        traverse(m, [0, 2, 4, 6])
        show_card(m, card_seconds)
        history.append((m.potentials()[ab], m.potentials()[ac]))
        if crossing is None and history[-1][1] > history[-1][0]:
            crossing = n
    print(
        f"reversal ({card_seconds} s card): AB, AC after 3 A rewards then each B reward {np.round(history, 3).tolist()}"
    )
    assert crossing == 2  # as in the seed's Fig. 5 (the brief asks for at most 3)
    assert all(
        a2 < a1 for (a1, _), (a2, _) in zip(history[:4], history[1:4], strict=False)
    )  # A decays a little each time


def test_state_dict_round_trips_exactly_through_json():
    m = hand_built([(0, 1), (1, 2)], 3)
    m.see_colour("green")
    traverse(m, [0, 1])
    show_card(m, 0.37)
    n = CognitiveMap(N)
    n.load_state_dict(json.loads(json.dumps(m.state_dict())))
    assert n.state_dict() == m.state_dict()
    np.testing.assert_array_equal(n.potentials(), m.potentials())
    with pytest.raises(CognitiveMapError, match="inputs"):
        CognitiveMap(5).load_state_dict(m.state_dict())


def test_encoder_normalises_joints_and_reads_the_gripper_inputs():
    enc = ProprioceptionEncoder()
    e = enc.encode(np.array([0.0, 2.168, -2.2218, 0.0, 3.0107]), gripper=-0.08, ir_range=0.03, grip_force=2.0)
    np.testing.assert_allclose(e, [0.5, 1.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    e = enc.encode(np.zeros(5), gripper=0.3, ir_range=-1.0, grip_force=0.2)
    np.testing.assert_array_equal(e[5:], [0.0, 0.0, 0.0])
    arm = np.array([0.3, 1.1, -0.4, 0.2, -1.0])
    np.testing.assert_allclose(enc.arm_configuration(enc.encode(arm, 0.3, -1.0, 0.0)), arm)


def test_grip_is_a_closed_gripper_on_something_not_an_open_finger_brushed():
    enc = ProprioceptionEncoder()
    assert enc.encode(np.zeros(5), gripper=0.05, ir_range=0.05, grip_force=3.0)[enc.GRIP] == 1.0
    # the can falling out of the opened gripper presses a pad: no grip (no state that motion can't reach)
    assert enc.encode(np.zeros(5), gripper=0.30, ir_range=0.05, grip_force=3.0)[enc.GRIP] == 0.0
    assert enc.encode(np.zeros(5), gripper=0.05, ir_range=0.05, grip_force=0.1)[enc.GRIP] == 0.0


def test_the_new_state_prototype_is_the_input_eq2():
    m = CognitiveMap(3, vigilance=0.1)
    first, far = np.array([0.2, 0.4, 0.6]), np.array([0.2, 0.55, 0.6])
    m.observe(first)
    step = m.observe(far)  # 0.15 > λ on one input: a new neuron k with w_k = e
    assert step.recruited and step.winner == 1
    np.testing.assert_array_equal(m.prototypes_, [first, far])
    m.observe(far + 0.05)  # within λ of the winner: its prototype is not moved
    np.testing.assert_array_equal(m.prototypes_[1], far)


@pytest.mark.parametrize(
    "module",
    [
        "learning.cognitive_map.graph",
        "learning.cognitive_map.motor_control",
        "learning.cognitive_map.vision",
        "learning.cognitive_map.learner",
    ],
)
def test_modules_stay_pure(module):
    code = f"import sys, {module}; print('\\n'.join(sys.modules))"
    loaded = set(
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    )
    assert not {"mujoco", "viser", "fastapi", "sim", "studies", "server"} & loaded
