"""Study protocols: versioned TOML files, strictly validated into frozen dataclasses, and their registry.

Schema, `format_version = 2` (reference with a full example: docs/protocols.md). `*` marks optional keys.
Format 1 is the same without `[world]`; both load.

    format_version = 2              # integer; the file format (FORMAT_VERSIONS)
    name = "demo"                   # [a-z0-9][a-z0-9_-]*, must equal the file stem
    version = "1.0"                 # string, the researcher's version of this protocol
    description* = ""  notes* = ""  # notes: readings of ambiguous seeds, kept beside the numbers
    robot = "katana"                # sim.robots.ROBOTS
    scenario = "katana_pick_place"  # sim.scenarios.SCENARIOS, must belong to `robot`
    seed = 0                        # integer >= 0; the CLI may override it
    [world]*        camera* = {width, height} [px], image_hz* (0 < Hz <= 100): the robot's camera images
                    (studies/protocols/world_spec.py; format 2 only; a key left out is the world's default)
    [learner]       kind (studies.run.learners.LEARNERS), carry_across_participants (bool), config* (the kind's
                    keys, checked by its parser in studies.run.learners.LEARNER_CONFIGS; docs/protocols.md)
    [participants]  kind (PARTICIPANT_KINDS), training, test (int >= 0, sum >= 1), groups* (unique
                    strings), counterbalance* (COUNTERBALANCE, default "none"), counterbalance_phases*
                    (bool, default false), [[participants.profiles]] name (studies.participants.profiles.PROFILES),
                    weight > 0 (required for simulated participants, forbidden for real ones)
    [consent]       version (string), text (string)
    [instructions]  text (string)
    [review]*       codes* (unique non-empty strings): the codes reviewers give intervals of a recorded
                    session (docs/review.md); any format, and left out of the hash when empty
    [study]*        title*, completion_url*, completion_code*: what participants see and where they go when
                    done (studies/protocols/study_spec.py); left out of the hash when not set
    [[questionnaires]]* name, when (before | after), a ready `block` or `items`: asked on the study path
                    (studies/protocols/questionnaire_spec.py); left out of the hash when there are none
    [[phases]]      name (unique), role (PHASE_ROLES), episodes (>= 1), exploration, person_present
                    (bools), timeout_s (> 0, simulated seconds), notes*, params* (free table for the
                    scenario), placement* (a table or an array of tables, one per object):
                    object, distribution (DISTRIBUTIONS); uniform: x, y, yaw* as [low, high];
                    fixed: x, y, yaw* as numbers; mixture: [[...components]] weight > 0 and
                    distribution uniform|fixed with its x, y, yaw*, and block* (integer >= 1: the
                    components in shuffled blocks of that many episodes, each weight x block times, an
                    integer; left out: drawn by weight). Positions in the world frame [m],
                    yaw [rad], yaw defaults to 0.

Unknown keys, wrong types, values out of range and unknown enum values raise `ProtocolError` naming the
file, the key path and what is allowed. Robots, scenarios, learners and profiles are checked against their
registries, each defined once where its entries are built; they are imported when a file is validated,
not with this module (the profiles load the simulated participants, and MuJoCo with them). Free tables
may hold anything TOML has except dates and times.
The hash is a sha256 over `Protocol.to_dict()` dumped as sorted JSON: whitespace, comments and spelling
(`60` or `60.0`, omitted defaults) leave it alone; any change of value changes it.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from studies.errors import ProtocolError
from studies.protocols.participant_spec import PLAN_KEYS, ParticipantPlan, parse_participants
from studies.protocols.placement_spec import Placement, parse_placement
from studies.protocols.questionnaire_spec import parse_questionnaires
from studies.protocols.study_spec import STUDY_KEYS, StudySpec, parse_study
from studies.protocols.table import Table, unique_strings
from studies.protocols.world_spec import WORLD_KEYS, WorldSpec, parse_world
from studies.questionnaires.items import Questionnaire

FORMAT_VERSIONS = (1, 2)  # 2 adds the optional [world] section
PHASE_ROLES = ("training", "test", "all")
PROTOCOLS_DIR = Path(__file__).parent  # the protocol files lie beside the code that reads them
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*")


@dataclass(frozen=True)
class LearnerSpec:
    """Which learner runs, whether its state carries across participants, and its free-form config."""

    kind: str
    carry_across_participants: bool
    config: Mapping[str, Any] = field(default_factory=dict)  # read-only by convention


@dataclass(frozen=True)
class Consent:
    version: str
    text: str

    @property
    def text_hash(self) -> str:
        """sha256 of the consent text as shown, for the consent record."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Phase:
    name: str
    role: str  # PHASE_ROLES: which participants take this phase
    episodes: int
    exploration: bool
    person_present: bool
    timeout_s: float  # per episode, simulated seconds
    placements: tuple[Placement, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)  # free-form, for the scenario
    notes: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "role": self.role,
            "episodes": self.episodes,
            "exploration": self.exploration,
            "person_present": self.person_present,
            "timeout_s": self.timeout_s,
            "notes": self.notes,
            "params": copy.deepcopy(dict(self.params)),
            "placement": [p.to_dict() for p in self.placements],
        }


@dataclass(frozen=True)
class Protocol:
    format_version: int
    name: str
    version: str
    description: str
    robot: str
    scenario: str
    seed: int
    learner: LearnerSpec
    participants: ParticipantPlan
    consent: Consent
    instructions: str
    phases: tuple[Phase, ...]
    notes: str = ""
    world: WorldSpec = WorldSpec()  # the [world] section (format 2); defaults: the world's own
    review_codes: tuple[str, ...] = ()  # the [review] section: codes for reviewers' coded intervals
    study: StudySpec = StudySpec()  # the [study] section: the participants' title, completion URL and code
    questionnaires: tuple[Questionnaire, ...] = ()  # [[questionnaires]], in file order
    source: Path | None = field(default=None, compare=False)

    @cached_property
    def hash(self) -> str:
        return protocol_hash(self)

    def phases_for(self, role: str) -> tuple[Phase, ...]:
        """The phases a participant of `role` ("training" or "test") takes, in file order."""
        return tuple(p for p in self.phases if p.role in (role, "all"))

    def to_dict(self) -> dict[str, Any]:
        """The canonical content, shaped like the TOML file with every default filled in."""
        plan = self.participants
        out = {
            "format_version": self.format_version,
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "notes": self.notes,
            "robot": self.robot,
            "scenario": self.scenario,
            "seed": self.seed,
            "learner": {
                "kind": self.learner.kind,
                "carry_across_participants": self.learner.carry_across_participants,
                "config": copy.deepcopy(dict(self.learner.config)),
            },
            "participants": {
                "kind": plan.kind,
                "training": plan.training,
                "test": plan.test,
                "groups": list(plan.groups),
                "counterbalance": plan.counterbalance,
                "counterbalance_phases": plan.counterbalance_phases,
                "profiles": [{"name": p.name, "weight": p.weight} for p in plan.profiles],
            },
            "consent": {"version": self.consent.version, "text": self.consent.text},
            "instructions": {"text": self.instructions},
            "phases": [p.to_dict() for p in self.phases],
        }
        if world := self.world.to_dict():  # only what the file sets: a format 1 protocol keeps its hash
            out["world"] = world
        if self.review_codes:  # only when set: protocols without [review] keep their hash
            out["review"] = {"codes": list(self.review_codes)}
        if study := self.study.to_dict():  # the same for [study] and [[questionnaires]]
            out["study"] = study
        if self.questionnaires:
            out["questionnaires"] = [q.to_dict() for q in self.questionnaires]
        return out

    @property
    def title(self) -> str:
        """What participants see as the study's name: [study] title, else the description, else the name."""
        return self.study.title or self.description or self.name

    def questionnaires_at(self, when: str) -> tuple[Questionnaire, ...]:
        """The blocks shown `when` ("before" or "after" the live session), in file order."""
        return tuple(q for q in self.questionnaires if q.when == when)


def protocol_hash(protocol: Protocol) -> str:
    """sha256 (hex) of the protocol's canonical content."""
    text = json.dumps(protocol.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def load_protocol(path: str | Path) -> Protocol:
    """Read, parse and validate one protocol file; its `name` must equal the file stem."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise ProtocolError(path, "<file>", f"cannot read: {e.strerror}", "an existing .toml file") from e
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProtocolError(path, "<syntax>", f"invalid TOML: {e}", "UTF-8 text in TOML 1.0 syntax") from e
    protocol = parse_protocol(data, path)
    if protocol.name != path.stem:
        raise ProtocolError(path, "name", f"{protocol.name!r} differs from the file stem", [repr(path.stem)])
    return protocol


def list_protocols(directory: str | Path | None = None) -> dict[str, Path]:
    """Protocol name -> file, for every `*.toml` in `directory` (default: studies/protocols/), sorted."""
    folder = Path(directory) if directory is not None else PROTOCOLS_DIR
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def load_named(name: str, directory: str | Path | None = None) -> Protocol:
    """Load a protocol of the registry by name."""
    available = list_protocols(directory)
    if name not in available:
        folder = Path(directory) if directory is not None else PROTOCOLS_DIR
        raise ProtocolError(folder, "name", f"no protocol named {name!r}", sorted(available) or ["(none)"])
    return load_protocol(available[name])


# --- validation -------------------------------------------------------------------------------------


def _phase(t: Table) -> Phase:
    placements = tuple(
        parse_placement(p)
        for p in t.tables("placement", ("object", "distribution", "x", "y", "yaw", "components", "block"), [])
    )
    objects = [p.object for p in placements]
    if len(set(objects)) != len(objects):
        t.fail("placement", f"an object is placed twice: {objects}", "each object at most once per phase")
    return Phase(
        name=t.name("name"),
        role=t.string("role", choices=PHASE_ROLES),
        episodes=t.integer("episodes", 1),
        exploration=t.boolean("exploration"),
        person_present=t.boolean("person_present"),
        timeout_s=t.number("timeout_s", positive=True),
        placements=placements,
        params=t.free("params"),
        notes=t.string("notes", ""),
    )


def _review_codes(t: Table) -> tuple[str, ...]:
    return unique_strings(t, "codes", t._get("codes", (list,), "an array of strings", []))


# fmt: off
_ROOT_KEYS = ("format_version", "name", "version", "description", "notes", "robot", "scenario", "seed",
              "world", "learner", "participants", "consent", "instructions", "phases", "review", "study",
              "questionnaires")
_PHASE_KEYS = ("name", "role", "episodes", "exploration", "person_present", "timeout_s", "placement",
               "params", "notes")
# fmt: on


def parse_protocol(data: Mapping[str, Any], file: str | Path = "<dict>") -> Protocol:
    """Validate parsed TOML (or `Protocol.to_dict()` output) into a `Protocol`; `file` is for messages."""
    data = dict(data)
    root = Table(file, "", {k: v for k, v in data.items() if k == "format_version"}, _ROOT_KEYS)
    fmt = root.integer("format_version", 1)
    if fmt not in FORMAT_VERSIONS:
        root.fail("format_version", f"unsupported format version {fmt}", [str(v) for v in FORMAT_VERSIONS])
    root = Table(file, "", data, _ROOT_KEYS)
    name = root.string("name")
    if not NAME_PATTERN.fullmatch(name):
        root.fail("name", f"invalid name {name!r}", "lower-case letters, digits, '_' and '-'")
    from learning.learner_config import LearnerConfigError  # the registries, read here: this module stays light
    from sim.robots import ROBOTS
    from sim.scenarios import SCENARIOS
    from studies.run.learners import LEARNER_CONFIGS, LEARNERS

    robot = root.string("robot", choices=ROBOTS)
    scenario = root.string("scenario", choices=SCENARIOS)
    if SCENARIOS[scenario].robot != robot:
        root.fail(
            "scenario",
            f"{scenario!r} runs on robot {SCENARIOS[scenario].robot!r}, not {robot!r}",
            [s for s, spec in SCENARIOS.items() if spec.robot == robot],
        )
    world = parse_world(root.table("world", WORLD_KEYS), fmt) if "world" in data else WorldSpec()
    learner = root.table("learner", ("kind", "carry_across_participants", "config"))
    learner_kind, learner_config = learner.string("kind", choices=LEARNERS), learner.free("config")
    try:  # the kind's own parser, the one its factory runs: config errors are found here, not at run time
        LEARNER_CONFIGS[learner_kind](learner_config)
    except LearnerConfigError as e:
        raise ProtocolError(file, e.key, e.problem, e.allowed) from e
    participants = parse_participants(root.table("participants", PLAN_KEYS))
    consent = root.table("consent", ("version", "text"))
    phases = tuple(_phase(p) for p in root.tables("phases", _PHASE_KEYS))
    if not phases:
        root.fail("phases", "a protocol needs at least one phase", "one or more [[phases]] tables")
    unique_strings(root, "phases", [p.name for p in phases])
    for role, count in (("training", participants.training), ("test", participants.test)):
        if count and not any(p.role in (role, "all") for p in phases):
            root.fail(
                "phases",
                f"{count} {role} participant(s) but no phase for them",
                f"a phase with role = '{role}' or 'all'",
            )
    return Protocol(
        format_version=fmt,
        name=name,
        version=root.name("version"),
        description=root.string("description", ""),
        robot=robot,
        scenario=scenario,
        seed=root.integer("seed", 0),
        learner=LearnerSpec(
            learner_kind,
            learner.boolean("carry_across_participants"),
            learner_config,
        ),
        participants=participants,
        consent=Consent(consent.name("version"), consent.name("text")),
        instructions=root.table("instructions", ("text",)).name("text"),
        phases=phases,
        notes=root.string("notes", ""),
        world=world,
        review_codes=_review_codes(root.table("review", ("codes",))) if "review" in data else (),
        study=parse_study(root.table("study", STUDY_KEYS)) if "study" in data else StudySpec(),
        questionnaires=parse_questionnaires(root),
        source=Path(file) if isinstance(file, Path) else None,
    )
