"""Seed 000's simulated people on the real world: they read Dexter's gaze and pointing from what they see
(PersonView) and answer by dragging the object into reach; the profiles' numbers come from the protocol."""

import numpy as np
import pytest

from studies.errors import StudiesError
from studies.participants.gesture_participants import GESTURE_PROFILES, GestureParticipant, profile_from_params
from studies.participants.participant import PersonView
from studies.participants.profiles import PROFILES, make_participant
from studies.protocols.protocol import load_named
from studies.protocols.schedule import ScheduledEpisode, compile_schedule

PERSON, OBJECT = (0.0, 0.2), (-0.2, 0.55)  # head (pan, tilt): at the person; at red_block (y = -0.15)
ALWAYS = {"p_gaze_single": 1.0, "p_gaze_alternating": 1.0, "p_point": 1.0, "p_point_contact": 1.0,
          "gaze_noise_rad": 0.0, "point_noise_rad": 0.0, "p_outside_reach": 0.0, "reaction_s": 0.2}  # fmt: skip
NEVER_SINGLE = {**ALWAYS, "p_gaze_single": 0.0}
# the four slots out of reach, red_block at y = -0.15
LAYOUT = {"red_block": (1.38, -0.15), "yellow_ball": (1.38, 0.15), "blue_cylinder": (1.38, 0.45),
          "green_box": (1.38, -0.45)}  # fmt: skip


@pytest.fixture
def world():
    from sim.world import World, WorldConfig

    w = World(WorldConfig(render_cameras=False))
    yield w
    w.close()


def _seat(world, ep, profile="naive", seed=0):
    """A simulated person at the table for episode `ep`, and what they see."""
    person = GestureParticipant("P01", np.random.default_rng(seed), 0.01, profile)
    view = PersonView(world)
    person.begin_episode(ep, view)
    return person, view


def _round(world, profile, numbers, heads, name="naive", seed=0, steps_per_look=150, after=400):
    """One round: the robot's head looks where `heads` says, then holds; the person watches and acts."""
    params = {"stage": "gaze", "participants": {name: numbers}}
    ep = ScheduledEpisode("gaze_test", 0, False, True, 40.0, (), params)
    world.reset("dexter_gestures", 0, LAYOUT, True)
    person, view = _seat(world, ep, name, seed)
    for head in [*heads, heads[-1]]:
        for _ in range(steps_per_look if head is not heads[-1] else after):
            world.step({"head": np.array(head)}, person.poll(view))
    person.end_episode("done")
    return person.log[-1], world.ground_truth().object_pos


def test_every_profile_is_registered_and_reads_its_numbers_from_the_protocol():
    protocol = load_named("gaze")
    ep = next(e for e in compile_schedule(protocol, 0).participants[0].episodes if e.phase == "gaze_train")
    for name in GESTURE_PROFILES:
        assert name in PROFILES
        p = profile_from_params(name, ep.params)
        assert p.p_gaze_single < p.p_gaze_alternating < p.p_point_contact  # 000: a gaze rarely, pointing most
    assert profile_from_params("robot_experienced", ep.params).dominant_eye_bias_rad > 0
    assert profile_from_params("bored_tester", ep.params).boredom_after > 0
    with pytest.raises(StudiesError, match="unknown keys"):
        profile_from_params("naive", {"participants": {"naive": {**ALWAYS, "telepathy": 1.0}}})
    with pytest.raises(StudiesError, match="profiles"):
        GestureParticipant("P01", np.random.default_rng(0), 0.01, "telepath")
    # `naive` is seed 000's person where the phase gives gesture numbers, else the demo's hand-over helper
    naive = make_participant("naive", "P01", np.random.default_rng(0))
    naive.begin_episode(ScheduledEpisode("g", 0, False, False, 1.0, (), {"participants": {"naive": ALWAYS}}), None)
    assert naive._active is naive._gestures


def test_an_alternating_gaze_gets_the_object_handed_into_reach(world):
    log, pos = _round(world, "naive", NEVER_SINGLE, [OBJECT, PERSON, OBJECT])
    assert log["noticed"] == ["gaze_alternating"] and log["handed"] == "red_block"
    assert pos["red_block"][0] < 1.0 and abs(pos["red_block"][2] - 0.835) < 0.02  # on the table, within reach
    assert all(abs(pos[n][0] - 1.38) < 0.01 for n in ("yellow_ball", "blue_cylinder", "green_box"))


def test_a_single_gaze_is_noticed_only_at_its_own_rate(world):
    log, pos = _round(world, "naive", NEVER_SINGLE, [OBJECT])
    assert log["events"] >= 1 and log["noticed"] == [] and log["handed"] is None
    assert abs(pos["red_block"][0] - 1.38) < 0.01


def test_the_dominant_eye_reading_picks_the_adjacent_object(world):
    biased = {**NEVER_SINGLE, "dominant_eye_bias_rad": 0.22}
    log, _ = _round(world, "robot_experienced", biased, [OBJECT, PERSON, OBJECT], name="robot_experienced")
    assert log["handed"] in ("yellow_ball", "green_box")  # the neighbour, not red_block


def test_a_first_placement_beyond_reach_is_corrected(world):
    outside = {**NEVER_SINGLE, "p_outside_reach": 1.0, "retry_s": 1.0}
    log, pos = _round(world, "naive", outside, [OBJECT, PERSON, OBJECT], after=900)
    assert log["tries"] == 2 and pos["red_block"][0] < 1.0


def _arm_towards(world, position):
    """The right arm's joints stretched towards `position` (out of reach: along the line to it)."""
    from sim.reach import solve_reach

    shoulder = world.data.xpos[world.model.body("right_wam_link1").id].copy()
    toward = shoulder + (position - shoulder) * 0.7  # on the line to it, within reach
    assert solve_reach(world, "right", toward) < 0.01
    return world.data.qpos[world.index.groups["right_arm"].qpos].copy()


def _point_round(world, numbers, steps=800):
    """One round in which the right arm stretches towards the object at y = -0.15 and holds."""
    params = {"stage": "pointing", "participants": {"naive": {**numbers, "p_gaze_single": 0.0,
                                                              "p_gaze_alternating": 0.0}}}  # fmt: skip
    ep = ScheduledEpisode("pointing_test", 0, False, True, 40.0, (), params)
    world.reset("dexter_gestures", 0, None, True)
    target = world.ground_truth().object_pos
    name = min(target, key=lambda n: abs(target[n][1] + 0.15))  # the object in the slot at y = -0.15
    q = _arm_towards(world, target[name])
    world.reset("dexter_gestures", 0, None, True)
    person, view = _seat(world, ep, "naive", 0)
    for _ in range(steps):
        world.step({"right_arm": q, "head": np.array(OBJECT)}, person.poll(view))
    return person.log[-1], name, world.ground_truth().object_pos


def test_pointing_is_read_from_the_outstretched_arm(world):
    log, name, _ = _point_round(world, ALWAYS)
    assert log["noticed"] == ["point"] and log["handed"] == name


def test_a_pointed_hand_over_is_misplaced_at_its_own_rate(world):
    """000 §V-B: the out-stretched hand shows where the object goes, so after a point the first placement
    follows `p_outside_reach_point`, not the gaze's `p_outside_reach`."""
    numbers = {**ALWAYS, "p_outside_reach": 1.0, "p_outside_reach_point": 0.0, "retry_s": 30.0}
    log, name, pos = _point_round(world, numbers, steps=600)
    assert log["noticed"] == ["point"] and log["tries"] == 1 and pos[name][0] < 1.0
    log, name, pos = _point_round(world, {**numbers, "p_outside_reach_point": 1.0}, steps=600)
    assert log["tries"] == 1 and 1.15 < pos[name][0] < 1.3  # put down short, waiting to retry
    # after a gaze, p_outside_reach still holds
    log, pos = _round(world, "naive", {**NEVER_SINGLE, "p_outside_reach": 1.0, "p_outside_reach_point": 0.0,
                                       "retry_s": 1.0}, [OBJECT, PERSON, OBJECT], after=900)  # fmt: skip
    assert log["tries"] == 2 and pos["red_block"][0] < 1.0


def test_a_bored_tester_experiments_through_inputs_only(world):
    bored = {**ALWAYS, "p_gaze_single": 0.0, "p_gaze_alternating": 0.0, "boredom_after": 1, "p_test": 1.0}
    person = GestureParticipant("P01", np.random.default_rng(2), 0.01, "bored_tester")
    params = {"participants": {"bored_tester": bored}}
    view = PersonView(world)
    moved = []
    for i in range(3):
        world.reset("dexter_gestures", 0, None, True)
        before = world.ground_truth().object_pos
        person.begin_episode(ScheduledEpisode("gaze_test", i, False, True, 40.0, (), params), view)
        for _ in range(600):
            world.step({}, person.poll(view))
        after = world.ground_truth().object_pos
        moved.append(max(np.linalg.norm(after[n] - before[n]) for n in before))
    kinds = [r["test"] for r in person.log]
    assert kinds[0] is None and all(k in ("hide", "move", "stack") for k in kinds[1:])
    assert moved[0] < 0.01  # not bored yet
    assert all(m > 0.02 or k == "hide" for m, k in zip(moved[1:], kinds[1:], strict=True))


def test_an_object_that_does_not_stay_within_reach_is_put_right(world):
    """An object put down within reach and then knocked away (here moved by the test, as the robot's hand
    does when it stops a carry) is handed over again once the person looks back after `retry_s`."""
    import mujoco

    params = {"stage": "gaze", "participants": {"naive": {**NEVER_SINGLE, "retry_s": 1.0}}}
    ep = ScheduledEpisode("gaze_test", 0, False, True, 40.0, (), params)
    world.reset("dexter_gestures", 0, LAYOUT, True)
    person, view = _seat(world, ep, "naive", 0)
    qpos = world.index.free_qpos["red_block"]
    knocked = False
    for k in range(1500):
        head = OBJECT if k < 150 or k >= 300 else PERSON
        world.step({"head": np.array(head)}, person.poll(view))
        x = world.ground_truth().object_pos["red_block"][0]
        released = person.log[-1]["tries"] == 1 and person._plan is None and x < 1.0
        if released and not knocked:
            world.data.qpos[qpos : qpos + 2] = [1.3, -0.15]
            mujoco.mj_forward(world.model, world.data)
            knocked = True
    assert knocked and person.log[-1]["tries"] == 2
    assert world.ground_truth().object_pos["red_block"][0] < 1.0


def test_a_person_who_handed_the_wrong_object_hands_the_one_the_robot_points_at(world):
    """Misled by the gaze (the dominant-eye reading), they hand the neighbour; the robot then points at
    red_block, and they bring that one too (000 §V-B: the arm shows which object it wants)."""
    world.reset("dexter_gestures", 0, LAYOUT, True)
    q_point = _arm_towards(world, world.ground_truth().object_pos["red_block"])
    numbers = {**NEVER_SINGLE, "dominant_eye_bias_rad": 0.22}
    params = {"stage": "pointing", "participants": {"robot_experienced": numbers}}
    ep = ScheduledEpisode("pointing_test", 0, False, True, 40.0, (), params)
    world.reset("dexter_gestures", 0, LAYOUT, True)
    q_rest = world.data.qpos[world.index.groups["right_arm"].qpos].copy()
    person, view = _seat(world, ep, "robot_experienced", 0)
    for k in range(2200):
        head, arm = (OBJECT if k < 150 or k >= 300 else PERSON), (q_point if k >= 900 else q_rest)
        world.step({"head": np.array(head), "right_arm": arm}, person.poll(view))
        if k == 899:
            wrong = person.log[-1]["handed"]
            assert wrong in ("yellow_ball", "green_box")  # the gaze misread
    log, pos = person.log[-1], world.ground_truth().object_pos
    assert log["noticed"][0] == "gaze_alternating" and log["noticed"][-1].startswith("point")
    assert log["handed"] == "red_block" and pos["red_block"][0] < 1.0 and pos[wrong][0] < 1.0


def test_while_an_arm_reaches_out_the_person_watches_the_arm_not_the_eyes(world):
    """The same alternating gaze is answered with the arms still, and not while an arm is on its way out
    (here the person never notices a point, so nothing is handed)."""
    world.reset("dexter_gestures", 0, LAYOUT, True)
    q_point = _arm_towards(world, world.ground_truth().object_pos["red_block"])
    numbers = {**NEVER_SINGLE, "p_point": 0.0, "p_point_contact": 0.0}
    params = {"stage": "pointing", "participants": {"naive": numbers}}
    ep = ScheduledEpisode("pointing_test", 0, False, True, 40.0, (), params)
    handed = {}
    for reach in (False, True):
        world.reset("dexter_gestures", 0, LAYOUT, True)
        q_rest = world.data.qpos[world.index.groups["right_arm"].qpos].copy()
        person, view = _seat(world, ep, "naive", 0)
        for k in range(900):
            head = OBJECT if k < 150 or k >= 300 else PERSON
            s = float(np.clip((k - 300) / 200, 0.0, 1.0)) if reach else 0.0  # out over 2 s from the look
            world.step({"head": np.array(head), "right_arm": q_rest + s * (q_point - q_rest)}, person.poll(view))
        handed[reach] = person.log[-1]["handed"]
    assert handed == {False: "red_block", True: None}


def test_the_object_is_carried_over_a_hand_stretched_out_across_its_way(world):
    """With the right arm out towards red_block, its hand-over passes over the hand, not into it."""
    world.reset("dexter_gestures", 0, None, True)
    q = _arm_towards(world, world.ground_truth().object_pos["red_block"])
    params = {"stage": "pointing", "participants": {"naive": ALWAYS}}
    ep = ScheduledEpisode("pointing_test", 0, False, True, 40.0, (), params)
    world.reset("dexter_gestures", 0, None, True)
    person, view = _seat(world, ep, "naive", 0)
    top, palm = 0.0, None
    for _ in range(900):
        world.step({"right_arm": q, "head": np.array(OBJECT)}, person.poll(view))
        top = max(top, world.ground_truth().object_pos["red_block"][2])
        palm = view.body_position("right_hand_palm") if palm is None and person.log[-1]["tries"] else palm
    assert person.log[-1]["handed"] == "red_block" and person.log[-1]["tries"] == 1
    assert top > palm[2] + 0.1  # lifted over the hand
    assert world.ground_truth().object_pos["red_block"][0] < 1.0
