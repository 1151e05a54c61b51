"""Compile a protocol and a seed into per-participant schedules: roles, groups, episodes, placements.

Participants are numbered training first, then test (index 0 is `P01`). Every random draw comes from a
`numpy.random.SeedSequence(seed, spawn_key=key)`, which is what nested `SeedSequence(seed).spawn()`
calls produce, so a draw depends only on (seed, key) and never on how many participants or phases
there are:

- key `(i, SCHEDULE)`: participant i's own stream: group (counterbalance = "random"), simulated profile
  (weighted), phase order (counterbalance_phases with "random");
- key `(i, PLACEMENT, p, e)`: the object placements of episode e of protocol phase p for participant i;
- key `(i, PLACEMENT, p, e0, 1 + j)`: the order of the components in the block of a blocked mixture
  (`block`) that starts at episode e0, for the phase's j-th placement.

(The streams are named in `studies.run.seeding`, with the other keys of a study.)

Adding a participant at the end leaves every earlier participant's schedule unchanged; adding a training
participant shifts the indices (and codes) of the test participants after it. Counterbalancing
`latin_square` rotates groups by participant index (group counts differ by at most one overall and
within each role) and, with `counterbalance_phases`, rotates the participant's phase order by its index.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from studies.errors import ProtocolError
from studies.protocols.placement_spec import Placement
from studies.protocols.protocol import Phase, Protocol
from studies.run.seeding import PLACEMENT, SCHEDULE, rng

SCHEDULE_FORMAT_VERSION = 1


@dataclass(frozen=True)
class ObjectPlacement:
    """One object's start pose for one episode, in the world frame."""

    object: str
    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    component: int = 0  # the mixture component drawn; 0 for uniform and fixed

    def to_dict(self) -> dict[str, Any]:
        return {"object": self.object, "x": self.x, "y": self.y, "yaw": self.yaw, "component": self.component}


@dataclass(frozen=True)
class ScheduledEpisode:
    phase: str
    index: int  # episode index within its phase, from 0
    exploration: bool
    person_present: bool
    timeout_s: float  # simulated seconds
    placements: tuple[ObjectPlacement, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)  # the phase's free-form scenario params

    def to_dict(self) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "index": self.index,
            "exploration": self.exploration,
            "person_present": self.person_present,
            "timeout_s": self.timeout_s,
            "placements": [p.to_dict() for p in self.placements],
            "params": copy.deepcopy(dict(self.params)),
        }


@dataclass(frozen=True)
class ParticipantSchedule:
    index: int
    code: str  # P01, P02, ...
    role: str  # "training" | "test"
    group: str | None
    profile: str | None  # simulated profile; None for real participants
    reset_learner: bool  # start from a fresh learner before this participant
    episodes: tuple[ScheduledEpisode, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "code": self.code,
            "role": self.role,
            "group": self.group,
            "profile": self.profile,
            "reset_learner": self.reset_learner,
            "episodes": [e.to_dict() for e in self.episodes],
        }


@dataclass(frozen=True)
class Schedule:
    protocol_name: str
    protocol_version: str
    protocol_hash: str
    seed: int
    participants: tuple[ParticipantSchedule, ...]

    def participant(self, code: str) -> ParticipantSchedule:
        for p in self.participants:
            if p.code == code:
                return p
        raise KeyError(f"no participant {code!r}; codes: {[p.code for p in self.participants]}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "format_version": SCHEDULE_FORMAT_VERSION,
            "protocol_name": self.protocol_name,
            "protocol_version": self.protocol_version,
            "protocol_hash": self.protocol_hash,
            "seed": self.seed,
            "participants": [p.to_dict() for p in self.participants],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, indent=1)


def participant_code(index: int) -> str:
    """`P01` for index 0; at least two digits."""
    return f"P{index + 1:02d}"


def _block_component(placement: Placement, seed: int, i: int, p: int, e: int, j: int) -> int:
    """The component of episode e of a blocked mixture: each block of `block` episodes holds every
    component its share of times, in an order shuffled per block (a phase cut short ends mid-block)."""
    e0 = e - e % placement.block
    order = np.repeat(np.arange(len(placement.components)), placement.block_counts())
    return int(rng(seed, i, PLACEMENT, p, e0, 1 + j).permutation(order)[e - e0])


def _draw_placement(placement: Placement, rng: np.random.Generator, k: int | None = None) -> ObjectPlacement:
    """The placement drawn from the episode's stream; `k`: the component, when a block chose it."""
    comps = placement.components
    if k is None:
        k = 0
        if len(comps) > 1:
            weights = np.array([c.weight for c in comps], dtype=float)
            k = int(rng.choice(len(comps), p=weights / weights.sum()))
    c = comps[k]
    x, y, yaw = (float(lo) if lo == hi else float(rng.uniform(lo, hi)) for lo, hi in (c.x, c.y, c.yaw))
    return ObjectPlacement(placement.object, x, y, yaw, k)


def _episodes(protocol: Protocol, phases: list[Phase], seed: int, i: int) -> list[ScheduledEpisode]:
    numbers = {ph.name: k for k, ph in enumerate(protocol.phases)}  # keys use the file order
    out = []
    for phase in phases:
        p = numbers[phase.name]
        for e in range(phase.episodes):
            draws = rng(seed, i, PLACEMENT, p, e)
            placements = tuple(
                _draw_placement(pl, draws, None if pl.block is None else _block_component(pl, seed, i, p, e, j))
                for j, pl in enumerate(phase.placements)
            )
            out.append(
                ScheduledEpisode(
                    phase.name,
                    e,
                    phase.exploration,
                    phase.person_present,
                    phase.timeout_s,
                    placements,
                    copy.deepcopy(dict(phase.params)),
                )
            )
    return out


def compile_schedule(protocol: Protocol, seed: int | None = None) -> Schedule:
    """Every participant's schedule; `seed` defaults to the protocol's. Deterministic in (protocol, seed)."""
    seed = protocol.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ProtocolError(protocol.source or protocol.name, "seed", f"invalid seed {seed!r}", "an integer >= 0")
    plan = protocol.participants
    roles = ["training"] * plan.training + ["test"] * plan.test
    participants = []
    for i, role in enumerate(roles):
        own = rng(seed, i, SCHEDULE)
        group = None
        if plan.groups:
            if plan.counterbalance == "latin_square":
                group = plan.groups[i % len(plan.groups)]
            elif plan.counterbalance == "random":
                group = plan.groups[int(own.integers(len(plan.groups)))]
            else:
                group = plan.groups[0]
        profile = None
        if plan.profiles:
            weights = np.array([p.weight for p in plan.profiles], dtype=float)
            profile = plan.profiles[int(own.choice(len(weights), p=weights / weights.sum()))].name
        phases = list(protocol.phases_for(role))
        if plan.counterbalance_phases and plan.counterbalance == "latin_square":
            shift = i % len(phases)
            phases = phases[shift:] + phases[:shift]
        elif plan.counterbalance_phases and plan.counterbalance == "random":
            phases = [phases[j] for j in own.permutation(len(phases))]
        reset = i == 0 or not protocol.learner.carry_across_participants
        episodes = tuple(_episodes(protocol, phases, seed, i))
        participants.append(ParticipantSchedule(i, participant_code(i), role, group, profile, reset, episodes))
    return Schedule(protocol.name, protocol.version, protocol.hash, seed, tuple(participants))
