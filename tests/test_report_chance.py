"""The report's statistics (issue 19 item 4): chance per phase from the protocol's own numbers, the phases
table and its notes saying them, the boundary figure naming what each learner reached for and drawing the
boundary it learned, readable key results, phase labels that do not overlap."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sim.scenarios import CAN_DROP_BOXES
from studies.protocols.protocol import list_protocols, load_named
from studies.report.build import build_report
from studies.report.chance import chance_levels, protocol_of
from studies.report.data import load_study
from studies.report.figures import LABEL_GAP, phase_labels
from studies.report.html import readable
from studies.report.learner_figures import boundary_view
from studies.report.tables import episode_rows
from studies.run.runner import run_protocol


def _expected(protocol, phase) -> float | None:
    """The chance level read off the protocol file by hand: objects placed on the table for a gestures
    help stage, the boxes a can may drop into for a phase that expects a box, else none."""
    stage = phase.params.get("stage")
    if protocol.learner.kind == "prospective" and stage in ("gaze", "pointing", "skeleton"):
        return 1 / len(phase.placements)
    if phase.params.get("judge") == "can_dropped" and "box" in phase.params:
        return 1 / len(CAN_DROP_BOXES)
    return None


@pytest.mark.parametrize("name", sorted(list_protocols()))
def test_chance_per_phase_follows_the_protocols_own_numbers(name):
    protocol = load_named(name)
    chances = chance_levels(protocol)
    assert set(chances) == {p.name for p in protocol.phases}
    for phase in protocol.phases:
        assert chances[phase.name].level == _expected(protocol, phase), phase.name
        assert chances[phase.name].basis  # every level, or its absence, says why
    if name in ("gaze", "pointing"):  # 000 Fig. 7: 0.25 for 4 objects; the arm-length reach picks nothing
        assert chances["gaze_test" if name == "gaze" else "pointing_test"].level == 0.25
        assert chances["arm_length"].level is None
    if name == "pick_and_place":  # two boxes
        assert {c.level for c in chances.values()} == {0.5}
    if name == "declarative":  # a grasp succeeds or not
        assert {c.level for c in chances.values()} == {None}


def _shortened(name: str, folder: Path, **episodes: int) -> Path:
    """The protocol with one episode a phase (or `episodes[phase]`) and one participant a role."""
    text = load_named(name).source.read_text()
    blocks = text.split("[[phases]]")
    for i, block in enumerate(blocks[1:], 1):
        phase = re.search(r'(?m)^name = "(\w+)"', block)[1]
        blocks[i] = re.sub(r"(?m)^episodes = \d+$", f"episodes = {episodes.get(phase, 1)}", block)
    text = "[[phases]]".join(blocks)
    text = re.sub(r"(?m)^(training|test) = (\d+)$", lambda m: f"{m[1]} = {min(int(m[2]), 1)}", text)
    path = folder / "protocols" / f"{name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def gaze_run(tmp_path_factory) -> Path:
    """gaze with eight arm-length reaches (what its boundary learns from) and one episode elsewhere."""
    base = tmp_path_factory.mktemp("gaze")
    protocol = _shortened("gaze", base / "source", arm_length=8)
    run_protocol(str(protocol), 3, base / "run", progress=False)
    return base / "run"


def _table(html: str, css_id: str) -> list[dict[str, str]]:
    body = re.search(rf'<table id="{css_id}">(.*?)</table>', html, re.S)[1]
    header = re.findall(r"<th>(.*?)</th>", body)
    return [dict(zip(header, re.findall(r"<td[^>]*>(.*?)</td>", row), strict=True))
            for row in re.findall(r"<tr>(<td.*?)</tr>", body)]  # fmt: skip


def test_the_report_gives_each_phase_its_chance_and_judges_against_it(gaze_run, tmp_path):
    # the run folder keeps the (shortened) protocol it ran, so its chance levels are at hand
    study = load_study(gaze_run)
    protocol = protocol_of(gaze_run, study.study.protocol_name, study.study.protocol_hash)
    assert protocol is not None and protocol.source.parent == gaze_run / "protocols"
    chances = chance_levels(protocol)
    html = build_report(gaze_run, tmp_path / "report").read_text()
    phases = {r["phase"]: r for r in _table(html, "phases")}
    assert phases
    for name, row in phases.items():
        level = chances[name].level
        assert row["chance"] == ("none" if level is None else f"{level:.3g}")
        if level is None or row["success_rate"] == "":
            assert row["above_chance"] == ""
        else:
            low = float(row["wilson_95"].split("-")[0])
            assert row["above_chance"] == ("yes" if low > level else "no")
    assert phases["arm_length"]["chance"] == "none"  # touched or not: not marked against 0.25 any more
    notes = re.search(r'<ul id="chance">(.*?)</ul>', html, re.S)[1]
    assert "gaze_test: 0.25: 1 of the 4 objects" in notes and "arm_length: no chance level" in notes
    assert "[" not in "".join(r["value"] for r in _table(html, "key-results"))  # no Python reprs


def test_the_boundary_figure_shows_the_gestures_reaches_and_the_boundary_learned(gaze_run):
    study = load_study(gaze_run)
    rows = episode_rows(study)
    view = boundary_view(study, rows)
    assert view.terms["thing"] == "object" and view.terms["yes"] == "touched"
    reaches = [r for r in rows if r["outcome"] in ("touched", "failed") and r["object_x"] is not None]
    assert len(view.points) == len(reaches) >= 2  # the arm-length trials, nothing of the help stages
    assert [p[2] for p in view.points] == [r["outcome"] == "touched" for r in reaches]
    learned = {(b["feature"], round(b["threshold"], 4)) for ep in (e for s in study.sessions for e in s.episodes)
               if (b := (ep.data or {}).get("boundary")) and b["feature"] in ("obj_x", "obj_y")}  # fmt: skip
    assert set(view.boundaries) == learned
    assert view.title.endswith("and the learned boundary" if learned else "no boundary learned")


def test_phase_labels_never_overlap():
    roomy = [("a", 0.0), ("b", 10.0), ("c", 20.0)]
    labels, key = phase_labels(roomy, 30.0)
    assert key == "" and [t for _, t in labels] == [" a", " b", " c"]
    crowded = [("background", 0.0), ("stage1_train", 1.0), ("stage1_test", 2.0), ("stage2", 60.0),
               ("background", 100.0), ("stage1_train", 101.0)]  # fmt: skip
    labels, key = phase_labels(crowded, 200.0)
    xs = [x for x, _ in labels]
    assert all(b - a >= 0.012 * 200 for a, b in zip(xs, xs[1:], strict=False))  # numbers with room
    assert key == "phases: 1: background, 2: stage1 train, 3: stage1 test, 4: stage2"
    assert {t.strip() for _, t in labels} <= {"1", "2", "3", "4"}
    assert LABEL_GAP * 200 > 1.0  # the names would not have fitted


def test_key_results_read_as_text():
    assert readable({"red": "box2", "green": "box1"}) == "red: box2; green: box1"
    assert readable([0.25, 0.5]) == "0.25, 0.5"
    assert readable({"gaze": ["st_human", "st_obj"], "pointing": []}) == "gaze: (st_human, st_obj); pointing: none"
    assert readable(True) == "yes" and readable(None) is None and readable(3) == 3
