"""Flow control: one client's flood of inputs leaves every other session on time and the API quick, and
sessions created but never started time out and free their slot.

`dyad serve` (uvicorn, as a lab runs it) with two started free-play sessions: 2,000 drags as fast as a
script sends them on one session's inputs websocket, then on its relayed viewer websocket, while the
other session's late-step count and `/api/health` are watched; and a third session nobody starts.
"""

from __future__ import annotations

import contextlib
import json
import statistics
import subprocess
import threading
import time

import httpx
import msgspec
import pytest
from test_cli import DYAD, bare_env, free_port
from waiting import wait_for
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from server.viewer.message_rate import CLOSE_FACTOR, POLICY_VIOLATION, MessageRate

TOKEN = "experimenter-token-for-the-flow-control-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}
UNSTARTED_S = 3.0  # the studio's unstarted_timeout_s here
FLOOD = 2000  # drags
WINDOW_STEPS = 150  # the other session's control steps watched in each window (1.5 s)


# -- the limit on its own ----------------------------------------------------------------------------------
class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_rate_drops_supersedable_messages_over_the_limit_never_others_and_flags_a_flood():
    clock = Clock()
    rate = MessageRate(40, clock=clock)
    assert all(rate.admit(True) for _ in range(10))  # a burst of a quarter second's worth
    assert not rate.admit(True) and rate.admit(False)  # over: a drag update dropped, a release passes
    assert rate.counts() == {"passed": 11, "dropped": 1, "over": 1}
    clock.t += 0.125  # an eighth of a second refills 5
    assert sum(rate.admit(True) for _ in range(10)) == 5
    assert not rate.flooding
    for _ in range(int(CLOSE_FACTOR * 40)):
        rate.admit(True)
    assert rate.flooding  # far over its limit within one second
    clock.t += 1.0  # a second later the bucket is full again, and the window new
    assert rate.admit(True) and not rate.flooding
    with pytest.raises(ValueError, match="positive"):
        MessageRate(0)


# -- the studio ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("studio")
    (tmp / "work").mkdir()
    (tmp / "home").mkdir()
    port = free_port()
    env = bare_env(
        tmp / "home", DYAD_EXPERIMENTER_TOKEN=TOKEN, DYAD_VISER_PORT_START=str(free_port()),
        DYAD_UNSTARTED_TIMEOUT_S=str(UNSTARTED_S),
    )  # fmt: skip
    args = [str(DYAD), "serve", "--port", str(port), "--data", "data"]
    with open(tmp / "stdout.txt", "w") as out, open(tmp / "stderr.txt", "w") as err:
        proc = subprocess.Popen(args, cwd=tmp / "work", env=env, stdout=out, stderr=err)
    base = f"http://127.0.0.1:{port}"

    def up() -> bool:
        assert proc.poll() is None, (tmp / "stderr.txt").read_text()
        try:
            return httpx.get(f"{base}/api/health", timeout=2).status_code == 200
        except httpx.TransportError:
            return False

    try:
        wait_for(up, 120, "dyad serve", every=0.2)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def create(base: str, start: bool = True) -> dict:
    r = httpx.post(
        f"{base}/api/sessions", headers=EXP, json={"scenario": "katana_pick_place", "start": start}, timeout=60
    )
    assert r.status_code == 201, r.text
    return r.json()


def status(base: str, sid: str) -> dict:
    return httpx.get(f"{base}/api/sessions/{sid}", headers=EXP, timeout=10).json()["status"]


@pytest.fixture(scope="module")
def two(studio):
    return create(studio), create(studio)


def watch_other(base: str, other: str, flood: threading.Thread | None) -> tuple[int, int, list[float]]:
    """(steps, late steps) of `other` over WINDOW_STEPS of its steps, and the health answers' times [s]
    meanwhile, until the flood (a thread) is over too."""
    first = status(base, other)
    health: list[float] = []

    def window_done() -> bool:
        t0 = time.perf_counter()
        r = httpx.get(f"{base}/api/health", timeout=2)
        health.append(time.perf_counter() - t0)
        assert r.status_code == 200
        flooding = flood is not None and flood.is_alive()
        return not flooding and status(base, other)["steps"] - first["steps"] >= WINDOW_STEPS

    wait_for(window_done, 60, f"{WINDOW_STEPS} steps of the other session", every=0.01)
    last = status(base, other)
    return last["steps"] - first["steps"], last["late_steps"] - first["late_steps"], health


def assert_on_time(base, other, flood, replies_or_close) -> None:
    steps0, late0, _ = watch_other(base, other, None)  # the same window without a flood
    flood.start()
    steps, late, health = watch_other(base, other, flood)
    flood.join()
    assert replies_or_close, "the flood got no answer"
    # No more late than the same window before, give or take a count's noise on a loaded machine (three
    # standard deviations of a Poisson count, 29 before gave 40 during beside other work) and 3 % of steps
    slack = 3 * (late0 * steps / max(steps0, 1)) ** 0.5 + max(5, 0.03 * steps)
    assert late <= late0 * steps / max(steps0, 1) + slack, (
        f"{late} late of {steps} steps in the flood, {late0} of {steps0} before"
    )
    assert statistics.median(health) < 0.1 and max(health) < 2.0, f"health answered in {sorted(health)[-5:]} s"


def test_a_flood_of_drags_on_the_inputs_websocket_is_limited_and_leaves_others_on_time(studio, two):
    flooded, other = two
    url = studio.replace("http", "ws") + f"/api/sessions/{flooded['id']}/inputs/ws?token={flooded['participant_token']}"
    replies: list[dict] = []
    closed: list[int] = []

    def flood() -> None:
        with connect(url, max_queue=None) as ws:
            drag = json.dumps({"kind": "drag", "target": [0.4, 0.1, 0.9]})
            with contextlib.suppress(ConnectionClosed):  # closed by the studio midway
                for _ in range(FLOOD):
                    ws.send(drag)
            try:
                while True:  # the answers it sent, then its close
                    replies.append(json.loads(ws.recv(timeout=10)))
            except ConnectionClosed as exc:
                closed.append(exc.rcvd.code if exc.rcvd is not None else None)

    assert_on_time(studio, other["id"], threading.Thread(target=flood), replies)
    accepted = sum(r["status"] == 202 for r in replies)
    dropped = sum(r["status"] == 429 for r in replies)
    assert closed == [POLICY_VIOLATION], closed  # far over its limit: closed, 1008
    assert 0 < accepted <= 240 and dropped > 0, (accepted, dropped)  # the limit's burst (60) passed, then drops
    assert len(replies) < FLOOD
    # The session itself was not harmed: it steps, and a new connection sends again.
    assert status(studio, flooded["id"])["state"] == "running"
    with connect(url) as ws:
        ws.send(json.dumps({"kind": "drag", "target": [0.4, 0.1, 0.9]}))
        assert json.loads(ws.recv(timeout=10))["status"] == 202


def drag_update(target) -> bytes:
    return msgspec.msgpack.encode(
        {
            "type": "SceneNodeDragMessage", "phase": "update", "name": "/grabbable/sphere", "instance_index": 0,
            "start_position": [0.4, 0.1, 0.9], "start_screen_pos": [0.5, 0.5], "end_position": list(target),
            "end_screen_pos": [0.5, 0.5], "button": "left", "modifier": None, "owner": "",
        }
    )  # fmt: skip


def test_a_flood_on_the_relayed_viewer_websocket_is_closed_and_leaves_others_on_time(studio, two):
    flooded, other = two
    url = studio.replace("http", "ws") + f"/s/{flooded['id']}/ws?token={flooded['participant_token']}"
    closed: list[int] = []

    def flood() -> None:
        with connect(url, subprotocols=["viser-v1.1.1"], max_queue=None, max_size=None) as ws:
            frame = drag_update((0.4, 0.2, 0.9))
            with contextlib.suppress(ConnectionClosed):
                for _ in range(FLOOD):
                    ws.send(frame)
            try:
                while True:
                    ws.recv(timeout=10)
            except ConnectionClosed as exc:
                closed.append(exc.rcvd.code if exc.rcvd is not None else None)

    assert_on_time(studio, other["id"], threading.Thread(target=flood), closed)
    assert closed == [POLICY_VIOLATION], closed
    with connect(url, subprotocols=["viser-v1.1.1"], max_size=None) as ws:  # the participant's reload works
        assert len(ws.recv(timeout=10)) > 0


def test_a_session_nobody_starts_times_out_and_frees_its_slot(studio, two):
    idle = create(studio, start=False)
    before = httpx.get(f"{studio}/api/health").json()["live_sessions"]
    assert status(studio, idle["id"])["state"] == "ready"
    wait_for(
        lambda: status(studio, idle["id"])["state"] == "stopped", UNSTARTED_S + 15, "the unstarted session to stop"
    )
    assert httpx.get(f"{studio}/api/health").json()["live_sessions"] == before - 1
    assert all(status(studio, s["id"])["state"] == "running" for s in two)  # started ones are never touched
    page = httpx.get(f"{studio}/s/{idle['id']}", params={"token": idle["participant_token"]})
    assert page.status_code == 410


# -- the newest drag survives the limit ----------------------------------------------------------------------
RECORDED = """
format_version = 1
name = "flow_recorded"
version = "1"
description = "One long Katana round with a still arm: its recording has the inputs the session was given."
robot = "katana"
scenario = "katana_pick_place"
seed = 0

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
training = 1
test = 0

[consent]
version = "1"
text = "Test consent."

[instructions]
text = "Take the robot's wrist."

[[phases]]
name = "hands"
role = "training"
episodes = 1
exploration = true
person_present = true
timeout_s = 120.0
"""


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A studio whose sessions (each in its session host) are study sessions that record the inputs they
    are given, in the order they apply them (/human_inputs)."""
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import Settings

    data = tmp_path_factory.mktemp("data")
    (data / "protocols").mkdir()
    (data / "protocols" / "flow_recorded.toml").write_text(RECORDED)
    settings = Settings(
        experimenter_token=TOKEN, data_dir=data, protocol_dir=data / "protocols", viser_port_start=0,
        connection_messages_per_s=200,
    )  # fmt: skip
    with TestClient(create_app(settings)) as client:
        yield client


def targets(n: int) -> list[list[float]]:
    return [[0.3, 0.1 + 0.001 * i, 0.9] for i in range(n)]


def recorded_session(client):
    """(registry entry, participant token) of a running study session of the recorded protocol."""
    r = client.post("/api/sessions", json={"protocol": "flow_recorded", "start": True}, headers=EXP)
    assert r.status_code == 201, r.text
    created = r.json()
    return client.app.state.registry.get(created["id"]), created["participant_token"]


def let_go(client, entry) -> None:
    """Wait until the session has applied the grab, a drag and the release (nothing held, none rejected)."""

    def done() -> bool:
        st = client.get(f"/api/sessions/{entry.id}", headers=EXP).json()["status"]
        assert st["inputs"]["rejected"] == 0, st["inputs"]
        return st["inputs"]["applied"] >= 3 and not st["held"] and st["inputs"]["queued"] == 0

    wait_for(done, 30, "the release to be applied")


def last_drag_before_release(client, entry) -> tuple[float, ...]:
    """Stop the session; the target of the last drag its recording has before the release."""
    from studies.recording.reader import SessionReader

    stopped = client.post(f"/api/sessions/{entry.id}/stop", headers=EXP).json()["status"]
    with SessionReader(stopped["study"]["mcap"]) as rec:
        given = [m.data for m in rec.messages(["/human_inputs"])]
    kinds = [i["kind"] for i in given]
    release = max(k for k, kind in enumerate(kinds) if kind == "release")
    drags = [i for i in given[:release] if i["kind"] == "drag"]
    assert kinds[0] == "grab" and drags, kinds
    return tuple(drags[-1]["target"])


def test_a_drag_dropped_over_the_limit_still_ends_where_it_last_was_on_the_inputs_websocket(recorded):
    client = recorded
    entry, token = recorded_session(client)
    wrist = entry.live.body_positions()["katana_link5"]
    url = f"/api/sessions/{entry.id}/inputs/ws?token={token}"
    sent = targets(120)
    with client.websocket_connect(url) as ws:
        ws.send_text(json.dumps({"kind": "grab", "body": "katana_link5", "point": wrist, "target": wrist}))
        for target in sent:
            ws.send_text(json.dumps({"kind": "drag", "target": target}))
        ws.send_text(json.dumps({"kind": "release"}))
        replies = [ws.receive_json() for _ in range(len(sent) + 2)]
    assert [r["status"] for r in replies[:1] + replies[-1:]] == [202, 202]  # the grab and the release
    assert any(r["status"] == 429 for r in replies)  # the limit dropped drags
    let_go(client, entry)
    assert last_drag_before_release(client, entry) == tuple(sent[-1])  # the newest one, before the release


def test_a_drag_dropped_over_the_limit_still_ends_where_it_last_was_on_the_relay(recorded):
    client = recorded
    entry, token = recorded_session(client)
    node, index = entry.live.viewer.drag_targets["katana_link5"]
    wrist = entry.live.body_positions()["katana_link5"]
    sent = targets(120)

    def drag(phase: str, end) -> bytes:
        return msgspec.msgpack.encode(
            {
                "type": "SceneNodeDragMessage", "phase": phase, "name": node, "instance_index": index,
                "start_position": [float(v) for v in wrist], "start_screen_pos": [0.5, 0.5],
                "end_position": [float(v) for v in end], "end_screen_pos": [0.5, 0.5], "button": "left",
                "modifier": None, "owner": "",
            }
        )  # fmt: skip

    def camera() -> bytes:
        return msgspec.msgpack.encode(
            {
                "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.2, -1.43, 1.61],
                "image_height": 650, "image_width": 1000, "fov": 0.9, "near": 0.01, "far": 100.0,
                "look_at": [0.44, 0.2, 0.86], "up_direction": [0.0, 0.0, 1.0],
            }
        )  # fmt: skip

    with client.websocket_connect(f"/s/{entry.id}/ws?token={token}", subprotocols=["viser-v1.1.1"]) as ws:
        ws.receive_bytes()  # the scene: viser has the client
        ws.send_bytes(camera())  # as a browser does first: viser's client events need its camera
        ws.send_bytes(drag("start", wrist))
        for target in sent:
            ws.send_bytes(drag("update", target))
        ws.send_bytes(drag("end", sent[-1]))
        let_go(client, entry)
    relays = client.app.state.participant_relays[entry.id]
    assert relays[-1].rate.dropped > 0  # the limit dropped drag updates
    assert last_drag_before_release(client, entry) == pytest.approx(tuple(sent[-1]))
