"""Seed 000's object perception on the real rendered world: the object of interest found by its colour in
both head cameras and triangulated, a view that shows too little of it treated as partly hidden."""

import mujoco
import numpy as np
import pytest

from learning.gesture_perception import GesturePerception
from studies.learners import _control_basis_kinematics
from studies.protocol import load_named

LAYOUT = {"red_block": (1.38, -0.15), "yellow_ball": (1.38, 0.15), "blue_cylinder": (1.38, 0.45),
          "green_box": (1.38, -0.45)}  # fmt: skip
AT_PERSON = (0.0, 0.17)  # head (pan, tilt): the blue cylinder near the bottom-left edge of the images
AT_NEAR = (0.35, 0.7)  # the blue cylinder at (0.85, 0.30) in the middle of the images
AT_PLACE = (0.32, 0.48)  # the blue cylinder at its place in the middle of the images


@pytest.fixture(scope="module")
def setup():
    from sim.world import World, WorldConfig

    world = World(WorldConfig(image_width=160, image_height=120, camera_rate_hz=100.0))
    yield world, _control_basis_kinematics(load_named("pointing"))
    world.close()


def _look(world, perception, head, settle=80, steps=60):
    """Turn the head to `head` (not perceiving on the way), then perceive `steps` frames there."""
    for _ in range(settle):
        world.step({"head": np.array(head)})
    for _ in range(steps):
        perception.perceive(world.step({"head": np.array(head)}))
    return perception._position


def test_an_object_glimpsed_at_the_image_edge_is_still_seen_when_centred(setup):
    """A pinhole camera images an object near its edge larger than at its centre (by 1 / cos³ of the
    angle off the axis). Seen first at the edge, the cylinder must not count as partly hidden ever after
    once it is brought before the robot and centred (it did: the robot kept pointing at its old place)."""
    world, kinematics = setup
    world.reset("dexter_gestures", 0, LAYOUT, True)
    perception = GesturePerception(kinematics)
    perception.begin_episode("blue_cylinder")
    first = _look(world, perception, AT_PERSON)
    assert first is not None and np.linalg.norm(first[:2] - [1.38, 0.45]) < 0.05
    qpos = world.index.free_qpos["blue_cylinder"]
    world.data.qpos[qpos : qpos + 2] = [0.85, 0.30]  # a person has put it in front of the robot
    mujoco.mj_forward(world.model, world.data)
    now = _look(world, perception, AT_NEAR)
    assert now is not None and np.linalg.norm(now[:2] - [0.85, 0.30]) < 0.05


def test_a_view_that_shows_too_little_of_the_object_is_not_used(setup):
    """The check the fix above must keep: a view showing a third of the largest silhouette seen so far
    (a hand over the object) is rejected, one as large is used."""
    world, kinematics = setup
    world.reset("dexter_gestures", 0, LAYOUT, True)
    perception = GesturePerception(kinematics)
    perception.begin_episode("blue_cylinder")
    before = _look(world, perception, AT_PLACE)
    assert before is not None and np.linalg.norm(before[:2] - [1.38, 0.45]) < 0.05
    areas = {"head_left": 40, "head_right": 40}
    xy = {"head_left": np.zeros(2), "head_right": np.zeros(2)}
    head = np.array(AT_PLACE)
    assert perception._complete(head, areas, before, xy)  # as large as seen so far
    assert not perception._complete(head, {k: 0.3 * v for k, v in areas.items()}, before, xy)
