"""Telemetry of the participant's live page through the app (server/routes/telemetry.py): only the
session's participant reports; bad input, oversized bodies and floods get 4xx and store nothing; a
report is stored once, in the database and on the session's MCAP; the dashboard's summary and flags;
the countdown of a timed round in the status. Real sessions (a World in a thread, a viser server), real
SQLite, real MCAP. The page's side (web/static/study.js) in real Chromium: tests/test_browser_telemetry.py."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from fastapi.testclient import TestClient
from waiting import wait_for

from server.app import create_app
from server.settings import Settings
from studies.recording.reader import SessionReader
from studies.report.telemetry import TelemetryThresholds, flags, summarise
from studies.storage.database import open_database

TOKEN = "experimenter-token-for-the-telemetry-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}
REPORTS_PER_MINUTE = 12  # the bad reports count too: a flood of garbage is a flood
PROTOCOL = """
format_version = 1
name = "telemetry_test"
version = "1"
description = "One long Katana round with a still arm: for the telemetry tests."
robot = "katana"
scenario = "katana_pick_place"
seed = 1

[learner]
kind = "scripted"
carry_across_participants = false

[learner.config]
linger = 60.0
[[learner.config.waypoints]]
arm = [0.0, 1.75, -1.75, -1.55, 0.0]
gripper = [0.3]

[participants]
kind = "real"
training = 2
test = 0

[consent]
version = "1"
text = "Test consent."

[instructions]
text = "Watch."

[[phases]]
name = "watch"
role = "training"
episodes = 1
exploration = false
person_present = true
timeout_s = 30.0
"""


def report(seq: int, **changes) -> dict:
    body = {"load": "ab" * 8, "seq": seq, "interval_ms": 5000, "inputs": 3, "idle_ms": 1000, "hidden_ms": 0,
            "rtt_ms": [4.0, 6.0], "hidden": False}  # fmt: skip
    return {**body, **changes}


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    folder = tmp_path_factory.mktemp("studio")
    (folder / "protocols").mkdir()
    (folder / "protocols" / "telemetry_test.toml").write_text(PROTOCOL)
    # the frame-rate flag off (no viewer connects here): the report must follow the studio's settings
    settings = Settings(experimenter_token=TOKEN, data_dir=folder, protocol_dir=folder / "protocols",
                        viser_port_start=0, telemetry_reports_per_minute=REPORTS_PER_MINUTE,
                        telemetry_min_fps=None)  # fmt: skip
    app = create_app(settings)
    with TestClient(app) as client:
        r = client.post("/api/sessions", json={"protocol": "telemetry_test", "start": True}, headers=EXP)
        assert r.status_code == 201, r.text
        created = r.json()
        yield SimpleNamespace(app=app, client=client, sid=created["id"], folder=folder,
                              part={"Authorization": f"Bearer {created['participant_token']}"})  # fmt: skip


def status(s) -> dict:
    return s.client.get(f"/api/sessions/{s.sid}", headers=EXP).json()["status"]


def test_only_the_sessions_participant_pings_and_reports(studio):
    url = f"/s/{studio.sid}/telemetry"
    assert studio.client.get(url + "/ping", headers=studio.part).status_code == 204
    assert studio.client.get(url + "/ping").status_code == 401
    assert studio.client.get(url + "/ping", headers=EXP).status_code == 403  # a watcher's page reports nothing
    assert studio.client.post(url, json=report(900), headers=EXP).status_code == 403
    assert studio.client.get("/s/nosuch/telemetry/ping", headers=EXP).status_code == 404
    page = studio.client.get(f"/s/{studio.sid}", headers=studio.part).text
    watching = studio.client.get(f"/s/{studio.sid}", headers=EXP).text
    assert "studyTelemetry(" in page and "studyTelemetry(" not in watching
    free = studio.client.post("/api/sessions", json={"scenario": "katana_pick_place"}, headers=EXP).json()
    free_page = studio.client.get(f"/s/{free['id']}", headers={"Authorization": f"Bearer {free['participant_token']}"})
    assert free_page.status_code == 200 and "studyTelemetry(" not in free_page.text  # free play records nothing
    studio.client.post(f"/api/sessions/{free['id']}/stop", headers=EXP)


def test_bad_reports_get_4xx_and_store_nothing(studio):
    url = f"/s/{studio.sid}/telemetry"
    rest = '"inputs": 0, "idle_ms": 0, "hidden_ms": 0'
    bad = [
        ("{not json", 422),
        ('{"load": "ab", "seq": 0}', 422),  # a short load id, fields missing
        ('{"load": "abababababababab", "seq": 0, "interval_ms": NaN, ' + rest + "}", 422),
        ('{"load": "abababababababab", "seq": -1, "interval_ms": 1, ' + rest + "}", 422),
        ('{"load": "abababababababab", "seq": 0, "interval_ms": 1, ' + rest + ', "x": 1}', 422),  # an unknown key
        ('{"load": "' + "a" * 5000 + '"}', 413),
    ]
    for body, code in bad:
        r = studio.client.post(url, content=body, headers={**studio.part, "Content-Type": "application/json"})
        assert r.status_code == code, (body[:60], r.text)
        assert "detail" in r.json()
    db = open_database(f"sqlite:///{studio.folder / 'dyad.db'}")
    try:
        session = status(studio)["study"]["db_session"]
        assert db.telemetry_of_session(session) == []
    finally:
        db.close()


def test_a_report_is_stored_once_recorded_and_a_flood_gets_429(studio):
    url = f"/s/{studio.sid}/telemetry"
    for seq in range(3):
        assert studio.client.post(url, json=report(seq), headers=studio.part).status_code == 204
    assert studio.client.post(url, json=report(2), headers=studio.part).status_code == 204  # sent twice
    codes = [studio.client.post(url, json=report(10 + i), headers=studio.part).status_code for i in range(10)]
    assert 429 in codes and codes.count(204) <= REPORTS_PER_MINUTE
    r = studio.client.post(url, json=report(99), headers=studio.part)
    assert r.status_code == 429 and r.headers["Retry-After"] == "60"
    db = open_database(f"sqlite:///{studio.folder / 'dyad.db'}")
    try:
        session = status(studio)["study"]["db_session"]
        rows = db.telemetry_of_session(session)
    finally:
        db.close()
    seqs = [r.seq for r in rows]
    assert sorted(set(seqs)) == sorted(seqs) and {0, 1, 2} <= set(seqs)  # the resent one stored once
    assert all(r.inputs == 3 and r.rtt_ms == [4.0, 6.0] and r.frames >= 0 for r in rows)

    # The dashboard's summary and flags (defaults: p95 > 300 ms, hidden > 20 %, ...).
    study = studio.client.get("/api/studies", headers=EXP).json()[-1]["id"]
    data = studio.client.get(f"/api/studies/{study}/telemetry", headers=EXP).json()
    (p01,) = data["participants"]
    assert p01["code"].startswith("P01") and p01["reports"] == len(rows) and p01["reloads"] == 0
    assert p01["rtt_p50_ms"] == 5.0 and p01["hidden_fraction"] == 0.0 and p01["inputs_per_min"] == 36.0
    assert data["thresholds"]["rtt_p95_ms"] == 300.0 and not any("round trip" in f for f in p01["flags"])
    assert not any("frames" in f for f in p01["flags"])  # the studio's frame-rate flag is off
    assert studio.client.get(f"/api/studies/{study}/telemetry").status_code == 401

    # The session's recording has the reports as telemetry study events once it is stopped.
    mcap = status(studio)["study"]["mcap"]
    assert studio.client.post(f"/api/sessions/{studio.sid}/stop", headers=EXP).status_code == 200
    wait_for(lambda: status(studio)["state"] == "stopped", what="the stop")
    with SessionReader(mcap) as reader:
        events = [m.data for m in reader.messages(["/study/events"]) if m.data["event"] == "telemetry"]
    assert sorted(e["details"]["seq"] for e in events) == sorted(seqs)

    # ... and the study's report has its data-quality table (the experimenter's pilot session, asked for).
    r = studio.client.get(f"/api/studies/{study}/report?include_pilots=true", headers=EXP)
    assert r.status_code == 200, r.text
    table = r.text.split('<table id="telemetry">', 1)[1].split("</table>", 1)[0]
    # no viewer was connected here, but the studio's settings turned that flag off: the report follows them
    assert "<td>P01-pilot1</td>" in table and "few frames" not in table
    assert '<table id="telemetry">' not in studio.client.get(f"/api/studies/{study}/report", headers=EXP).text


def test_the_status_counts_a_timed_round_down(tmp_path):
    (tmp_path / "protocols").mkdir()
    (tmp_path / "protocols" / "telemetry_test.toml").write_text(PROTOCOL)
    settings = Settings(experimenter_token=TOKEN, data_dir=tmp_path, protocol_dir=tmp_path / "protocols",
                        viser_port_start=0)  # fmt: skip
    app = create_app(settings)
    with TestClient(app) as client:
        sid = client.post("/api/sessions", json={"protocol": "telemetry_test", "start": True}, headers=EXP).json()["id"]

        def status():
            return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]

        def left():
            return status()["study"]["round_seconds_left"]

        first = wait_for(lambda: (v := left()) is not None and v < 29.5 and v, what="the countdown")
        later = wait_for(lambda: (v := left()) is not None and v <= first - 1.0 and v, what="a second less")
        assert 0 < later < first <= 30.0
        # the participant's panel as its session host shows it
        wait_for(lambda: "Time left in this round:" in status()["panel"]["status"], what="the countdown on the panel")
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)


def test_summary_and_flags_from_reports():
    rows = [
        SimpleNamespace(session_id=1, load_id="a", interval_ms=10_000, frames=300, inputs=0, idle_ms=6000,
                        hidden_ms=4000, rtt_ms=[100.0, 500.0]),
        SimpleNamespace(session_id=1, load_id="b", interval_ms=10_000, frames=300, inputs=0, idle_ms=0,
                        hidden_ms=0, rtt_ms=[]),
    ]  # fmt: skip
    s = summarise(rows)
    assert (s.reports, s.page_loads, s.reloads) == (2, 2, 1)
    assert s.hidden_s == 4.0 and s.hidden_fraction == 0.2 and s.idle_fraction == 0.375
    assert s.frames_per_s == 37.5 and s.inputs_per_min == 0.0 and s.rtt_p50_ms == 300.0 and s.rtt_p95_ms == 480.0
    raised = flags(s, TelemetryThresholds(hidden_fraction=0.1))
    assert any("round trip p95 480 ms > 300 ms" in f for f in raised)
    assert any(f.startswith("tab hidden 20%") for f in raised) and "no input at all" in raised
    assert flags(s, TelemetryThresholds(None, None, None, None, None)) == []
