"""World's reads by name (sim/accessors.py) against the raw MuJoCo values, and the scenarios' terminations."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from sim.errors import InvalidInputError, UnknownNameError
from sim.inputs import Grab, Release, ShowCard
from sim.scenarios import BOX1_XY, BOX2_XY, CAN_HALF_HEIGHT, KATANA_TABLE_TOP, SCENARIOS, CanDropped

SCENES = sorted(SCENARIOS)


@pytest.mark.parametrize("scenario", SCENES)
def test_accessors_read_the_raw_state_of_a_reset_world(world, scenario):
    world.reset(scenario, 3)
    m, d = world.model, world.data
    assert world.time == float(d.time) == 0.0
    assert world.robot == SCENARIOS[scenario].robot
    for b in range(1, m.nbody):
        name = m.body(b).name
        np.testing.assert_array_equal(world.body_position(name), d.xpos[b])
        np.testing.assert_array_equal(world.body_rotation(name), d.xmat[b].reshape(3, 3))
        pose = world.body_pose(name)
        assert pose.name == name
        np.testing.assert_array_equal(pose.pos, d.xpos[b])
        np.testing.assert_array_equal(pose.quat, d.xquat[b])
    for s in range(m.nsite):
        np.testing.assert_array_equal(world.site_position(m.site(s).name), d.site_xpos[s])
    assert world.object_names == tuple(SCENARIOS[scenario].objects)
    for name in world.object_names:
        j = m.body(name).jntadr[0]
        np.testing.assert_array_equal(world.object_position(name), d.qpos[m.jnt_qposadr[j] :][:3])
        np.testing.assert_array_equal(world.object_velocity(name), d.qvel[m.jnt_dofadr[j] :][:3])
    for group, size in world.groups.items():
        joints = [int(m.actuator_trnid[m.actuator(a).id, 0]) for a in world.scene_xml.robot.groups[group]]
        assert len(joints) == size
        assert world.joint_names(group) == tuple(m.joint(j).name for j in joints)
        np.testing.assert_array_equal(world.joint_positions(group), d.qpos[m.jnt_qposadr[joints]])
        np.testing.assert_array_equal(world.joint_velocities(group), d.qvel[m.jnt_dofadr[joints]])
    static = {m.body(b).name or "world" for b in range(m.nbody) if m.body_weldid[b] == 0 and m.body_mocapid[b] < 0}
    assert world.static_bodies() == static
    assert set(world.grabbable()) == set(world.index.grabbable)
    assert world.person_present == SCENARIOS[scenario].person_present
    assert world.card_shown is False
    assert world.grab is None and world.holding is None and world.held_groups == () and world.grab_point() is None


def test_accessors_return_copies(world):
    world.reset("katana_pick_place", 0)
    before = world.data.qpos.copy()
    world.object_position("red_can")[:] = 9.0
    world.joint_positions("arm")[:] = 9.0
    world.body_position("red_can")[:] = 9.0
    np.testing.assert_array_equal(world.data.qpos, before)
    assert world.data.xpos[world.model.body("red_can").id][0] != 9.0


def test_the_grab_and_the_card_through_accessors(world):
    world.reset("dexter_table", 0)
    wrist = "left_wam_link7"
    p = world.body_position(wrist)
    world.step(None, [Grab(wrist, tuple(p), tuple(p + [0.0, 0.0, 0.02])), ShowCard()])
    assert world.grab is world.hand.grab
    assert world.holding == wrist
    assert world.held_groups == world.hand.grab.groups and world.held_groups
    np.testing.assert_array_equal(world.grab_point(), world.hand.grab_point())
    assert world.card_shown
    world.step(None, [Release()])
    assert world.holding is None and world.held_groups == ()


def test_site_position_at_is_forward_kinematics_and_changes_nothing(world):
    world.reset("katana_pick_place", 0)
    state = world.get_state().physics.copy()
    q = np.array([0.3, 1.0, -0.5, 0.2, 0.1])
    got = world.site_position_at("katana_tcp", {"arm": q})
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[world.index.groups["arm"].qpos] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_array_equal(got, d.site_xpos[m.site("katana_tcp").id])
    np.testing.assert_array_equal(world.get_state().physics, state)


@pytest.mark.parametrize(
    ("call", "kind"),
    [
        (lambda w: w.body_position("nope"), "bodies"),
        (lambda w: w.body_pose("nope"), "bodies"),
        (lambda w: w.body_rotation("nope"), "bodies"),
        (lambda w: w.site_position("nope"), "sites"),
        (lambda w: w.object_position("katana_link1"), "objects"),
        (lambda w: w.object_velocity("nope"), "objects"),
        (lambda w: w.joint_positions("left_arm"), "groups"),
        (lambda w: w.joint_velocities("nope"), "groups"),
        (lambda w: w.joint_names("nope"), "groups"),
        (lambda w: w.site_position_at("katana_tcp", {"nope": [0.0]}), "groups"),
    ],
)
def test_an_unknown_name_raises_the_sim_error_listing_the_valid_ones(world, call, kind):
    world.reset("katana_pick_place", 0)
    with pytest.raises(UnknownNameError) as err:
        call(world)
    assert isinstance(err.value, InvalidInputError) and isinstance(err.value, KeyError)
    assert f"{kind}: [" in str(err.value)
    if kind == "objects":
        assert "'green_can', 'red_can'" in str(err.value)
    if kind == "groups":
        assert "['arm', 'gripper']" in str(err.value)


# -- terminations ---------------------------------------------------------------------------------------
def test_scenarios_name_their_terminations():
    assert {n: sorted(s.terminations) for n, s in SCENARIOS.items()} == {
        "dexter_gestures": [],
        "dexter_table": [],
        "katana_pick_place": ["can_dropped"],
    }
    with pytest.raises(InvalidInputError, match=r"terminations: \[\]"):
        SCENARIOS["dexter_table"].termination("can_dropped", can="red_can")
    with pytest.raises(InvalidInputError, match=r"terminations: \['can_dropped'\]"):
        SCENARIOS["katana_pick_place"].termination("ball_dropped")


def _place_can(world, can, xyz):
    adr = world.index.free_qpos[can]
    world.data.qpos[adr : adr + 3] = xyz
    world.data.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
    world.data.qvel[world.index.free_qvel[can] :][:6] = 0.0
    mujoco.mj_forward(world.model, world.data)


@pytest.mark.parametrize(("xy", "where"), [(BOX1_XY, "box1"), (BOX2_XY, "box2"), ((0.45, 0.3), "table")])
def test_a_can_dropped_into_a_box_or_onto_the_table_ends_the_episode_there(world, xy, where):
    world.reset("katana_pick_place", 0)
    term = world.termination("can_dropped", can="red_can")
    assert isinstance(term, CanDropped)
    assert term.get_termination(world) is None  # in storage, never lifted
    _place_can(world, "red_can", (*xy, KATANA_TABLE_TOP + 0.2))  # lifted over the place
    got = [term.get_termination(world)]
    for _ in range(200):  # falls, settles, rests 0.3 s
        world.step()
        got.append(term.get_termination(world))
        if got[-1] is not None:
            break
    assert got[0] is None and term.lifted
    assert got[-1] == where
    assert world.time > CanDropped.STILL_FOR


def _fake(pos, vel=(0.0, 0.0, 0.0), holding=None, time=0.0):
    return SimpleNamespace(
        object_position=lambda name: np.array(pos, dtype=float),
        object_velocity=lambda name: np.array(vel, dtype=float),
        holding=holding,
        time=time,
    )


def test_can_dropped_only_counts_the_robots_lift_and_a_can_at_rest():
    rest = (*BOX1_XY, KATANA_TABLE_TOP + CAN_HALF_HEIGHT + 0.01)
    up = (*BOX1_XY, KATANA_TABLE_TOP + 0.3)
    term = CanDropped("red_can")
    assert term.get_termination(_fake(up, holding="red_can")) is None  # carried by the person: no lift
    assert not term.lifted
    assert term.get_termination(_fake(rest, time=1.0)) is None  # resting, but never lifted
    assert term.get_termination(_fake(up, time=1.1)) is None and term.lifted
    assert term.get_termination(_fake(rest, vel=(0.0, 0.0, -0.5), time=1.2)) is None  # still falling
    assert term.still_since is None
    assert term.get_termination(_fake(rest, time=1.3)) is None and term.still_since == 1.3
    assert term.get_termination(_fake(rest, time=1.5)) is None  # at rest 0.2 s
    assert term.get_termination(_fake(rest, holding="red_can", time=1.7)) is None  # picked up by the person
    assert term.get_termination(_fake(rest, holding="green_can", time=1.7)) == "box1"
