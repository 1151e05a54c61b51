"""docs/foxglove_layout.json shows a recorded session with no further setup: every topic it names is a channel
of a real recording, its plot paths select values that the recorded messages hold, and every joint of every
robot (Katana's arm and gripper; Dexter's two WAM arms, hands and head) is plotted."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sim.world import World, WorldConfig
from studies.recording import SessionReader, SessionRecorder
from studies.run.runner import run_protocol
from studies.run.session_log import LogRates, SessionLog

LAYOUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove_layout.json"
_PATH = re.compile(r'^(?P<topic>/[\w/]+)(\{(?P<key>\w+)=="(?P<value>\w+)"\})?\.(?P<field>[\w.]+)(\[(?P<i>\d+)\])?$')


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    run_protocol("demo", 0, out, participants=1, progress=False)
    return sorted(out.glob("*.mcap"))[0]


@pytest.fixture(scope="module")
def dexter_recording(tmp_path_factory) -> Path:
    """A few control steps of Dexter recorded as a session records them (no protocol runs Dexter briefly)."""
    path = tmp_path_factory.mktemp("dexter") / "dexter.mcap"
    world = World(WorldConfig(render_cameras=False))
    try:
        world.reset("dexter_table", 0)
        with SessionRecorder.open(path, {"session_id": "dexter", "scenario": "dexter_table"}) as rec:
            log = SessionLog(rec, world, "P01", "none", LogRates())
            log.scene()
            for _ in range(10):
                log.tick(world.step({}))
    finally:
        world.close()
    return path


def _plots(doc: dict) -> list[dict]:
    return [p for k, c in doc["configById"].items() if k.startswith("Plot") for p in c["paths"]]


def _select(message: dict, m: re.Match):
    if m["key"] and str(message.get(m["key"])) != m["value"]:
        return None
    value = message
    for part in m["field"].split("."):
        value = value.get(part) if isinstance(value, dict) else None
    if m["i"] is not None:
        value = value[int(m["i"])] if isinstance(value, list) and int(m["i"]) < len(value) else None
    return value


def test_the_layout_is_foxgloves_panel_format_with_3d_camera_and_plots():
    doc = json.loads(LAYOUT.read_text())
    kinds = {panel.split("!")[0] for panel in doc["configById"]}
    assert {"3D", "Image", "Plot"} <= kinds
    placed = set(re.findall(r'"(\w+![\w-]+)"', json.dumps(doc["layout"])))
    tabs = {t["layout"] for c in doc["configById"].values() for t in c.get("tabs", [])}
    assert placed | tabs == set(doc["configById"])  # every panel is on screen, none dangles


def test_every_topic_and_plot_path_of_the_layout_resolves_in_a_recording(recording, dexter_recording):
    doc = json.loads(LAYOUT.read_text())
    resolved = set()
    for path in (recording, dexter_recording):
        with SessionReader(path) as reader:
            channels = {c.topic for c in reader._summary.channels.values()}
            robot = next(iter(reader.messages(["/joint_states"]))).data["robot"]
            if path == recording:
                topics = set(doc["configById"]["3D!review"]["topics"])
                topics |= {c["topicPath"] for k, c in doc["configById"].items() if k.startswith("RawMessages")}
                katana_camera = doc["configById"]["Image!katana"]["imageMode"]["imageTopic"]
                assert topics | {katana_camera} <= channels
            for plot in _plots(doc):
                m = _PATH.match(plot["value"])
                assert m, f"unexpected message path {plot['value']}"
                if m["key"] == "robot" and m["value"] != robot:
                    continue  # another robot's joints
                if m["topic"] == "/learner/decisions" or path == dexter_recording and m["key"] != "robot":
                    continue  # the scripted demo learner reports no reward; pick_and_place's does
                assert m["topic"] in channels, plot["value"]
                values = [_select(msg.data, m) for msg in reader.messages([m["topic"]])]
                assert any(isinstance(v, int | float) for v in values), f"{plot['value']} selects no number in {path}"
                resolved.add(plot["value"])
    assert {p["value"] for p in _plots(doc) if "/learner/decisions" not in p["value"]} == resolved


@pytest.mark.parametrize("scenario", ["katana_pick_place", "dexter_table"])
def test_every_joint_of_every_robot_is_plotted_once_under_its_name(scenario):
    world = World(WorldConfig(render_cameras=False))
    try:
        world.reset(scenario, 0)
        names = [n for g in world.groups for n in world.joint_names(g)]  # the order of /joint_states
        robot = world.robot
    finally:
        world.close()
    plotted = {}
    for plot in _plots(json.loads(LAYOUT.read_text())):
        m = _PATH.match(plot["value"])
        if m and m["topic"] == "/joint_states" and m["value"] == robot:
            assert int(m["i"]) not in plotted, plot["value"]
            plotted[int(m["i"])] = plot["label"]
    assert plotted == dict(enumerate(names))
    assert len(names) == {"katana": 6, "dexter": 24}[robot]  # Dexter: two 7-joint arms, two 4-joint hands, head
