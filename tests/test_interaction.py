"""A person's hands in the world: dragging a WAM by the wrist, carrying an object, and bad inputs."""

import numpy as np
import pytest

from sim.errors import InvalidCommandError, InvalidInputError
from sim.inputs import Drag, Grab, Presence, Press, Release, ShowCard
from sim.reach import reach_limit


def _grab_point(world, body):
    return world.hand.grab_point() if world.hand.grab else world.data.xpos[world.model.body(body).id].copy()


def test_dragged_wam_wrist_follows_its_target_and_stays_where_it_is_left(world):
    world.reset("dexter_table", 0)
    body = "left_wam_link7"
    start = world.data.xpos[world.model.body(body).id].copy()
    world.step(inputs=[Grab(body, tuple(start), tuple(start))])
    # 0.30 m in 1 s with targets at 20 Hz, like a mouse in a browser (platform-notes' measurement).
    path = start + np.linspace(0, 1, 21)[:, None] * np.array([0.15, 0.2, -0.15])
    errors = []
    for target in path[1:]:
        for i in range(5):
            world.step(inputs=[Drag(tuple(target))] if i == 0 else ())
            errors.append(np.linalg.norm(_grab_point(world, body) - target))
    for _ in range(30):  # the hand holds still for 0.3 s
        world.step()
    settled = np.linalg.norm(_grab_point(world, body) - path[-1])
    rms = float(np.sqrt(np.mean(np.square(errors))))
    print(f"drag tracking RMS {rms * 1000:.1f} mm, after 0.3 s hold {settled * 1000:.1f} mm")
    assert rms < 0.04 and settled < 0.02
    assert world.step().held == ("left_arm",)  # the robot feels its arm held
    obs = world.step(inputs=[Release()])
    assert obs.held == ()
    left = _grab_point(world, body)
    for _ in range(200):  # 2 s after release
        obs = world.step()
    drift = np.linalg.norm(world.data.xpos[world.model.body(body).id] - left)
    print(f"drift 2 s after release {drift * 1000:.2f} mm")
    assert drift < 0.01


def test_held_arm_ignores_the_controller_and_servos_resume_after_release(world):
    world.reset("katana_pick_place", 0)
    body = "katana_link5"
    p = world.data.xpos[world.model.body(body).id].copy()
    world.step(inputs=[Grab(body, tuple(p), tuple(p))])
    arm = world.index.groups["arm"]
    target = np.clip(np.full(5, 0.6), arm.low, arm.high)
    for _ in range(50):
        obs = world.step({"arm": target})
    assert np.max(np.abs(obs.joint_pos["arm"] - target)) > 0.3  # held: the command did not move it
    world.step(inputs=[Release()])
    for _ in range(300):
        obs = world.step({"arm": target})
    np.testing.assert_allclose(obs.joint_pos["arm"], target, atol=0.05)


def test_an_object_carried_into_reach_is_set_down_there(world):
    limit = reach_limit()
    world.reset("dexter_table", 0, placement={"ball": (1.45, 0.3)})
    ball = world.model.body("ball").id
    p0 = world.data.xpos[ball].copy()
    assert p0[0] > limit
    world.step(inputs=[Grab("ball", tuple(p0), tuple(p0))])
    lifted = p0 + [0, 0, 0.15]
    dest = np.array([0.8, 0.3, lifted[2]])
    down = np.array([0.8, 0.3, p0[2]])
    for a, b, n in ((p0, lifted, 30), (lifted, dest, 100), (dest, down, 40)):
        for s in np.linspace(0, 1, n):
            world.step(inputs=[Drag(tuple(a + (b - a) * s))])
    world.step(inputs=[Release()])
    for _ in range(150):
        world.step()
    rest = world.ground_truth().object_pos["ball"]
    assert rest[0] < limit - 0.1
    np.testing.assert_allclose(rest[:2], (0.8, 0.3), atol=0.05)
    assert rest[2] == pytest.approx(p0[2], abs=0.01)  # resting on the table


def test_the_avatar_appears_with_presence_and_its_hand_goes_to_what_it_holds(world):
    world.reset("dexter_table", 0)
    avatar = world.model.body("avatar").id
    assert world.data.xpos[avatar][2] < -5  # away
    world.step(inputs=[Presence(True)])
    world.step()
    assert world.data.xpos[avatar][0] == pytest.approx(2.0) and world.ground_truth().person_present
    p = world.data.xpos[world.model.body("ball").id].copy()
    world.step(inputs=[Grab("ball", tuple(p), tuple(p))])
    world.step()
    hand = world.data.mocap_pos[world.index.avatar_hand]
    assert np.linalg.norm(hand - world.hand.grab_point()) < 0.02


def _state_bytes(world):
    s = world.get_state()
    return s.physics.tobytes(), s.grab, s.card_shown, s.present


@pytest.mark.parametrize(
    "event, match",
    [
        (Grab("table", (1.0, 0.0, 0.8), (1.0, 0.0, 0.9)), "grabbable bodies"),
        (Grab("nonexistent", (1.0, 0.0, 0.8), (1.0, 0.0, 0.9)), "grabbable bodies"),
        (Grab("ball", (float("nan"), 0.0, 0.9), (1.0, 0.0, 0.9)), "finite"),
        (Grab("ball", (1.0, 0.0, 0.9), (1.0, float("inf"), 0.9)), "finite"),
        (Grab("ball", (1.0, 0.0, 0.9), (100.0, 0.0, 0.9)), "at most"),
        (Grab("ball", (0.0, 0.0, 3.0), (1.0, 0.0, 0.9)), "not on 'ball'"),
        (Grab("ball", (1.0, 0.0), (1.0, 0.0, 0.9)), "three"),
        (Drag((1.0, 0.0, 1.0)), "without a grab"),
        (Press("gripper"), "buttons: \\[\\]"),
        (ShowCard("red"), "cards: \\['white'\\]"),
        (Presence("yes"), "true or false"),
    ],
)
def test_bad_inputs_raise_typed_errors_and_leave_the_state_untouched(world, event, match):
    world.reset("dexter_table", 0, placement={"ball": (1.0, 0.0)})
    world.step()
    before = _state_bytes(world)
    with pytest.raises(InvalidInputError, match=match):
        world.step(inputs=[Presence(True), event])  # a valid input before the bad one is not applied either
    assert _state_bytes(world) == before


def test_the_early_check_is_the_worlds_own_rules(world):
    """The API's early 422 uses the world's rules (`World.rules`): the same refusals, the same words; it
    leaves a drag's grab to the world (not known early) and widens the reach for stale positions."""
    world.reset("dexter_table", 0, placement={"ball": (1.0, 0.0)})
    ball = tuple(world.body_position("ball"))
    for event in (Grab("table", ball, ball), ShowCard("red"), Press("gripper"), Presence("yes")):
        with pytest.raises(InvalidInputError) as early:
            world.rules.check(event)
        with pytest.raises(InvalidInputError) as applied:
            world.step(inputs=[event])
        assert str(early.value) == str(applied.value)
    world.rules.check(Drag(ball))  # grab unknown: allowed early ...
    with pytest.raises(InvalidInputError, match="without a grab"):
        world.rules.check(Drag(ball), grabbing=False)  # ... refused where it is known
    off = (ball[0], ball[1], ball[2] + world.rules.grabbable["ball"] + 0.1)
    with pytest.raises(InvalidInputError, match="not on 'ball'"):
        world.rules.check(Grab("ball", off, off), world.body_position)
    world.rules.check(Grab("ball", off, off), world.body_position, slack=0.15)


@pytest.mark.parametrize(
    "command, match",
    [
        ({"tail": [0.0]}, "groups: \\["),
        ({"head": [0.0]}, "takes 2"),
        ({"head": [0.0, float("nan")]}, "finite"),
        ({"head": [0.0, 3.0]}, "outside"),
        ({"left_arm": ["a"] * 7}, "numbers"),
    ],
)
def test_bad_commands_raise_typed_errors_and_leave_the_state_untouched(world, command, match):
    world.reset("dexter_table", 0)
    before = _state_bytes(world)
    with pytest.raises(InvalidCommandError, match=match):
        world.step(command)
    assert _state_bytes(world) == before


def test_katana_button_reads_pressed_for_a_moment(world):
    world.reset("katana_pick_place", 0)
    assert world.step().buttons == {"gripper": False}
    assert world.step(inputs=[Press("gripper")]).buttons == {"gripper": True}
    for _ in range(40):
        obs = world.step()
    assert obs.buttons == {"gripper": False}


def _gripper_quat(yaw: float, tilt: float) -> tuple:
    """Gripper axis pointing out at `yaw`, tilted down by `tilt`, fingers closing horizontally."""
    import mujoco

    z = np.array([np.cos(yaw) * np.cos(tilt), np.sin(yaw) * np.cos(tilt), -np.sin(tilt)])
    x = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    R = np.column_stack([x, np.cross(z, x), z])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.flatten())
    return tuple(q)


def test_a_hand_on_the_katana_wrist_guides_a_pick_and_place(world):
    """Holding the wrist (point and orientation), a person brings the gripper to the can, the gripper
    closes on it, and carried over box 1 and opened, the can drops into the box."""
    from sim.scenarios import BOX1_XY, PICKUP_XY

    world.reset("katana_pick_place", 0, placement={"red_can": PICKUP_XY})
    m, d = world.model, world.data
    for _ in range(150):
        world.step({"arm": [0.0, 1.75, -1.75, -1.55, 0.0], "gripper": [0.3]})
    wrist, tcp = m.body("katana_link5").id, m.site("katana_tcp").id
    p = d.xpos[wrist].copy()
    tilt = np.radians(50)
    world.step(inputs=[Grab("katana_link5", tuple(p), tuple(p), _gripper_quat(0.0, 0.0))])

    def guide(tcp_goal, quat):
        R = np.zeros(9)
        import mujoco

        mujoco.mju_quat2Mat(R, np.array(quat))
        goal = np.asarray(tcp_goal) - R.reshape(3, 3)[:, 2] * 0.166  # TCP is 0.166 m out from the wrist
        start = world.hand.grab.target.copy()
        for s in np.linspace(0, 1, int(np.linalg.norm(goal - start) / 0.0025) + 2)[1:]:
            obs = world.step(inputs=[Drag(tuple(start + (goal - start) * s), quat)])
        for _ in range(30):
            obs = world.step()
        return obs

    down = _gripper_quat(0.0, tilt)
    guide((0.30, 0.0, 1.0), down)
    obs = guide((PICKUP_XY[0], PICKUP_XY[1], 0.80), down)
    assert np.linalg.norm(d.site_xpos[tcp] - (PICKUP_XY[0], PICKUP_XY[1], 0.80)) < 0.03
    assert 0 < obs.ir_range["centre"] < 0.12  # the can is between the fingers
    for _ in range(40):
        obs = world.step({"gripper": [-0.44]})
    assert min(obs.finger_force["left_front"], obs.finger_force["right_front"]) > 0.5  # holding it
    guide((PICKUP_XY[0], 0.0, 0.95), down)
    yaw = np.arctan2(BOX1_XY[1], BOX1_XY[0])
    guide((BOX1_XY[0], BOX1_XY[1], 0.93), _gripper_quat(yaw, tilt))
    assert world.ground_truth().object_pos["red_can"][2] > 0.88  # carried, not dropped
    for _ in range(100):
        world.step({"gripper": [0.3]})
    can = world.ground_truth().object_pos["red_can"]
    assert np.linalg.norm(can[:2] - np.array(BOX1_XY)) < 0.065 and can[2] < 0.83  # in box 1


def test_orientation_must_be_a_unit_quaternion(world):
    world.reset("katana_pick_place", 0)
    p = tuple(world.data.xpos[world.model.body("katana_link5").id])
    for bad in [(1.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (float("nan"), 0.0, 0.0, 1.0)]:
        with pytest.raises(InvalidInputError, match="orientation"):
            world.step(inputs=[Grab("katana_link5", p, p, bad)])
