"""Every learner kind's `[learner.config]` keys: documented in docs/protocols.md with the code's defaults,
and checked when a protocol file is loaded (unknown keys, wrong types, values out of range), not at run time."""

from __future__ import annotations

import dataclasses
import inspect
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from learning.cognitive_map.learner import CognitiveMapLearner
from learning.control_basis.learner import ControlBasisConfig
from learning.gestures.learner import GestureConfig
from learning.learner_config import config_fields
from learning.scripted import ScriptedLearner
from studies.errors import ProtocolError
from studies.protocols.protocol import PROTOCOLS_DIR, load_protocol
from studies.run.learners import LEARNER_CONFIGS, LEARNERS

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs" / "protocols.md"
CONFIGS = {  # kind -> what its config is read into, and the constructor arguments that are not config
    "scripted": (ScriptedLearner, ()),
    "cognitive_map": (CognitiveMapLearner, ("rng",)),
    "control_basis": (ControlBasisConfig, ()),
    "prospective": (GestureConfig, ()),
}
ROBOT = {"scripted": "katana", "cognitive_map": "katana", "control_basis": "dexter", "prospective": "dexter"}
SCENARIO = {"katana": "katana_pick_place", "dexter": "dexter_table"}


def _plain(value: Any) -> Any:
    """A default as TOML writes it: tuples are arrays, numpy scalars numbers."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value.item() if hasattr(value, "item") else value


def _code_keys(target: Any, skip: tuple[str, ...] = (), prefix: str = "") -> dict[str, Any]:
    """Dotted key -> default of a config, nested dataclasses walked (with their defaults in the parent)."""
    out = {}
    for key, (_, default) in config_fields(target, skip).items():
        if dataclasses.is_dataclass(default):
            out.update(_code_keys(default, prefix=f"{prefix}{key}."))
        else:
            out[prefix + key] = _plain(default)
    return out


def _doc_keys() -> dict[str, dict[str, Any]]:
    """kind -> dotted key -> default, from the tables of docs/protocols.md's "Learner config"."""
    section = DOCS.read_text().split("\n## Learner config\n", 1)[1].split("\n## ", 1)[0]
    out: dict[str, dict[str, Any]] = {}
    for block in section.split("\n### `")[1:]:
        kind, body = block.split("`", 1)
        rows = re.findall(r"^\| `([\w.]+)` \| `(.+?)` \| (.+) \|$", body, re.M)
        assert rows and all(meaning.strip() for _, _, meaning in rows), kind
        cell = {"(none)": None, "(required)": inspect.Parameter.empty}
        out[kind] = {k: cell[d] if d in cell else tomllib.loads(f"v = {d}")["v"] for k, d, _ in rows}
    return out


def test_every_kind_has_a_config_parser_and_a_docs_table():
    assert set(CONFIGS) == set(LEARNERS) == set(LEARNER_CONFIGS) == set(_doc_keys())


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_the_docs_list_every_config_key_with_the_codes_default(kind):
    code, docs = _code_keys(*CONFIGS[kind]), _doc_keys()[kind]
    assert sorted(set(code) - set(docs)) == [], "keys the docs lack"
    assert sorted(set(docs) - set(code)) == [], "keys the code lacks"
    assert {k: v for k, v in docs.items() if v != code[k]} == {}, "defaults that differ from the code's"


def test_a_nested_table_keeps_its_parents_default():  # prospective's base perception learns no background
    config = LEARNER_CONFIGS["prospective"]({"perception": {"base": {"process_width": 80}}})
    assert config.perception.base.process_width == 80 and not config.perception.base.learn_background


BAD = {  # kind -> [learner.config] text, the key path the error names, a word of what is allowed
    "scripted": [
        ("speed = 1.0\n" + "[[learner.config.waypoints]]\narm = [0.0]\n", "learner.config.speed", "max_speed"),
        ('max_speed = "fast"\n[[learner.config.waypoints]]\narm = [0.0]\n', "learner.config.max_speed", "a number"),
        ("max_speed = -1.0\n[[learner.config.waypoints]]\narm = [0.0]\n", "learner.config.max_speed", "> 0"),
        ("linger = 1.0\n", "learner.config.waypoints", "array"),
        ('[[learner.config.waypoints]]\narm = [0.0, "up"]\n', "learner.config.waypoints[0].arm[1]", "a number"),
    ],
    "cognitive_map": [
        ("vigilence = 0.05\n", "learner.config.vigilence", "vigilance"),
        ("inhibit_return = 1\n", "learner.config.inhibit_return", "true or false"),
        ("link_weight = 1.0\n", "learner.config.link_weight", "(0, 1)"),
        ("colour_region = [0.25, 0.75]\n", "learner.config.colour_region", "an array [a number, a number"),
    ],
    "control_basis": [
        ("camera = { width = 320 }\n", "learner.config.camera", "perception"),
        ('epsilon = "abc"\n', "learner.config.epsilon", "a number"),
        ("max_actions = -1\n", "learner.config.max_actions", "an integer >= 1"),
        ("perception = 3\n", "learner.config.perception", "a table"),
        ('[learner.config.perception]\nthreshold = "x"\n', "learner.config.perception.threshold", "a number"),
        ("[learner.config.perception]\nthreshold = 300\n", "learner.config.perception.threshold", "[0, 255]"),
        ("[learner.config.reward]\naction_cost = 0.5\n", "learner.config.reward.action_cost", "<= 0"),
        ("[learner.config.look_around]\npans = []\n", "learner.config.look_around.pans", "at least one"),
    ],
    "prospective": [
        ("lambda = 0.6\n", "learner.config.lambda", "lam"),
        ("max_actions = 2.5\n", "learner.config.max_actions", "an integer"),
        ("lam = 1.5\n", "learner.config.lam", "[0, 1]"),
        ('boundary = ["elbow", 1.1, true]\n', "learner.config.boundary", "obj_x"),
        ("[learner.config.perception.base]\nmin_area = 2.0\n", "learner.config.perception.base.min_area", "[0, 1]"),
        ("[learner.config.perception]\nbase = []\n", "learner.config.perception.base", "a table"),
    ],
}
PROTOCOL = """format_version = 2
name = "{name}"
version = "1"
robot = "{robot}"
scenario = "{scenario}"
seed = 0
[participants]
kind = "simulated"
training = 1
test = 0
[[participants.profiles]]
name = "naive"
weight = 1.0
[consent]
version = "1"
text = "test"
[instructions]
text = "test"
[[phases]]
name = "only"
role = "training"
episodes = 1
exploration = true
person_present = false
timeout_s = 1.0
[learner]
kind = "{kind}"
carry_across_participants = true
[learner.config]
{config}"""


def _write(tmp_path: Path, kind: str, config: str) -> Path:
    path = tmp_path / f"bad_{kind}.toml"
    robot = ROBOT[kind]
    path.write_text(PROTOCOL.format(name=path.stem, robot=robot, scenario=SCENARIO[robot], kind=kind, config=config))
    return path


@pytest.mark.parametrize(
    ("kind", "config", "key", "allowed"), [(k, *case) for k, cases in BAD.items() for case in cases]
)
def test_a_bad_learner_config_is_the_protocols_load_error(tmp_path, kind, config, key, allowed):
    path = _write(tmp_path, kind, config)
    with pytest.raises(ProtocolError) as raised:
        load_protocol(path)
    message = str(raised.value)
    assert raised.value.key == key and raised.value.file == str(path), message
    assert message.startswith(f"{path}: {key}: ") and "\n" not in message and allowed in raised.value.allowed, message


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_a_good_learner_config_loads(tmp_path, kind):
    config = "[[learner.config.waypoints]]\narm = [0.0]\n" if kind == "scripted" else ""
    assert load_protocol(_write(tmp_path, kind, config)).learner.kind == kind


SHIPPED = sorted([*PROTOCOLS_DIR.glob("*.toml"), *(ROOT / "tests" / "protocols").glob("*.toml")])


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_protocol_loads_and_its_learner_config_parses(path):
    protocol = load_protocol(path)
    LEARNER_CONFIGS[protocol.learner.kind](protocol.learner.config)  # what the factory will read at run time
