"""`[participants]`: how many people take part in each role, their conditions and how conditions are
assigned; for simulated participants, the profiles they are drawn from and their weights."""

from __future__ import annotations

from dataclasses import dataclass

from studies.protocols.table import Table, unique_strings

PARTICIPANT_KINDS = ("simulated", "real")
PARTICIPANT_ROLES = ("training", "test")
COUNTERBALANCE = ("latin_square", "random", "none")
PLAN_KEYS = ("kind", "training", "test", "groups", "counterbalance", "counterbalance_phases", "profiles")


@dataclass(frozen=True)
class ProfileWeight:
    """A simulated-participant profile and its relative weight in the draw."""

    name: str
    weight: float


@dataclass(frozen=True)
class ParticipantPlan:
    """How many participants of each role, their conditions and how conditions are assigned."""

    kind: str
    training: int
    test: int
    groups: tuple[str, ...] = ()
    counterbalance: str = "none"
    counterbalance_phases: bool = False
    profiles: tuple[ProfileWeight, ...] = ()

    @property
    def count(self) -> int:
        return self.training + self.test


def parse_profile(t: Table) -> ProfileWeight:
    from studies.participants.profiles import (
        PROFILES,  # the profile registry (it loads the participants, MuJoCo with them)
    )

    return ProfileWeight(t.string("name", choices=PROFILES), t.number("weight", positive=True))


def parse_participants(t: Table) -> ParticipantPlan:
    kind = t.string("kind", choices=PARTICIPANT_KINDS)
    training, test = t.integer("training", 0), t.integer("test", 0)
    if training + test < 1:
        t.fail("test", "there must be at least one participant", "training + test >= 1")
    profiles = tuple(parse_profile(p) for p in t.tables("profiles", ("name", "weight"), []))
    if kind == "simulated" and not profiles:
        t.fail("profiles", "simulated participants need at least one profile", "[[participants.profiles]]")
    if kind == "real" and profiles:
        t.fail("profiles", "profiles are only for simulated participants", "no profiles when kind = 'real'")
    unique_strings(t, "profiles", [p.name for p in profiles])
    return ParticipantPlan(
        kind=kind,
        training=training,
        test=test,
        groups=unique_strings(t, "groups", t._get("groups", (list,), "an array of strings", [])),
        counterbalance=t.string("counterbalance", "none", COUNTERBALANCE),
        counterbalance_phases=t.boolean("counterbalance_phases", False),
        profiles=profiles,
    )
