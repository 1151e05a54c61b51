"""Study sessions live: a protocol's participant runs in a session host with a real participant whose
inputs come through the API and the viewer; episodes reach the database, the session reaches an MCAP
file; pause, resume, stop, participant-paced rounds; a crash fails only its session; experimenters
watching through the relay cannot drive.

The protocol is a small one written for these tests (short timeouts, a scripted arm), offered through
`Settings.protocol_dir`; every session here is real (a World in a session host of its own, a viser
server on 127.0.0.1), but the crash's, whose learner is broken in this process (a session thread).
"""

from __future__ import annotations

import time

import msgspec
import numpy as np
import pytest
from fastapi.testclient import TestClient
from waiting import wait_for

from server.app import create_app
from server.settings import Settings
from studies.recording.reader import SessionReader, proto_fields
from studies.storage.database import open_database

TOKEN = "experimenter-token-for-the-study-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}

PROTOCOL = """
format_version = 1
name = "live_test"
version = "1"
description = "Two short Katana episodes with a scripted arm: for the live-session tests."
robot = "katana"
scenario = "katana_pick_place"
seed = 3

[learner]
kind = "scripted"
carry_across_participants = true

[learner.config]
max_speed = 1.5
linger = {linger}
[[learner.config.waypoints]]
arm = [0.3, 1.75, -1.75, -1.55, 0.0]
gripper = [0.3]

[participants]
kind = "real"
training = {participants}
test = 0

[consent]
version = "1"
text = "Test consent."

[instructions]
text = "Hand the robot the red can."

[[phases]]
name = "hand_over"
role = "training"
episodes = {episodes}
exploration = true
person_present = true
timeout_s = {timeout}
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("studio")
    protocols = folder / "protocols"
    protocols.mkdir()
    (protocols / "live_test.toml").write_text(PROTOCOL.format(linger=30.0, episodes=3, timeout=1.5, participants=1))
    (protocols / "live_quick.toml").write_text(
        PROTOCOL.format(linger=0.2, episodes=1, timeout=5.0, participants=2).replace('"live_test"', '"live_quick"')
    )
    return folder


def settings_of(data, **more) -> Settings:
    return Settings(experimenter_token=TOKEN, data_dir=data, protocol_dir=data / "protocols", viser_port_start=0,
                    **more)  # fmt: skip


@pytest.fixture(scope="module")
def app(data):
    return create_app(settings_of(data))


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app) as c:
        yield c


def status(client, sid: str) -> dict:
    return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]


def create(client, **body) -> dict:
    r = client.post("/api/sessions", json=body, headers=EXP)
    assert r.status_code == 201, r.text
    return r.json()


def test_protocols_are_listed_with_the_labs_own(client):
    r = client.get("/api/protocols", headers=EXP)
    assert r.status_code == 200
    names = {p["name"]: p for p in r.json()}
    assert "demo" in names and names["live_test"]["learner"] == "scripted" and names["live_test"]["participants"] == 1


def test_bad_study_requests_get_422_naming_what_is_valid(client):
    cases = [
        ({"protocol": "moon"}, "protocols: ["),
        ({"protocol": "live_test", "participant": 5}, "participant must be 0..0"),
        ({"protocol": "live_test", "scenario": "dexter_table"}, "leave scenario out"),
        ({"protocol": "live_test", "person_present": False}, "leave person_present out"),
        ({"scenario": "katana_pick_place", "paced": True}, "give a protocol"),
        ({"protocol": "live_test", "participant": -1}, "greater_than_equal"),
    ]
    for body, message in cases:
        r = client.post("/api/sessions", json=body, headers=EXP)
        assert r.status_code == 422 and message in r.text, (body, r.text)


def test_a_study_session_runs_live_is_recorded_and_can_be_paused_and_stopped(client, app, data):
    created = create(client, protocol="live_test", start=True)
    sid, token = created["id"], created["participant_token"]
    assert created["protocol"] == "live_test" and created["participant"] == "P01"
    live = app.state.registry.get(sid).live
    study = wait_for(lambda: (s := status(client, sid)["study"])["db_status"] == "running" and s, what="running")
    assert study["episodes"] == 3 and study["episode"] == 1 and study["learner_state"] == "new"
    assert "Hand the robot the red can." in live.viewer.instructions

    # The participant takes the red can and pulls it towards the robot, through the API.
    can = np.array(wait_for(lambda: live.body_positions().get("red_can"), what="the can"))
    part = {"Authorization": f"Bearer {token}"}
    grab = {"kind": "grab", "body": "red_can", "point": can.tolist(), "target": can.tolist()}
    assert client.post(f"/api/sessions/{sid}/inputs", json=grab, headers=part).status_code == 202
    for i in range(1, 11):
        target = (can + [-0.012 * i, -0.01 * i, 0.0]).tolist()
        client.post(f"/api/sessions/{sid}/inputs", json={"kind": "drag", "target": target}, headers=part)
        time.sleep(0.02)
    wait_for(lambda: np.linalg.norm(np.array(live.body_positions()["red_can"]) - can) > 0.05, what="the can to move")
    client.post(f"/api/sessions/{sid}/inputs", json={"kind": "release"}, headers=part)

    # An episode ends (the 1.5 s timeout) and is written to the database as it ends.
    wait_for(lambda: status(client, sid)["study"]["results"], what="the first episode to end")
    st = status(client, sid)
    assert st["study"]["results"][0]["outcome"] == "timeout" and st["study"]["episode"] == 2
    assert st["inputs"]["applied"] >= 3 and st["inputs"]["rejected"] == 0
    db = open_database(app.state.settings.database_url)
    try:
        (episode,) = db.episodes_of(st["study"]["db_session"])
        assert episode.outcome == "timeout" and episode.phase == "hand_over"
        assert db.get_session(st["study"]["db_session"]).status == "running"
    finally:
        db.close()

    # Pause holds the world; resume goes on from there at real time, without racing to catch up.
    r = client.post(f"/api/sessions/{sid}/pause", headers=EXP)
    assert r.status_code == 200
    wait_for(lambda: status(client, sid)["study"]["db_status"] == "paused", what="the pause")
    frozen = status(client, sid)["sim_time"]
    time.sleep(0.4)
    assert status(client, sid)["sim_time"] == frozen
    client.post(f"/api/sessions/{sid}/resume", headers=EXP)
    t0 = time.perf_counter()
    wait_for(lambda: status(client, sid)["study"]["db_status"] == "running", what="the resume")
    time.sleep(0.3)
    advanced, wall = status(client, sid)["sim_time"] - frozen, time.perf_counter() - t0
    assert 0.0 < advanced < wall + 0.1, (advanced, wall)  # not the 0.4 s of the pause on top

    # Stop: the episode under way ends as stopped; the session is aborted (not every episode ran).
    r = client.post(f"/api/sessions/{sid}/stop", headers=EXP)
    assert r.json()["status"]["state"] == "stopped"
    study = r.json()["status"]["study"]
    assert study["db_status"] == "aborted" and study["outcome"] == "aborted"
    assert [e["outcome"] for e in study["results"]] == ["timeout", "stopped"]

    with SessionReader(study["mcap"]) as rec:
        topics = rec.topics()
        meta = rec.metadata()
        inputs = [m.data["kind"] for m in rec.messages(["/human_inputs"])]
        events = [m.data["event"] for m in rec.messages(["/study/events"])]
        log = [bytes(dict(proto_fields(m.data)).get(3, b"")).decode() for m in rec.messages(["/log"])]
    # the state changes on /log (foxglove.Log's field 3 is the message), in the session thread's order
    assert log.index("session paused") < log.index("session resumed") < log.index("session ended: stopped")
    assert log[0].startswith("session started: participant P01") and log[-1] == "session ended: stopped"
    for topic in ("/tf", "/scene", "/joint_states", "/human_inputs", "/study/events", "/learner/decisions", "/log"):
        assert topics.get(topic, 0) > 0, (topic, topics)
    assert meta["protocol"] == "live_test" and meta["mode"] == "live" and meta["participant"] == "P01"
    assert inputs[0] == "grab" and inputs[-1] == "release"
    assert events.count("episode_end") == 2
    assert study["pilot"] and study["db_participant"] == "P01-pilot1"  # the experimenter's session: a pilot
    assert (data / "checkpoints" / f"{study['study']}_P01-pilot1_s{study['db_session']}.npz").exists()


def test_a_paced_session_waits_for_its_participant_then_completes(client, app):
    created = create(client, protocol="live_quick", start=True, paced=True)
    sid, token = created["id"], created["participant_token"]
    wait_for(lambda: status(client, sid)["study"]["waiting_for_participant"], what="the round to wait")
    wait_for(lambda: "ready" in status(client, sid)["panel"]["shown"], what="the start button on the panel")
    time.sleep(0.2)
    assert status(client, sid)["sim_time"] == 0.0  # nothing moves until the participant starts the round
    r = client.post(f"/api/sessions/{sid}/ready", params={"token": token})
    assert r.status_code == 200 and r.json() == {"started": True}
    st = wait_for(lambda: (s := status(client, sid))["state"] == "finished" and s, what="the session to finish")
    assert st["study"]["db_status"] == "completed" and st["study"]["results"][0]["outcome"] == "script_completed"
    assert "ready" not in st["panel"]["shown"]
    assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": False}
    assert client.get(f"/s/{sid}", params={"token": token}).status_code == 200  # the thank-you stays up
    assert client.post(f"/api/sessions/{sid}/pause", headers=EXP).status_code == 409
    assert client.post(f"/api/sessions/{sid}/stop", headers=EXP).json()["status"]["state"] == "stopped"
    db = open_database(app.state.settings.database_url)
    try:
        row = db.get_session(st["study"]["db_session"])
        assert row.status == "completed" and row.ended_at is not None
        assert db.get_participant(row.participant_id).status == "completed"
    finally:
        db.close()

    # The next slot's pilot carries on from this pilot's checkpoint (the protocol says so).
    second = create(client, protocol="live_quick", participant=1, start=True)
    learner = wait_for(lambda: status(client, second["id"])["study"]["learner_state"], what="the learner")
    assert learner == f"carried over from P01-pilot1 (session {st['study']['db_session']}, completed)"
    client.post(f"/api/sessions/{second['id']}/stop", headers=EXP)


@pytest.fixture
def thread_client(tmp_path):
    """A studio of its own (its own folder and database) whose sessions are threads of this process."""
    (tmp_path / "protocols").mkdir()
    (tmp_path / "protocols" / "live_test.toml").write_text(PROTOCOL.format(linger=30.0, episodes=3, timeout=1.5,
                                                                           participants=1))  # fmt: skip
    # session_hosts: the learner is broken in this process, which only a session thread of it runs
    with TestClient(create_app(settings_of(tmp_path, session_hosts="thread"))) as c:
        yield c


def test_a_crash_in_the_session_thread_fails_only_that_session(thread_client, monkeypatch):
    from learning.scripted import ScriptedLearner

    def broken(self, frame):
        raise ZeroDivisionError("the learner broke")

    client = thread_client
    monkeypatch.setattr(ScriptedLearner, "act", broken)
    created = create(client, protocol="live_test", start=True)
    sid = created["id"]
    st = wait_for(lambda: (s := status(client, sid))["state"] == "failed" and s, what="the failure")
    assert "the learner broke" in st["error"]
    assert st["study"]["db_status"] == "aborted" and st["study"]["outcome"] == "failed"
    with SessionReader(st["study"]["mcap"]) as rec:  # closed properly: the indexed reader opens it
        assert rec.topics().get("/scene", 0) == 1
    assert client.get("/api/health").json()["status"] == "ok"


# -- watching is not driving ----------------------------------------------------------------------------
def _gui_click(uuid: str) -> bytes:
    return msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})


def _drag(phase: str, node: str, index: int, start, end) -> bytes:
    message = {
        "type": "SceneNodeDragMessage",
        "phase": phase,
        "name": node,
        "instance_index": index,
        "start_position": [float(v) for v in start],
        "start_screen_pos": [0.5, 0.5],
        "end_position": [float(v) for v in end],
        "end_screen_pos": [0.5, 0.5],
        "button": "left",
        "modifier": None,
        "owner": "",
    }
    return msgspec.msgpack.encode(message)


def test_an_experimenter_watches_through_the_relay_but_cannot_drive(client, app):
    created = create(client, scenario="katana_pick_place", start=True)
    sid, token = created["id"], created["participant_token"]
    live = app.state.registry.get(sid).live
    show = live.viewer.control_ids["show_card"]
    node, index = live.viewer.drag_targets["red_can"]
    can = np.array(wait_for(lambda: live.body_positions().get("red_can"), what="the can"))
    # Viser admits a client (and runs its callbacks) once it has sent its camera, as a browser does first.
    camera = msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [1.0, -1.0, 1.5],
            "image_height": 480,
            "image_width": 640,
            "fov": 0.9,
            "near": 0.01,
            "far": 100.0,
            "look_at": [0.4, 0.0, 0.9],
            "up_direction": [0.0, 0.0, 1.0],
        }
    )
    ws_url = f"/s/{sid}/ws?token="
    with client.websocket_connect(ws_url + TOKEN, subprotocols=["viser-v1.1.1"]) as ws:
        assert isinstance(ws.receive_bytes(), bytes)  # the scene reaches the watcher
        ws.send_bytes(camera)  # the watcher's own camera is theirs to move
        ws.send_bytes(_gui_click(show))
        ws.send_bytes(_drag("start", node, index, can, can))
        ws.send_bytes(_drag("update", node, index, can, can + [-0.1, -0.1, 0.05]))
        ws.send_bytes(b"\xc1 not msgpack")
        # viser counts a client once its first camera has arrived: the watcher's camera reached the viewer
        wait_for(lambda: live.viewer.client_count == 1, what="the watcher's viewer client")
        time.sleep(0.3)
    st = status(client, sid)
    assert not st["card_shown"] and st["holding"] is None and len(live.inputs) == 0
    assert st["inputs"]["applied"] == 0 and st["inputs"]["rejected"] == 0

    # The same frames from the participant's own connection do drive the session.
    with client.websocket_connect(ws_url + token, subprotocols=["viser-v1.1.1"]) as ws:
        ws.receive_bytes()
        ws.send_bytes(camera)
        ws.send_bytes(_gui_click(show))
        ws.send_bytes(_drag("start", node, index, can, can))
        wait_for(lambda: (s := status(client, sid))["card_shown"] and s["holding"] == "red_can", what="the participant")
        ws.send_bytes(_drag("end", node, index, can, can))
    client.post(f"/api/sessions/{sid}/stop", headers=EXP)


def test_the_served_demo_is_a_paced_study_session_of_the_demo_protocol(tmp_path):
    settings = Settings(experimenter_token=TOKEN, data_dir=tmp_path, viser_port_start=0)
    with TestClient(create_app(settings, demo_protocol="demo")) as c:
        entry, token = c.app.state.demo
        assert entry.protocol == "demo" and entry.participant == "P01"
        live = entry.live
        wait_for(lambda: live.status()["study"]["waiting_for_participant"], what="the first round to wait")
        panel = wait_for(lambda: "Start the round" in (p := live.status()["panel"]["status"]) and p, what="the panel")
        assert "Round 1 of 2 · train" in panel and "Start the round" in panel
        assert "Watch the robot pick up the can" in live.viewer.instructions  # the protocol's instructions
        assert c.get(f"/s/{entry.id}", params={"token": token}).status_code == 200
        assert c.post(f"/api/sessions/{entry.id}/ready", params={"token": token}).json() == {"started": True}
        wait_for(lambda: live.status()["sim_time"] > 0.1, what="the round to run")
        following = lambda: "The robot: following its script" in live.status()["panel"]["status"]  # noqa: E731
        wait_for(following, what="the learner's status on the panel")
    assert live.state == "stopped" and live.record.status == "aborted"
