"""Every entry of the learner and profile registries builds and acts (scenarios and protocols have theirs in
test_scenarios.py and test_protocol.py): a learner's first command drives the world's actuator groups, a
simulated participant's inputs are ones the world applies."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from learning.learner import EpisodeInfo, LearnerStep
from sim.inputs import HumanInput
from sim.world import World
from studies.participants.participant import PersonView
from studies.participants.profiles import PROFILES, make_participant
from studies.protocols.protocol import Protocol, list_protocols, load_named
from studies.protocols.schedule import ScheduledEpisode, compile_schedule
from studies.run.learners import LEARNERS
from studies.run.runner import world_config_for

INPUT_TYPES = typing.get_args(HumanInput)
POLL_STEPS = 100  # control steps a participant is polled for (1 s at 10 ms)


def _first_protocol(wanted: str, uses) -> Protocol:
    """The first registered protocol for which `uses(protocol)`: each entry is exercised as a study runs it."""
    for name in list_protocols():
        protocol = load_named(name)
        if uses(protocol):
            return protocol
    pytest.fail(f"no registered protocol uses {wanted}; add one under studies/protocols/ (docs/protocols.md)")


def _reset(world: World, protocol: Protocol, episode: ScheduledEpisode):
    """The world at the start of `episode`, placed as a session places it (studies.run.session.Session)."""
    by_world = dict(episode.params).get("placement_by", "world") == "world"
    placement = {p.object: (p.x, p.y) for p in episode.placements} if by_world else None
    return world.reset(protocol.scenario, np.random.default_rng(0), placement, episode.person_present)


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_every_learner_builds_and_commands_the_robots_groups(kind):
    protocol = _first_protocol(f"learner {kind!r}", lambda p: p.learner.kind == kind)
    episode = compile_schedule(protocol).participants[0].episodes[0]
    world = World(world_config_for(protocol))
    try:
        obs = _reset(world, protocol, episode)
        learner = LEARNERS[kind](protocol, np.random.default_rng(0))
        learner.begin_episode(EpisodeInfo(episode.phase, episode.index, episode.exploration, dict(episode.params)), obs)
        step = learner.act(obs)
        assert isinstance(step, LearnerStep)
        assert step.command and set(step.command) <= set(world.groups), (sorted(step.command), world.groups)
        for group, targets in step.command.items():
            assert np.shape(targets) == (world.groups[group],) and np.all(np.isfinite(targets)), group
        learner.update(world.step(step.command))  # the world takes the command, the learner the next frame
    finally:
        world.close()


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_every_profile_makes_a_participant_whose_inputs_the_world_applies(profile):
    protocol = _first_protocol(f"profile {profile!r}", lambda p: profile in [w.name for w in p.participants.profiles])
    plan = compile_schedule(protocol).participants
    schedule = next((ps for ps in plan if ps.profile == profile), plan[0])  # the draw by weight may miss it
    episode = next((ep for ep in schedule.episodes if ep.person_present), schedule.episodes[0])
    world = World(world_config_for(protocol))
    try:
        _reset(world, protocol, episode)
        person = make_participant(profile, schedule.code, np.random.default_rng(0), world.config.control_dt)
        assert (person.code, person.profile) == (schedule.code, profile)
        view = PersonView(world)
        person.begin_episode(episode, view)
        for _ in range(POLL_STEPS):
            inputs = person.poll(view)
            assert isinstance(inputs, list) and all(isinstance(e, INPUT_TYPES) for e in inputs), inputs
            world.step(None, inputs)  # raises on an input the world refuses
        person.end_episode("timeout")
    finally:
        world.close()
