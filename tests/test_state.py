"""Checkpoints: set_state after get_state reproduces the following steps bit for bit."""

import numpy as np
import pytest

from sim.inputs import Drag, Grab, ShowCard
from sim.scenarios import SCENARIOS
from sim.world import World, WorldConfig


def _run(world, commands, n):
    out = []
    for i in range(n):
        obs = world.step(commands[i % len(commands)])
        out.append(np.concatenate([world.data.qpos, world.data.qvel, *obs.joint_pos.values()]))
    return np.array(out)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_resumed_world_is_bit_identical_for_100_steps(world, name):
    world.reset(name, seed=5)
    rng = np.random.default_rng(5)
    commands = [{g.name: rng.uniform(g.low, g.high) for g in world.index.groups.values()} for _ in range(7)]
    _run(world, commands, 30)
    # a person holding a link mid-drag, with the card up, is part of the state too
    body = world.index.robot_bodies[-1]
    p = world.data.xpos[world.model.body(body).id].copy()
    world.step(inputs=[Grab(body, tuple(p), tuple(p)), ShowCard()])
    world.step(inputs=[Drag(tuple(p + [0.05, 0.0, 0.0]))])
    state = world.get_state()
    first = _run(world, commands, 100)
    world.set_state(state)
    second = _run(world, commands, 100)
    assert first.tobytes() == second.tobytes()
    # and into a fresh world, as when a session resumes in another process
    other = World(WorldConfig(render_cameras=False))
    other.set_state(state)
    third = _run(other, commands, 100)
    assert first.tobytes() == third.tobytes()
    assert other.ground_truth().card_shown and other.ground_truth().grabbed == body
