"""A protocol's [study] section and [[questionnaires]]: parsed strictly (a one-line error naming the key),
the ready blocks as published (Godspeed's 24 anchor pairs in five scales, NASA-TLX's six 0-100 subscales),
answers checked item by item, blocks scored, and protocols without the sections keeping their hash."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from studies.errors import ProtocolError
from studies.protocols.protocol import load_named, load_protocol, parse_protocol
from studies.questionnaires.blocks import GODSPEED, NASA_TLX, godspeed, nasa_tlx
from studies.questionnaires.items import AnswerError
from studies.questionnaires.scoring import scores

FIXTURE = Path(__file__).resolve().parent / "protocols" / "study_prolific.toml"


@pytest.fixture(scope="module")
def base() -> dict:
    return load_protocol(FIXTURE).to_dict()


def with_(base: dict, **sections) -> dict:
    data = copy.deepcopy(base)
    data.update(sections)
    return data


def test_the_fixture_round_trips_and_protocols_without_the_sections_keep_their_hash(base):
    p = load_protocol(FIXTURE)
    assert parse_protocol(p.to_dict()) == p and parse_protocol(p.to_dict()).hash == p.hash
    assert p.title == "Working with a robot arm"
    assert [q.name for q in p.questionnaires_at("after")] == ["godspeed", "workload"]
    demo = load_named("demo")
    assert "study" not in demo.to_dict() and "questionnaires" not in demo.to_dict()
    assert demo.title == demo.description and demo.questionnaires == ()
    changed = parse_protocol(with_(base, study={**base["study"], "title": "Another title"}))
    assert changed.hash != p.hash  # what participants see is part of the protocol


def test_the_ready_blocks_are_the_published_instruments():
    assert [len(v) for v in GODSPEED.values()] == [5, 6, 5, 5, 3]  # 24 items, Bartneck et al. 2009
    items = godspeed()
    assert len(items) == 24 and {i.points for i in items} == {5} and items[0].anchors == ("Fake", "Natural")
    assert items[-1].anchors == ("Quiescent", "Surprised") and items[-1].id == "perceived_safety_3"
    tlx = nasa_tlx()
    assert [i.id for i in tlx] == ["mental", "physical", "temporal", "performance", "effort", "frustration"]
    assert all(i.values() == list(range(0, 101, 5)) for i in tlx)  # 21 gradations
    assert tlx[3].anchors == ("Perfect", "Failure") and tlx[0].anchors == ("Very Low", "Very High")
    assert NASA_TLX["temporal"][1] == "How hurried or rushed was the pace of the task?"
    assert [i.scale for i in godspeed(["likeability"])] == ["likeability"] * 5


@pytest.mark.parametrize(
    "change, key",
    [
        ({"study": {"completion_url": "ftp://x/done"}}, "study.completion_url"),
        ({"study": {"completion_url": "https://x/done?cc={cc}"}}, "study.completion_url"),
        ({"study": {"completion_code": "has space"}}, "study.completion_code"),
        ({"study": {"colour": "red"}}, "study.colour"),
        ({"questionnaires": [{"name": "q", "when": "during", "block": "godspeed"}]}, "questionnaires[0].when"),
        ({"questionnaires": [{"name": "q", "when": "after", "block": "sus"}]}, "questionnaires[0].block"),
        ({"questionnaires": [{"name": "q", "when": "after", "block": "godspeed", "scales": ["cuteness"]}]},
         "questionnaires[0].scales[0]"),
        ({"questionnaires": [{"name": "q", "when": "after", "items": []}]}, "questionnaires[0].items"),
        ({"questionnaires": [{"name": "q", "when": "after", "items": [{"id": "a", "kind": "slider", "text": "?"}]}]},
         "questionnaires[0].items[0].kind"),
        ({"questionnaires": [{"name": "q", "when": "after", "items": [
            {"id": "a", "kind": "likert", "text": "?", "points": 5, "anchors": ["a", "b", "c"]}]}]},
         "questionnaires[0].items[0].anchors"),
        ({"questionnaires": [{"name": "q", "when": "after", "items": [
            {"id": "a", "kind": "single", "text": "?", "choices": ["x", "x"]}]}]},
         "questionnaires[0].items[0].choices"),
        ({"questionnaires": [{"name": "q", "when": "after", "items": [
            {"id": "a", "kind": "number", "text": "?", "points": 3}]}]},
         "questionnaires[0].items[0].points"),
        ({"questionnaires": [{"name": "q", "when": "after", "block": "godspeed"},
                             {"name": "q", "when": "before", "block": "nasa_tlx"}]}, "questionnaires"),
    ],
)  # fmt: skip
def test_bad_sections_are_one_line_errors_naming_the_key(base, change, key):
    with pytest.raises(ProtocolError) as e:
        parse_protocol(with_(base, **change), "p.toml")
    assert f"p.toml: {key}:" in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_answers_are_checked_item_by_item_and_blocks_scored():
    p = load_protocol(FIXTURE)
    about = p.questionnaires_at("before")[0]
    values, errors = about.check({"age": "40", "devices": ["touch screen", "mouse"], "expect": 5}, final=True)
    assert values == {"age": 40, "devices": ["mouse", "touch screen"], "expect": 5}  # choices in the item's order
    assert errors == {"robots_before": "this question needs an answer"}
    values, errors = about.check({"age": 17.5, "expect": 2.5, "robots_before": True}, final=False)
    assert values == {} and set(errors) == {"age", "expect", "robots_before"}
    (age,) = [i for i in about.items if i.id == "age"]
    with pytest.raises(AnswerError, match="from 18 to 99"):
        age.check(120)
    with pytest.raises(AnswerError, match="give a number"):
        age.check("nan")
    assert p.study.completion_link("A B/C") == "https://app.prolific.com/submissions/complete?cc=A%20B%2FC"
    tlx = {"mental": 10, "physical": 20, "temporal": 30, "performance": 40, "effort": 50, "frustration": 60}
    assert scores("nasa_tlx", tlx)["raw_tlx"] == 35.0 and "raw_tlx" not in scores("nasa_tlx", {"mental": 10})
    godspeed_scores = scores("godspeed", {"likeability_1": 2, "likeability_2": 4, "animacy_1": 5})
    assert godspeed_scores == {"animacy": 5, "likeability": 3}
    assert scores("", {"age": 3}) == {}
