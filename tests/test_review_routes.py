"""The studio's review routes through the real app: experimenter only, clear 4xx errors, annotations by
several reviewers stored in the study database and round-tripped through CSV, HTML export."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import Settings
from studies.protocols.protocol import list_protocols
from studies.review.annotations import from_csv, import_csv, to_csv
from studies.run.runner import run_protocol
from studies.storage.database import open_database

TOKEN = "experimenter-token-for-the-review-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}
CODES = ("hesitation", "pointing", "help")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    run_protocol("demo", 0, data, participants=1, progress=False)  # session 1 of data/dyad.db
    protocols = data / "protocols"  # the lab's own copy of demo, with review codes (over the run's kept copy)
    protocols.mkdir(exist_ok=True)
    text = list_protocols()["demo"].read_text()
    (protocols / "demo.toml").write_text(text + f"\n[review]\ncodes = {list(CODES)!r}\n".replace("'", '"'))
    # Session 2: a recording torn mid-file, its session left `running`, as a crash of the studio leaves them.
    whole = next(data.glob("*.mcap")).read_bytes()
    (data / "recordings").mkdir()
    torn = data / "recordings" / "torn.mcap"  # where the studio writes its live sessions' recordings
    torn.write_bytes(whole[: len(whole) // 2])
    db = open_database(f"sqlite:///{data / 'dyad.db'}")
    study = db.create_study("crashed", "demo", "0" * 64, "1")
    crashed = db.create_session(db.add_participant(study.id, "P01", "training").id, 0, "0" * 64)
    db.update_session_status(crashed.id, "running", mcap_path=str(torn))
    db.close()
    app = create_app(Settings(experimenter_token=TOKEN, data_dir=data, protocol_dir=protocols, viser_port_start=0))
    with TestClient(app) as client:
        yield client, app, data


def test_the_review_page_is_for_the_experimenter_only(studio):
    client, app, _ = studio
    assert client.get("/review/1").status_code == 401
    assert client.get("/review/1", params={"token": "x" * 20}).status_code == 401
    r = client.get("/review/1", params={"token": TOKEN})
    assert r.status_code == 200 and "/review/1/ws" in r.text
    assert r.headers["cache-control"] == "no-store"
    viewer = app.state.reviews.get(1)
    assert viewer is not None and viewer.index.metadata["protocol"] == "demo"
    assert viewer.codes == CODES
    entry, participant_token = app.state.registry.create("katana_pick_place")  # a live participant
    try:
        assert client.get("/review/1", params={"token": participant_token}).status_code == 403
        r = client.get("/api/recordings/1/annotations.csv", params={"token": participant_token})
        assert r.status_code == 403
    finally:
        app.state.registry.close_all()


def test_a_session_a_crash_left_running_is_salvaged_and_reviewed_up_to_its_last_flush(studio):
    client, app, _ = studio
    r = client.get("/review/2", headers=EXP)  # the studio salvaged it when it opened the database
    assert r.status_code == 200
    assert app.state.registry.records.db.get_session(2).status == "recovered"
    viewer = app.state.reviews.get(2)
    full = app.state.reviews.get(1) or app.state.reviews.open(1)
    assert viewer.index.recovered and 0 < viewer.index.end < full.index.end
    assert viewer.seek(full.index.end) == viewer.index.end
    assert "recovered" in viewer.panels.clock.content


def test_unknown_or_malformed_sessions_get_clear_4xx_errors(studio):
    client, app, _ = studio
    assert client.get("/review/999", headers=EXP).status_code == 404
    assert client.get("/review/abc", headers=EXP).status_code == 422
    assert client.get("/review/0", headers=EXP).status_code == 422
    db = app.state.registry.records.db
    study = db.create_study("live", "demo", "0" * 64, "1")
    p = db.add_participant(study.id, "P01", "training")
    running = db.create_session(p.id, 0, "0" * 64, mcap_path=str(next(studio[2].glob("*.mcap"))))
    db.update_session_status(running.id, "running")
    r = client.get(f"/review/{running.id}", headers=EXP)
    assert r.status_code == 409 and "still running" in r.json()["detail"]


def test_the_review_websocket_relays_the_scene_and_refuses_strangers(studio):
    client, _, _ = studio
    page = client.get("/review/1", headers=EXP)
    (path,) = re.findall(r'"(/review/1/ws/[\w-]+)"', page.text)
    with client.websocket_connect(f"{path}?token={TOKEN}", subprotocols=["viser-v1.1.1"]) as ws:
        assert len(ws.receive_bytes()) > 0  # viser's first frames: the scene and the panels
    from starlette.websockets import WebSocketDisconnect

    for url in (f"{path}?token=wrong-token-wrong", f"/review/1/ws/not-a-view?token={TOKEN}"):
        with pytest.raises(WebSocketDisconnect), client.websocket_connect(url, subprotocols=["viser-v1.1.1"]):
            pass


def test_each_page_gets_a_timeline_of_its_own(studio):
    client, app, _ = studio
    client.get("/review/1", params={"reviewer": "ana"}, headers=EXP)
    ana = app.state.reviews.get(1)
    client.get("/review/1", params={"reviewer": "ben"}, headers=EXP)
    ben = app.state.reviews.get(1)
    assert ana is not ben and ana.port != ben.port
    ana.seek(2.0)
    ben.seek(0.5)
    assert (ana.t, ben.t) == (2.0, 0.5)
    assert (ana.annotations.default_reviewer, ben.annotations.default_reviewer) == ("ana", "ben")
    assert ana.panels.reviewer.value == "ana"
    assert client.get("/review/1", params={"reviewer": "x" * 65}, headers=EXP).status_code == 422


def test_annotations_of_several_reviewers_round_trip_through_csv(studio, tmp_path):
    client, _, _ = studio
    posts = [
        {"reviewer": "ana", "kind": "bookmark", "start_s": 1.7600000000000011, "note": "looks at the can"},
        {"reviewer": "ben", "kind": "interval", "start_s": 0.25, "end_s": 2.125, "code": "hesitation", "note": ""},
        {
            "reviewer": "ana",
            "kind": "interval",
            "start_s": 2.29,
            "end_s": 3.0,
            "code": "help",
            "note": 'says "ok", then',
        },
    ]
    for body in posts:
        r = client.post("/api/recordings/1/annotations", json=body, headers=EXP)
        assert r.status_code == 201, r.text
    bad = [
        {"reviewer": "ana", "kind": "interval", "start_s": 1.0, "end_s": 2.0, "code": "not-a-code"},
        {"reviewer": "ana", "kind": "interval", "start_s": 2.0, "end_s": 1.0, "code": "help"},
        {"reviewer": "ana", "kind": "bookmark", "start_s": 1.0, "end_s": 2.0},
        {"reviewer": "", "kind": "bookmark", "start_s": 1.0},
        {"reviewer": "ana", "kind": "note", "start_s": 1.0},
    ]
    for body in bad:
        assert client.post("/api/recordings/1/annotations", json=body, headers=EXP).status_code == 422, body
    r = client.post(
        "/api/recordings/1/annotations",
        content=b'{"reviewer": "ana", "kind": "bookmark", "start_s": NaN}',
        headers={**EXP, "content-type": "application/json"},
    )
    assert r.status_code == 422
    assert client.get("/api/recordings/1/annotations.csv").status_code == 401

    text = client.get("/api/recordings/1/annotations.csv", headers=EXP).text
    rows = from_csv(text)
    assert [(r.reviewer, r.kind, r.code, r.start_s, r.end_s, r.note) for r in rows] == sorted(
        [(p["reviewer"], p["kind"], p.get("code"), p["start_s"], p.get("end_s"), p["note"]) for p in posts],
        key=lambda x: x[3],
    )
    assert to_csv(rows) == text  # exact, times included
    ana = from_csv(client.get("/api/recordings/1/annotations.csv", params={"reviewer": "ana"}, headers=EXP).text)
    assert {r.reviewer for r in ana} == {"ana"} and len(ana) == 2

    other = open_database(f"sqlite:///{tmp_path / 'other.db'}")  # into another study database
    try:
        study = other.create_study("copy", "demo", "0" * 64, "1")
        session = other.create_session(other.add_participant(study.id, "P01", "training").id, 0, "0" * 64)
        assert import_csv(other, text, session_id=session.id) == 3
        again = from_csv(to_csv(other.annotations_of(session.id)))
        assert [(r.reviewer, r.kind, r.code, r.start_s, r.end_s, r.note) for r in again] == [
            (r.reviewer, r.kind, r.code, r.start_s, r.end_s, r.note) for r in rows
        ]
    finally:
        other.close()


def test_the_viewer_panel_stores_annotations_per_reviewer(studio):
    client, app, _ = studio
    client.get("/review/1", headers=EXP)
    viewer = app.state.reviews.get(1)
    viewer.seek(1.0)
    viewer.annotations.add("cleo", "bookmark", viewer.t, None, None, "from the panel")
    rows = [r for r in viewer.annotations.list() if r.reviewer == "cleo"]
    assert [(r.kind, r.start_s, r.note) for r in rows] == [("bookmark", 1.0, "from the panel")]


def test_export_is_a_self_contained_page_of_the_interval(studio):
    client, _, _ = studio
    r = client.get("/api/recordings/1/export.html", params={"start": 0.5, "end": 1.5, "fps": 5}, headers=EXP)
    assert r.status_code == 200
    assert "__VISER_EMBED_DATA__" in r.text and "<script" in r.text
    for params in ({"start": 2, "end": 1}, {"fps": 0}, {"start": "nan"}):
        assert client.get("/api/recordings/1/export.html", params=params, headers=EXP).status_code == 422, params


def test_recording_paths_come_from_the_database(studio):
    _, app, data = studio
    row = app.state.registry.records.db.get_session(1)
    assert Path(row.mcap_path).parent == data.resolve()
