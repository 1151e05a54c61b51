"""Every scenario in the registry builds, resets, survives a second of random commands, and is listed."""

import subprocess
import sys

import numpy as np
import pytest

from sim.errors import InvalidInputError, UnknownScenarioError
from sim.scenarios import SCENARIOS


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_steps_random_commands_and_stays_finite(world, name):
    obs = world.reset(name, seed=3)
    rng = np.random.default_rng(3)
    for step in range(100):  # 1 s of control steps
        if step % 10 == 0:  # a new random target every 0.1 s, anywhere in each joint's range
            command = {g.name: rng.uniform(g.low, g.high) for g in world.index.groups.values()}
        obs = world.step(command)
    assert obs.time == pytest.approx(1.0)
    assert np.all(np.isfinite(world.data.qpos)) and np.all(np.isfinite(world.data.qvel))
    for values in (*obs.joint_pos.values(), *obs.joint_vel.values()):
        assert np.all(np.isfinite(values))
    truth = world.ground_truth()
    for name_, pos in truth.object_pos.items():
        assert np.all(np.isfinite(pos)), name_


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_same_seed_same_placement_and_objects_rest_on_the_table(world, name):
    world.reset(name, seed=11)
    first = world.ground_truth().object_pos
    for _ in range(50):
        world.step()
    settled = world.ground_truth().object_pos
    world.reset(name, seed=11)
    again = world.ground_truth().object_pos
    spec = SCENARIOS[name]
    for obj in first:
        np.testing.assert_array_equal(first[obj], again[obj])
        # nothing falls through or flies off: objects stay at table height
        assert settled[obj][2] == pytest.approx(spec.table_top + spec.objects[obj].half_height, abs=0.01)


def test_ball_can_be_placed_beyond_reach_but_not_off_the_table(world):
    world.reset("dexter_table", 0, placement={"ball": (1.5, -0.2)})
    np.testing.assert_allclose(world.ground_truth().object_pos["ball"][:2], (1.5, -0.2))
    with pytest.raises(InvalidInputError, match="off the table"):
        world.reset("dexter_table", 0, placement={"ball": (2.5, 0.0)})
    with pytest.raises(InvalidInputError, match="objects: \\['ball'\\]"):
        world.reset("dexter_table", 0, placement={"cup": (1.0, 0.0)})


def test_gesture_objects_are_out_of_reach_and_the_person_is_there(world):
    from sim.reach import reach_limit

    world.reset("dexter_gestures", 0)
    limit = reach_limit()
    truth = world.ground_truth()
    assert len(truth.object_pos) == 4 and truth.person_present
    assert all(pos[0] > limit + 0.1 for pos in truth.object_pos.values())


def test_unknown_scenario_names_the_valid_ones(world):
    with pytest.raises(UnknownScenarioError, match="dexter_table"):
        world.reset("kitchen", 0)


def test_dyad_worlds_lists_every_scenario():
    out = subprocess.run([sys.executable, "-m", "server.cli", "worlds"], capture_output=True, text=True, check=True)
    for name in SCENARIOS:
        assert name in out.stdout
