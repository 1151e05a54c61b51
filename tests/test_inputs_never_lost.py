"""A hand let go stays let go: a Release (or a lowered card) is never dropped by a queue clear, a round's
end or a reload. A round ends with the person's hand let go, recorded as inputs the session gave, so
nothing held carries into the next round of a continuing world nor into the checkpoint a session resumes
from, however the person's own release fared.

The protocol is tests/protocols/study_path.toml with rounds of a few seconds: one continuing world, a
scripted arm that ends each round by itself, whether or not the person still holds the can.
"""

from __future__ import annotations

import msgspec
import pytest
from study_path_helpers import EXP, PROTOCOLS, join_and_consent, live_of, studio, study_status, wait_for

from server.live.input_queue import InputQueue
from sim.inputs import Drag, Grab, HideCard, Release, ShowCard
from studies.recording.reader import SessionReader

STUDY = "let_go"


@pytest.fixture
def protocols(tmp_path):
    """study_path with rounds long enough to take the can in (the arm lingers 2 s at its waypoint)."""
    folder = tmp_path / "protocols"
    folder.mkdir()
    text = (PROTOCOLS / "study_path.toml").read_text()
    text = text.replace('name = "study_path"', f'name = "{STUDY}"').replace("linger = 0.3", "linger = 2.0")
    (folder / f"{STUDY}.toml").write_text(text)
    return folder


def test_a_queue_clear_keeps_the_releases_and_the_lowered_cards():
    q = InputQueue(8)
    for event in (
        Grab("red_can", (0, 0, 0), (0, 0, 0)),
        Drag((0, 0, 1)),
        Release(),
        ShowCard(),
        HideCard(),
        Grab("red_can", (0, 0, 0), (0, 0, 0)),
    ):
        q.put(event)
    assert q.clear() == 4
    assert [q.take(), q.take(), q.take()] == [[Release()], [HideCard()], []]


def start_round_holding_the_can(client, sid: str, token: str) -> None:
    """Start the waiting round and take the can; wait until the round ends with the can still in hand."""
    wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="the round to wait")
    done = len(study_status(client, sid)["study"]["results"])
    can = client.app.state.registry.get(sid).live.body_positions()["red_can"]
    part = {"Authorization": f"Bearer {token}"}
    assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": True}
    # taken at once, as a person does who presses start and reaches for the can: before the session's
    # thread has noticed the start, a grab made after it belongs to the round (it was once dropped with
    # what was done to the frozen scene)
    grab = {"kind": "grab", "body": "red_can", "point": list(can), "target": list(can)}
    assert client.post(f"/api/sessions/{sid}/inputs", json=grab, headers=part).status_code == 202
    wait_for(lambda: study_status(client, sid)["holding"] == "red_can", what="the can in the person's hand")
    wait_for(lambda: len(study_status(client, sid)["study"]["results"]) > done, what="the round to end")
    wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="the next round to wait")


def release(client, sid: str, token: str) -> None:
    r = client.post(
        f"/api/sessions/{sid}/inputs", json={"kind": "release"}, headers={"Authorization": f"Bearer {token}"}
    )
    assert r.status_code == 202, r.text


def test_a_release_sent_between_rounds_leaves_nothing_grabbed_when_the_next_round_starts(tmp_path, protocols):
    with studio(tmp_path, 0, protocol_dir=protocols) as client:
        r = client.post("/api/sessions", json={"protocol": STUDY, "paced": True, "start": True}, headers=EXP)
        sid, token = r.json()["id"], r.json()["participant_token"]
        start_round_holding_the_can(client, sid, token)
        release(client, sid, token)  # while the next round waits
        assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": True}
        t = study_status(client, sid)["sim_time"]
        st = wait_for(lambda: (s := study_status(client, sid))["sim_time"] > t + 0.1 and s, what="round 2 to run")
        assert st["holding"] is None and st["held"] == []
        mcap = st["study"]["mcap"]
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)
    with SessionReader(mcap) as rec:
        inputs = [(m.data["kind"], m.data.get("by")) for m in rec.messages(["/human_inputs"])]
    assert inputs[0] == ("grab", None) and ("release", "session") in inputs  # the round's end let go, recorded


def test_a_release_sent_before_a_reload_leaves_nothing_grabbed(tmp_path, protocols):
    with studio(tmp_path, 0, protocol_dir=protocols) as client:
        join_and_consent(client, STUDY)
        cookie = client.cookies.get("dyad_study")
        sid, token, _ = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        start_round_holding_the_can(client, sid, token)
        release(client, sid, token)  # and the studio stops before the round it waits at starts
    with studio(tmp_path, 0, protocol_dir=protocols) as client:  # the session resumes from its checkpoint
        client.cookies.set("dyad_study", cookie, path=f"/study/{STUDY}")
        sid2, token2, _ = live_of(
            client, client.get(f"/study/{STUDY}/session", follow_redirects=False).headers["location"]
        )
        st = wait_for(
            lambda: (s := study_status(client, sid2))["study"]["waiting_for_participant"] and s, what="resume"
        )
        assert st["study"]["learner_state"].startswith("resumed at episode 2") and st["holding"] is None
        assert client.post(f"/api/sessions/{sid2}/ready", params={"token": token2}).json() == {"started": True}
        t = st["sim_time"]
        st = wait_for(lambda: (s := study_status(client, sid2))["sim_time"] > t + 0.1 and s, what="round 2 to run")
        assert st["holding"] is None and st["held"] == []


def _message(kind: str, **fields) -> bytes:
    return msgspec.msgpack.encode({"type": kind, **fields})


def test_a_reload_mid_drag_lets_go_of_what_the_hand_held(tmp_path):
    """A page reloaded (or a tab closed) mid-drag sends no drag end itself: viser ends the departed client's
    drag, so the viewer lets go for it, and the reloaded page can take hold again (a guard: this held)."""
    with studio(tmp_path, 0) as client:  # the default session hosts: the drag targets come from the host
        r = client.post("/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP)
        sid, token = r.json()["id"], r.json()["participant_token"]
        live = client.app.state.registry.get(sid).live
        node, index = live.viewer.drag_targets["red_can"]
        can = [float(v) for v in wait_for(lambda: live.body_positions().get("red_can"), what="the can")]
        camera = _message(
            "ViewerCameraMessage", wxyz=[1.0, 0.0, 0.0, 0.0], position=[1.0, -1.0, 1.5], image_height=480,
            image_width=640, fov=0.9, near=0.01, far=100.0, look_at=[0.4, 0.0, 0.9], up_direction=[0.0, 0.0, 1.0],
        )  # fmt: skip
        start = _message(
            "SceneNodeDragMessage", phase="start", name=node, instance_index=index, start_position=can,
            start_screen_pos=[0.5, 0.5], end_position=can, end_screen_pos=[0.5, 0.5], button="left", modifier=None,
            owner="",
        )  # fmt: skip
        holding = lambda: client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]["holding"]  # noqa: E731
        for _page_load in range(2):
            with client.websocket_connect(f"/s/{sid}/ws?token={token}", subprotocols=["viser-v1.1.1"]) as ws:
                ws.receive_bytes()
                ws.send_bytes(camera)
                ws.send_bytes(start)
                wait_for(lambda: holding() == "red_can", what="the can in the person's hand")
            wait_for(lambda: holding() is None, what="the hand to let go when the page went away")
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)
