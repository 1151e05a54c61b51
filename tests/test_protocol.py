"""Protocols: loading, strict validation with useful messages, hashing, and schedule compilation."""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import replace
from pathlib import Path

import pytest

from studies.errors import ProtocolError, StudiesError
from studies.participants.profiles import PROFILES
from studies.protocols.participant_spec import ProfileWeight
from studies.protocols.placement_spec import Placement, PlacementComponent
from studies.protocols.protocol import (
    PROTOCOLS_DIR,
    Protocol,
    list_protocols,
    load_named,
    load_protocol,
    parse_protocol,
    protocol_hash,
)
from studies.protocols.schedule import compile_schedule
from studies.run.learners import LEARNERS

DEMO_TEXT = (PROTOCOLS_DIR / "demo.toml").read_text()


def _write(tmp_path: Path, text: str, stem: str = "demo") -> Path:
    path = tmp_path / f"{stem}.toml"
    path.write_text(text)
    return path


def _plan(protocol: Protocol, **changes) -> Protocol:
    return replace(protocol, participants=replace(protocol.participants, **changes))


def test_demo_loads_with_the_documented_shape():
    p = load_protocol(PROTOCOLS_DIR / "demo.toml")
    assert (p.name, p.robot, p.scenario, p.learner.kind) == (
        "demo",
        "katana",
        "katana_pick_place",
        "scripted",
    )
    assert (p.participants.training, p.participants.test) == (2, 1)
    assert [(ph.name, ph.role, ph.episodes) for ph in p.phases] == [
        ("train", "training", 2),
        ("test", "test", 2),
    ]
    assert p.phases[0].placements[0].components[0].x == (0.39, 0.41)  # on the pick-up place, where the script grasps
    assert p.phases[1].placements[0].components[0].x == (0.40, 0.40)
    assert p.phases[0].timeout_s == 60.0 and p.source == PROTOCOLS_DIR / "demo.toml"
    assert len(p.hash) == 64 and p.hash == protocol_hash(p)
    assert issubclass(ProtocolError, StudiesError)


@pytest.mark.parametrize("name", sorted(list_protocols()))
def test_every_registered_protocol_loads_and_compiles(name):
    p = load_named(name)
    assert p.name == name
    assert p.learner.kind in LEARNERS
    schedule = compile_schedule(p)
    assert len(schedule.participants) == p.participants.count
    for ps in schedule.participants:
        assert ps.episodes, ps.code
        for ep in ps.episodes:
            assert all(math.isfinite(v) for pl in ep.placements for v in (pl.x, pl.y, pl.yaw))
    json.dumps(schedule.to_dict())
    assert parse_protocol(p.to_dict(), p.source) == p  # to_dict is the canonical, re-loadable content


def test_registry_is_sorted_and_unknown_names_list_the_available_ones():
    names = list(list_protocols())
    assert "demo" in names and names == sorted(names)
    with pytest.raises(ProtocolError, match="no protocol named 'nope'") as info:
        load_named("nope")
    assert "demo" in str(info.value)


SECOND_PHASE = "episodes = 2\nexploration = false"
MALFORMED = {
    "unknown key": ("seed = 0", 'seed = 0\ncolour = "red"', "colour", "format_version, instructions"),
    "unknown nested key": ('kind = "scripted"', 'kind = "scripted"\nrate = 1', "learner.rate", "config"),
    "wrong type": ("episodes = 2", 'episodes = "two"', "phases[0].episodes", "an integer >= 1"),
    "bool for int": ("training = 2", "training = true", "participants.training", "an integer >= 0"),
    "bad enum": ('robot = "katana"', 'robot = "baxter"', "robot", "dexter, katana"),
    "bad learner": ('kind = "scripted"', 'kind = "magic"', "learner.kind", ", ".join(LEARNERS)),
    "robot mismatch": ('robot = "katana"', 'robot = "dexter"', "scenario", "dexter_table, dexter_gestures"),
    "negative episodes": (SECOND_PHASE, "episodes = -1\nexploration = false", "phases[1].episodes", ">= 1"),
    "zero timeout": ("timeout_s = 60.0", "timeout_s = 0", "phases[0].timeout_s", "> 0"),
    "low > high": ("x = [0.39, 0.41]", "x = [0.41, 0.39]", "phases[0].placement.x", "low <= high"),
    "short range": ("x = [0.39, 0.41]", "x = [0.39]", "phases[0].placement.x", "[low, high]"),
    "range for fixed": ("x = 0.40", "x = [0.3, 0.4]", "phases[1].placement.x", "a finite number"),
    "bad distribution": (
        'distribution = "fixed"',
        'distribution = "gauss"',
        "phases[1].placement.distribution",
        "mixture",
    ),
    "missing key": ("exploration = true\n", "", "phases[0].exploration", "true or false"),
    "name mismatch": ('name = "demo"', 'name = "other"', "name", "'demo'"),
    "format version": ("format_version = 1", "format_version = 3", "format_version", "allowed: 1, 2"),
    "world in format 1": ("seed = 0\n", "seed = 0\n[world]\nimage_hz = 5.0\n", "world", "format_version = 2"),
    "no profiles": (
        '[[participants.profiles]]\nname = "naive"\nweight = 1.0',
        "",
        "participants.profiles",
        "[[participants.profiles]]",
    ),
    "unknown profile": ('name = "naive"', 'name = "nobody"', "participants.profiles[0].name", ", ".join(PROFILES)),
    "duplicate phase": ('name = "test"', 'name = "train"', "phases", "unique names"),
    "date in config": (
        "[learner.config]",
        "[learner.config]\nwhen = 2024-01-01",
        "learner.config.when",
        "no dates",
    ),
    "invalid TOML": ("seed = 0", "seed = = 0", "<syntax>", "TOML 1.0"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_protocols_name_file_key_and_allowed_values(tmp_path, case):
    old, new, key, allowed = MALFORMED[case]
    assert old in DEMO_TEXT
    path = _write(tmp_path, DEMO_TEXT.replace(old, new, 1))
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    message = str(info.value)
    assert str(path) in message and f": {key}: " in message and allowed in message, message
    assert info.value.key == key


def test_missing_file_is_a_protocol_error(tmp_path):
    with pytest.raises(ProtocolError, match="cannot read"):
        load_protocol(tmp_path / "absent.toml")


def test_hash_ignores_comments_and_spelling_but_not_values(tmp_path):
    base = load_protocol(_write(tmp_path, DEMO_TEXT)).hash
    commented = DEMO_TEXT.replace("seed = 0", "seed   =   0   # a comment\n\n# another")
    assert load_protocol(_write(tmp_path, commented)).hash == base
    assert load_protocol(_write(tmp_path, DEMO_TEXT.replace("timeout_s = 60.0", "timeout_s = 60"))).hash == base
    changed = DEMO_TEXT.replace("episodes = 2", "episodes = 3", 1)
    assert load_protocol(_write(tmp_path, changed)).hash != base
    assert load_protocol(_write(tmp_path, DEMO_TEXT.replace('version = "1.0"', 'version = "1.1"'))).hash != base


def test_schedule_is_deterministic_in_protocol_and_seed():
    p = load_named("demo")
    a, b = compile_schedule(p, 7), compile_schedule(p, 7)
    assert a == b and a.to_json() == b.to_json()
    assert a.to_dict()["protocol_hash"] == p.hash and a.seed == 7
    assert compile_schedule(p).seed == p.seed

    def placements(s):
        return [(pl.x, pl.y) for ps in s.participants for e in ps.episodes for pl in e.placements]

    assert placements(compile_schedule(p, 8)) != placements(a)
    first = a.participants[0]
    assert (first.code, first.role, first.profile) == ("P01", "training", "naive")
    assert [(e.phase, e.index) for e in first.episodes] == [("train", 0), ("train", 1)]
    assert [(e.phase, e.exploration) for e in a.participant("P03").episodes] == [("test", False)] * 2
    for e in first.episodes:
        assert 0.39 <= e.placements[0].x <= 0.41 and -0.01 <= e.placements[0].y <= 0.01
    with pytest.raises(ProtocolError, match="seed"):
        compile_schedule(p, -1)


def test_adding_participants_leaves_earlier_schedules_unchanged():
    p = _plan(load_named("demo"), groups=("A", "B"), counterbalance="random")
    base = compile_schedule(p, 3).participants
    more_test = compile_schedule(_plan(p, test=3), 3).participants
    assert more_test[: len(base)] == base
    more_training = compile_schedule(_plan(p, training=4), 3).participants
    assert more_training[:2] == base[:2]


def test_latin_square_balances_groups_within_one():
    p = _plan(load_named("demo"), training=4, test=3, groups=("A", "B", "C"), counterbalance="latin_square")
    participants = compile_schedule(p).participants
    for subset in (participants, participants[:4], participants[4:]):
        counts = Counter(ps.group for ps in subset)
        assert set(counts) <= {"A", "B", "C"} and max(counts.values()) - min(counts.values(), default=0) <= 1
    assert Counter(ps.group for ps in participants) == {"A": 3, "B": 2, "C": 2}


def test_random_and_none_counterbalancing():
    p = _plan(load_named("demo"), training=30, groups=("A", "B"), counterbalance="random")
    groups = [ps.group for ps in compile_schedule(p, 1).participants]
    assert set(groups) == {"A", "B"} and groups == [ps.group for ps in compile_schedule(p, 1).participants]
    assert {ps.group for ps in compile_schedule(_plan(p, counterbalance="none")).participants} == {"A"}
    assert {ps.group for ps in compile_schedule(_plan(p, groups=())).participants} == {None}


def test_profiles_are_drawn_by_weight():
    profiles = (ProfileWeight("naive", 3.0), ProfileWeight("bored", 1.0))
    p = _plan(load_named("demo"), training=400, profiles=profiles)
    share = Counter(ps.profile for ps in compile_schedule(p).participants)["naive"] / 401
    assert 0.68 < share < 0.82


def test_learner_reset_follows_carry_across_participants():
    p = load_named("demo")
    assert [ps.reset_learner for ps in compile_schedule(p).participants] == [True, False, False]
    fresh = replace(p, learner=replace(p.learner, carry_across_participants=False))
    assert all(ps.reset_learner for ps in compile_schedule(fresh).participants)


def test_latin_square_phase_orders_and_mixture_placements():
    p = load_named("demo")
    mixture = Placement(
        "ball",
        "mixture",
        (
            PlacementComponent("fixed", (0.5, 0.5), (0.0, 0.0)),
            PlacementComponent("uniform", (1.0, 2.0), (1.0, 2.0)),
        ),
    )
    phases = (replace(p.phases[0], role="all", placements=(mixture,)), replace(p.phases[1], role="all"))
    p = _plan(replace(p, phases=phases), counterbalance="latin_square", counterbalance_phases=True)
    s = compile_schedule(p)
    assert [ps.episodes[0].phase for ps in s.participants] == ["train", "test", "train"]
    drawn = [e.placements[0] for ps in s.participants for e in ps.episodes if e.phase == "train"]
    assert {d.component for d in drawn} <= {0, 1}
    for d in drawn:
        assert (d.x, d.y) == (0.5, 0.0) if d.component == 0 else 1.0 <= d.x <= 2.0 and 1.0 <= d.y <= 2.0


def test_the_documented_example_loads_and_compiles(tmp_path):
    docs = Path(__file__).parents[1] / "docs" / "protocols.md"
    example = docs.read_text().split("```toml\n", 1)[1].split("```", 1)[0]
    p = load_protocol(_write(tmp_path, example, "gaze_pilot"))
    assert [pl.object for pl in p.phases[0].placements] == ["ball", "box"]
    assert p.phases[0].placements[1].components[0].weight == 0.5 and p.learner.config["alpha"] == 0.1
    s = compile_schedule(p)
    assert [ps.group for ps in s.participants] == ["pointing", "gaze"] * 4
    assert {ps.profile for ps in s.participants} <= {"naive", "robot_experienced"}
    box = [e.placements[1] for ps in s.participants for e in ps.episodes if e.phase == "train"]
    assert all((b.x, b.y) == (0.6, -0.25) or 0.5 <= b.x <= 0.7 for b in box)
    assert all(-3.15 < e.placements[0].yaw < 3.15 for ps in s.participants for e in ps.episodes)
    assert s.participants[5].episodes[0].params == {} and s.participants[0].episodes[0].params["rewarded_object"]


# -- the [world] section (format 2) -------------------------------------------------------------------

DEMO_V2 = DEMO_TEXT.replace("format_version = 1", "format_version = 2", 1)
WORLD = "[world]\ncamera = { width = 160, height = 120 }\nimage_hz = 5.0\n"


def _with_world(world: str) -> str:
    return DEMO_V2.replace("seed = 0\n", f"seed = 0\n\n{world}\n", 1)


def test_the_world_section_sets_the_worlds_cameras_and_keeps_old_protocols_as_they_were(tmp_path):
    from sim.world import WorldConfig
    from studies.protocols.world_spec import WorldSpec
    from studies.run.runner import world_config_for

    p = load_protocol(_write(tmp_path, _with_world(WORLD)))
    assert p.world == WorldSpec(160, 120, 5.0) and p.to_dict()["world"] == {
        "camera": {"width": 160, "height": 120},
        "image_hz": 5.0,
    }
    assert parse_protocol(p.to_dict(), p.source) == p
    config = world_config_for(p)
    assert (config.image_width, config.image_height, config.camera_rate_hz) == (160, 120, 5.0)
    assert world_config_for(p, WorldConfig(render_cameras=False)).render_cameras is False  # the rest is kept

    # Left out, a key is the world's default; an absent or empty [world] is not in the hash.
    only_hz = load_protocol(_write(tmp_path, _with_world("[world]\nimage_hz = 5.0")))
    assert (world_config_for(only_hz).image_width, world_config_for(only_hz).camera_rate_hz) == (80, 5.0)
    bare = load_protocol(_write(tmp_path, DEMO_V2))
    assert bare.world == WorldSpec() and "world" not in bare.to_dict()
    assert load_protocol(_write(tmp_path, _with_world("[world]"))).hash == bare.hash != p.hash
    assert world_config_for(bare) == WorldConfig()

    # Format 1 protocols (demo, pick_and_place) load as before: no world section, the world's defaults.
    for name in ("demo", "pick_and_place"):
        old = load_named(name)
        assert old.format_version == 1 and "world" not in old.to_dict() and world_config_for(old) == WorldConfig()
    declarative = load_named("declarative")
    assert declarative.format_version == 2 and declarative.world == WorldSpec(320, 240, 10.0)
    assert "camera" not in declarative.learner.config


BAD_WORLDS = {
    "unknown key": ("[world]\nfps = 10", "world.fps", "camera, image_hz"),
    "not a table": ('world = "big"', "world", "a table"),
    "camera not a table": ("[world]\ncamera = 320", "world.camera", "a table"),
    "camera unknown key": ("[world]\ncamera = { width = 32, height = 24, d = 3 }", "world.camera.d", "height, width"),
    "camera without height": ("[world]\ncamera = { width = 320 }", "world.camera.height", "an integer in [12, 960]"),
    "width too small": ("[world]\ncamera = { width = 8, height = 120 }", "world.camera.width", "[16, 1280]"),
    "width too large": ("[world]\ncamera = { width = 4000, height = 120 }", "world.camera.width", "[16, 1280]"),
    "width a float": ("[world]\ncamera = { width = 320.5, height = 240 }", "world.camera.width", "an integer"),
    "height a bool": ("[world]\ncamera = { width = 320, height = true }", "world.camera.height", "an integer"),
    "image_hz zero": ("[world]\nimage_hz = 0", "world.image_hz", "> 0"),
    "image_hz too fast": ("[world]\nimage_hz = 500.0", "world.image_hz", "(0, 100]"),
    "image_hz a string": ('[world]\nimage_hz = "fast"', "world.image_hz", "a finite number"),
}


@pytest.mark.parametrize("case", sorted(BAD_WORLDS))
def test_a_bad_world_section_names_file_key_and_allowed_values(tmp_path, case):
    world, key, allowed = BAD_WORLDS[case]
    path = _write(tmp_path, _with_world(world))
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    message = str(info.value)
    assert str(path) in message and f": {key}: " in message and allowed in message, message
    assert info.value.key == key


@pytest.mark.parametrize("path", sorted((Path(__file__).parent / "protocols").glob("*.toml")), ids=lambda p: p.stem)
def test_the_test_protocols_load_and_compile(path):
    p = load_protocol(path)
    assert compile_schedule(p).participants and parse_protocol(p.to_dict(), p.source) == p
