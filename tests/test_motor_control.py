"""Seed 002's motor control: inhibition while held, memory, stress and the rest attractor, reflexes."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from learning.cognitive_map.motor_control import (
    GRIPPER_CLOSED,
    GRIPPER_OPEN,
    REST_POSE,
    MotorControl,
    MotorControlError,
)

DT = 0.01
START = np.array([0.3, 1.2, -1.0, -1.0, 0.2])
TARGET = np.array([0.8, 1.0, -0.8, -1.2, 0.0])


@dataclass
class Frame:
    time: float = 0.0
    arm: np.ndarray = field(default_factory=lambda: START.copy())
    gripper: float = GRIPPER_OPEN
    ir: float = -1.0
    force: float = 0.0
    button: bool = False
    held: tuple[str, ...] = ()

    @property
    def joint_pos(self):
        return {"arm": self.arm, "gripper": np.array([self.gripper])}

    @property
    def ir_range(self):
        return {"centre": self.ir}

    @property
    def finger_force(self):
        return {k: self.force / 4 for k in ("left_front", "left_rear", "right_front", "right_rear")}

    @property
    def buttons(self):
        return {"gripper": self.button}


def motor(**kw) -> MotorControl:
    m = MotorControl(**{"max_speed": np.inf, **kw})  # commands jump to their goal unless a test says otherwise
    m.reset(Frame())
    return m


def test_held_arm_inhibits_the_target_and_the_memory_follows_the_hand():
    m = motor()
    moved = START + 0.4
    out = m.step(Frame(arm=moved, held=("arm",)), target=TARGET)
    assert out.mode == "held"
    np.testing.assert_array_equal(out.command["arm"], moved)  # not the map's target
    out = m.step(Frame(arm=moved + 0.1, held=("arm",)), target=TARGET)
    np.testing.assert_array_equal(out.command["arm"], moved + 0.1)
    out = m.step(Frame(arm=moved + 0.1 - 0.02))  # let go: the arm is kept where the person left it
    assert out.mode == "memory"
    np.testing.assert_array_equal(out.command["arm"], moved + 0.1)


def test_a_held_gripper_group_alone_does_not_inhibit_the_arm():
    out = motor().step(Frame(held=("gripper",)), target=TARGET)
    assert out.mode == "target"
    np.testing.assert_array_equal(out.command["arm"], TARGET)


def test_target_is_transmitted_and_the_memory_holds_it_when_it_goes():
    m = motor()
    out = m.step(Frame(), target=TARGET)
    assert out.mode == "target" and out.stress == 0.0
    np.testing.assert_array_equal(out.command["arm"], TARGET)
    for k in range(10):
        out = m.step(Frame(time=(k + 1) * DT, arm=START + 0.01 * k))
        np.testing.assert_array_equal(out.command["arm"], TARGET)
    assert out.mode == "memory"


def test_arm_command_approaches_its_goal_at_max_speed():
    m = motor(max_speed=2.0)
    commands = [m.step(Frame(), target=TARGET, dt=DT).command["arm"] for _ in range(40)]
    np.testing.assert_allclose(commands[0] - START, np.clip(TARGET - START, -0.02, 0.02), atol=1e-12)
    np.testing.assert_allclose(commands[9], START + np.clip(TARGET - START, -0.2, 0.2), atol=1e-12)
    np.testing.assert_array_equal(commands[-1], TARGET)  # 0.5 rad at 2 rad/s: there after 25 steps
    out = m.step(Frame(arm=START, held=("arm",)), target=TARGET)
    np.testing.assert_array_equal(out.command["arm"], START)  # a held arm is never fought


def test_stress_rises_without_command_and_at_threshold_the_arm_returns_to_rest():
    m = motor(stress_rate=0.5, stress_threshold=1.0)  # two seconds
    m.step(Frame(), target=TARGET)
    outs = [m.step(Frame(), dt=DT) for _ in range(250)]
    stress = np.array([o.stress for o in outs])
    assert stress[49] == pytest.approx(0.25) and stress[149] == pytest.approx(0.75)
    first_rest = next(i for i, o in enumerate(outs) if o.mode == "rest")
    assert first_rest == pytest.approx(199, abs=1)
    assert outs[first_rest].events == ("return_to_rest",) and outs[first_rest].stress == 0.0
    np.testing.assert_array_equal(outs[first_rest - 1].command["arm"], TARGET)
    for o in outs[first_rest:]:
        np.testing.assert_array_equal(o.command["arm"], REST_POSE)
    assert m.at_rest(np.array(REST_POSE) + 0.01) and not m.at_rest(TARGET)


def test_a_target_or_a_hand_cancels_the_stress_and_the_rest_attractor():
    m = motor(stress_rate=1.0, stress_threshold=0.5)
    for _ in range(60):
        out = m.step(Frame())
    assert out.mode == "rest"
    out = m.step(Frame(), target=TARGET)
    assert out.mode == "target" and out.stress == 0.0
    m.step(Frame())
    out = m.step(Frame(held=("arm",)))
    assert out.mode == "held" and out.stress == 0.0


def test_grasp_reflex_closes_on_an_object_between_the_fingers():
    m = motor(ir_grasp_range=0.06)
    assert m.step(Frame(ir=0.09)).command["gripper"][0] == GRIPPER_OPEN  # seen, but not yet between the fingers
    out = m.step(Frame(ir=0.04))
    assert out.events == ("grasp_reflex",) and out.command["gripper"][0] == GRIPPER_CLOSED
    out = m.step(Frame(ir=0.03, gripper=-0.08, force=4.0, held=("arm",)))  # also while a person moves the arm
    assert out.command["gripper"][0] == GRIPPER_CLOSED and m.holding(Frame(force=4.0))
    assert not m.holding(Frame(force=0.1))


def test_button_opens_and_the_reflex_waits_until_the_ir_is_clear():
    m = motor()
    m.step(Frame(ir=0.03))
    out = m.step(Frame(ir=0.03, force=3.0, button=True))
    assert out.events == ("button_open",) and out.command["gripper"][0] == GRIPPER_OPEN
    for _ in range(20):  # the can is still between the fingers while it falls: no re-grasp
        assert m.step(Frame(ir=0.03)).command["gripper"][0] == GRIPPER_OPEN
    m.step(Frame(ir=-1.0))  # clear: re-armed
    assert m.step(Frame(ir=0.05)).command["gripper"][0] == GRIPPER_CLOSED


def test_a_can_sliding_out_of_the_opened_gripper_does_not_re_trigger_the_reflex():
    """After an opening the reflex re-arms only once the IR reads nothing at all: the can leaving the
    fingers reads in and out of the grasp range on its way out."""
    m = motor(ir_grasp_range=0.06)
    m.step(Frame(ir=0.04))
    assert m.step(Frame(ir=0.04, force=3.0, button=True)).events == ("button_open",)
    for r in (0.05, 0.07, 0.05, 0.09, 0.055, 0.11):  # beyond the grasp range, then back within it
        assert m.step(Frame(ir=r)).command["gripper"][0] == GRIPPER_OPEN
    assert not m.reflex_armed_
    m.step(Frame(ir=-1.0))
    assert m.reflex_armed_


def test_learned_release_opens_only_when_the_map_commands():
    m = motor()
    m.step(Frame(ir=0.03))
    held = Frame(ir=0.03, gripper=-0.08, force=3.0)
    assert m.step(held, target=None, release=True).command["gripper"][0] == GRIPPER_CLOSED  # no target: no release
    out = m.step(held, target=TARGET, release=True)
    assert out.events == ("release",) and out.command["gripper"][0] == GRIPPER_OPEN
    assert m.step(Frame(ir=0.03)).command["gripper"][0] == GRIPPER_OPEN


def test_a_hand_closed_on_nothing_opens_again():
    m = motor(empty_grasp_timeout=0.5)
    m.step(Frame(ir=0.04))  # the reflex closes, but the object is pushed away
    outs = [m.step(Frame(ir=-1.0, gripper=-0.44), dt=DT) for _ in range(60)]
    opened = next(i for i, o in enumerate(outs) if o.command["gripper"][0] == GRIPPER_OPEN)
    assert opened == pytest.approx(49, abs=1) and outs[opened].events == ("empty_open",)


def test_state_dict_round_trips_and_checks_its_version():
    m = motor()
    m.step(Frame(ir=0.04), target=TARGET)
    for _ in range(7):
        m.step(Frame())
    n = MotorControl()
    n.load_state_dict(m.state_dict())
    assert n.state_dict() == m.state_dict()
    a, b = m.step(Frame()), n.step(Frame())
    assert a.mode == b.mode and a.stress == b.stress
    np.testing.assert_array_equal(a.command["arm"], b.command["arm"])
    with pytest.raises(MotorControlError, match="version"):
        n.load_state_dict({**m.state_dict(), "version": 99})
