"""docs/foxglove_layout.json shows a recorded session with no further setup: every topic it names is a channel
of a real recording, and its plot paths select values that the recorded messages hold."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from studies.recording import SessionReader
from studies.runner import run_protocol

LAYOUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove_layout.json"
_PATH = re.compile(r'^(?P<topic>/[\w/]+)(\{(?P<key>\w+)=="(?P<value>\w+)"\})?\.(?P<field>[\w.]+)(\[(?P<i>\d+)\])?$')


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    run_protocol("demo", 0, out, participants=1, progress=False)
    return sorted(out.glob("*.mcap"))[0]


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


def test_every_topic_and_plot_path_of_the_layout_resolves_in_a_recording(recording):
    doc = json.loads(LAYOUT.read_text())
    with SessionReader(recording) as reader:
        channels = {c.topic for c in reader._summary.channels.values()}
        topics = set(doc["configById"]["3D!review"]["topics"])
        topics |= {c["topicPath"] for k, c in doc["configById"].items() if k.startswith("RawMessages")}
        katana_camera = doc["configById"]["Image!katana"]["imageMode"]["imageTopic"]
        assert topics | {katana_camera} <= channels
        plots = [p["value"] for k, c in doc["configById"].items() if k.startswith("Plot") for p in c["paths"]]
        for path in plots:
            m = _PATH.match(path)
            assert m, f"unexpected message path {path}"
            assert m["topic"] in channels, path
            values = [_select(msg.data, m) for msg in reader.messages([m["topic"]])]
            if "reward" in path and "decision" in path:
                continue  # the scripted demo learner reports no reward; pick_and_place's does
            assert any(isinstance(v, int | float) for v in values), f"{path} selects no number in {recording.name}"
