"""The studio's HTTP and websocket API through TestClient: every route's happy and error paths.

One app (and its lifespan) for the module; sessions are real (a World in a thread, a viser server on
127.0.0.1), so the module opens only a few.
"""

from __future__ import annotations

import base64
import json
import tempfile

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect
from waiting import wait_for

from server.app import create_app
from server.settings import Settings

TOKEN = "experimenter-token-for-the-api-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}


# Built at import for schemathesis, which reads the schema at collection; building starts nothing (the
# lifespan, entered by the `client` fixture, does). Routes the fuzzer reaches may open the database, so the
# data folder is a fresh temporary one, never the working directory.
DATA_DIR = tempfile.mkdtemp(prefix="dyad-api-tests-")
APP = create_app(Settings(experimenter_token=TOKEN, data_dir=DATA_DIR, viser_port_start=0, max_live_sessions=3))


@pytest.fixture(scope="module")
def app():
    return APP


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def session(client):
    """A running Katana session: (id, participant token)."""
    r = client.post("/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP)
    assert r.status_code == 201, r.text
    return r.json()["id"], r.json()["participant_token"]


@pytest.fixture(scope="module")
def other(client):
    """A second session, not started: its participant must not reach the first."""
    r = client.post("/api/sessions", json={"scenario": "katana_pick_place"}, headers=EXP)
    assert r.status_code == 201, r.text
    return r.json()["id"], r.json()["participant_token"]


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def denial(client, url: str, **kwargs) -> int:
    """The HTTP status with which a websocket handshake is refused."""
    with pytest.raises(WebSocketDenialResponse) as denied, client.websocket_connect(url, **kwargs):
        pass
    return denied.value.status_code


# -- health and auth ---------------------------------------------------------------------------------
def test_health_needs_no_token(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"


@pytest.mark.parametrize("headers", [{}, bearer("not-a-token"), {"Authorization": "Basic abc"}])
def test_experimenter_routes_refuse_missing_or_bad_tokens(client, headers):
    for method, path in [("get", "/api/sessions"), ("post", "/api/sessions"), ("get", "/api/scenarios")]:
        r = client.request(method, path, headers=headers)
        assert r.status_code == 401, (method, path, r.text)
        assert r.headers["www-authenticate"] == "Bearer"


def test_participant_token_is_not_an_experimenter_token(client, session):
    _, token = session
    assert client.get("/api/sessions", headers=bearer(token)).status_code == 403
    assert client.post("/api/sessions", headers=bearer(token)).status_code == 403


# -- creating and listing sessions ---------------------------------------------------------------------
def test_create_returns_an_unguessable_participant_link(client, session):
    sid, token = session
    assert len(base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))) * 8 >= 128
    listed = client.get("/api/sessions", headers=EXP).json()
    assert sid in [s["id"] for s in listed]


def test_create_rejects_bad_bodies_naming_what_is_valid(client):
    r = client.post("/api/sessions", json={"scenario": "moon_base"}, headers=EXP)
    assert r.status_code == 422 and "katana_pick_place" in r.json()["detail"]
    for body in ({"seed": -1}, {"seed": "x"}, {"colour": "red"}, {"person_present": "yes"}):
        assert client.post("/api/sessions", json=body, headers=EXP).status_code == 422, body


def test_scenarios_are_listed(client):
    names = [s["name"] for s in client.get("/api/scenarios", headers=EXP).json()]
    assert "katana_pick_place" in names and "dexter_table" in names


def test_session_status_for_experimenter_and_own_participant_only(client, session, other):
    sid, token = session
    r = client.get(f"/api/sessions/{sid}", headers=EXP)
    assert r.status_code == 200 and r.json()["status"]["state"] == "running"
    assert client.get(f"/api/sessions/{sid}", params={"token": token}).status_code == 200
    assert client.get(f"/api/sessions/{sid}", headers=bearer(other[1])).status_code == 403
    assert client.get(f"/api/sessions/{sid}").status_code == 401
    assert client.get("/api/sessions/000000000000", headers=EXP).status_code == 404
    assert client.get("/api/sessions/bad%20id!", headers=EXP).status_code == 422


def test_controls_follow_the_session_states(client):
    r = client.post("/api/sessions", json={"scenario": "dexter_table"}, headers=EXP)
    sid, token = r.json()["id"], r.json()["participant_token"]
    state = r.json()["status"]["state"]
    assert state == "ready"
    assert client.post(f"/api/sessions/{sid}/pause", headers=EXP).status_code == 409  # not running yet
    for action, expected in [("start", "running"), ("pause", "paused"), ("resume", "running"), ("stop", "stopped")]:
        r = client.post(f"/api/sessions/{sid}/{action}", headers=EXP)
        assert r.status_code == 200, r.text
        assert r.json()["status"]["state"] == expected
    r = client.post(f"/api/sessions/{sid}/start", headers=EXP)
    assert r.status_code == 409 and "stopped" in r.json()["detail"]
    assert client.post(f"/api/sessions/{sid}/stop", headers=bearer(token)).status_code == 403
    assert client.post("/api/sessions/000000000000/stop", headers=EXP).status_code == 404
    r = client.post(f"/api/sessions/{sid}/inputs", json={"kind": "release"}, headers=bearer(token))
    assert r.status_code == 409
    assert client.get(f"/s/{sid}", params={"token": token}).status_code == 410


def test_live_sessions_are_limited(client, session, other):
    r = client.post("/api/sessions", json={}, headers=EXP)  # the third live one: allowed
    assert r.status_code == 201
    third = r.json()["id"]
    r = client.post("/api/sessions", json={}, headers=EXP)
    assert r.status_code == 409 and "at most 3" in r.json()["detail"]
    client.post(f"/api/sessions/{third}/stop", headers=EXP)


def test_a_new_link_revokes_the_old_token(client):
    r = client.post("/api/sessions", json={}, headers=EXP)
    sid, old = r.json()["id"], r.json()["participant_token"]
    r = client.post(f"/api/sessions/{sid}/participant-link", headers=EXP)
    assert r.status_code == 200 and r.json()["participant_path"].startswith(f"/s/{sid}?token=")
    new = r.json()["participant_token"]
    assert client.get(f"/api/sessions/{sid}", headers=bearer(old)).status_code == 401
    assert client.get(f"/api/sessions/{sid}", headers=bearer(new)).status_code == 200
    client.post(f"/api/sessions/{sid}/stop", headers=EXP)


# -- inputs ------------------------------------------------------------------------------------------
VALID_INPUTS = [
    {"kind": "presence", "present": True},
    {"kind": "show_card", "colour": "white"},
    {"kind": "hide_card"},
    {"kind": "press", "button": "gripper"},
    {"kind": "release"},
]


@pytest.mark.parametrize("body", VALID_INPUTS, ids=[b["kind"] for b in VALID_INPUTS])
def test_participant_inputs_are_queued(client, session, body):
    sid, token = session
    r = client.post(f"/api/sessions/{sid}/inputs", json=body, headers=bearer(token))
    assert r.status_code == 202, r.text
    assert r.json() == {"queued": True, "kind": body["kind"]}


def test_inputs_reach_the_world(client, session):
    sid, token = session
    client.post(f"/api/sessions/{sid}/inputs", json={"kind": "presence", "present": False}, headers=bearer(token))
    wait_for(lambda: client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]["present"] is False)
    client.post(f"/api/sessions/{sid}/inputs", json={"kind": "presence", "present": True}, headers=bearer(token))
    wait_for(lambda: client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]["present"] is True)


def test_only_the_sessions_participant_may_send_inputs(client, session, other):
    sid, token = session
    body = {"kind": "release"}
    assert client.post(f"/api/sessions/{sid}/inputs", json=body, headers=bearer(other[1])).status_code == 403
    assert client.post(f"/api/sessions/{sid}/inputs", json=body, headers=EXP).status_code == 403
    assert client.post(f"/api/sessions/{sid}/inputs", json=body).status_code == 401
    assert client.post("/api/sessions/000000000000/inputs", json=body, headers=bearer(token)).status_code == 404


NON_FINITE = [
    '{"kind": "drag", "target": [NaN, 0.0, 1.0]}',
    '{"kind": "drag", "target": [0.0, Infinity, 1.0]}',
    '{"kind": "grab", "body": "katana_link5", "point": [0.3, 0.0, 1.1], "target": [-Infinity, 0, 1]}',
    '{"kind": "drag", "target": [1e999, 0, 0]}',
]


@pytest.mark.parametrize("raw", NON_FINITE)
def test_non_finite_numbers_get_422_not_500(client, session, raw):
    sid, token = session
    r = client.post(
        f"/api/sessions/{sid}/inputs",
        content=raw.encode(),
        headers={**bearer(token), "content-type": "application/json"},
    )
    assert r.status_code == 422, r.text
    assert "finite" in r.text and "NaN" not in r.text and "Infinity" not in r.text  # nothing echoed


def test_python_json_nan_is_refused(client, session):
    sid, token = session
    raw = json.dumps({"kind": "drag", "target": [float("nan"), 0.0, 1.0]})  # Python writes NaN
    assert "NaN" in raw
    r = client.post(
        f"/api/sessions/{sid}/inputs", content=raw, headers={**bearer(token), "content-type": "application/json"}
    )
    assert r.status_code == 422


BAD_INPUTS = [
    ({"kind": "grab", "body": "moon", "point": [0, 0, 1], "target": [0, 0, 1]}, "grabbable bodies"),
    ({"kind": "grab", "body": "katana_link5", "point": [0.33, 0, 1.1], "target": [9, 0, 1]}, "at most 4"),
    ({"kind": "grab", "body": "red_can", "point": [0.0, 0.0, 1.0], "target": [0, 0, 1]}, "not on 'red_can'"),
    ({"kind": "drag", "target": [0, 0, 50]}, "at most 4"),
    ({"kind": "press", "button": "self_destruct"}, "buttons: ['gripper']"),
    ({"kind": "show_card", "colour": "red"}, "cards: ['white']"),
    ({"kind": "teleport"}, "union_tag_invalid"),
    ({"target": [0, 0, 1]}, "union_tag_not_found"),
    ({"kind": "drag", "target": [0, 0]}, "missing"),
    ({"kind": "presence", "present": "yes"}, "bool_type"),
    ({"kind": "release", "extra": 1}, "extra_forbidden"),
]


@pytest.mark.parametrize("body,message", BAD_INPUTS, ids=[m for _, m in BAD_INPUTS])
def test_bad_inputs_get_422_with_a_clear_message(client, session, body, message):
    sid, token = session
    r = client.post(f"/api/sessions/{sid}/inputs", json=body, headers=bearer(token))
    assert r.status_code == 422, r.text
    assert message in r.text


def test_malformed_json_gets_422(client, session):
    sid, token = session
    r = client.post(
        f"/api/sessions/{sid}/inputs",
        content=b"{kind: drag",
        headers={**bearer(token), "content-type": "application/json"},
    )
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "json_invalid"


def test_inputs_websocket_acknowledges_each_message(client, session):
    sid, token = session
    with client.websocket_connect(f"/api/sessions/{sid}/inputs/ws?token={token}") as ws:
        ws.send_text(json.dumps({"kind": "press", "button": "gripper"}))
        assert json.loads(ws.receive_text()) == {"accepted": True, "status": 202, "kind": "press"}
        ws.send_text('{"kind": "drag", "target": [NaN, 0, 0]}')
        reply = json.loads(ws.receive_text())
        assert reply["status"] == 422 and not reply["accepted"]
        ws.send_text(json.dumps({"kind": "press", "button": "horn"}))
        assert "buttons" in json.loads(ws.receive_text())["detail"]
        ws.send_text("x" * 10_000)
        assert json.loads(ws.receive_text())["status"] == 422


@pytest.mark.parametrize(
    "who,status", [("other", 403), ("experimenter", 403), ("nobody", 401), ("garbage", 401)], ids=str
)
def test_inputs_websocket_refuses_others(client, session, other, who, status):
    sid, _ = session
    token = {"other": other[1], "experimenter": TOKEN, "nobody": "", "garbage": "x" * 30}[who]
    assert denial(client, f"/api/sessions/{sid}/inputs/ws?token={token}") == status


# -- the viewer page and its relay ---------------------------------------------------------------------
def test_viewer_page_is_viser_pointed_at_the_relay(client, session):
    sid, token = session
    r = client.get(f"/s/{sid}", params={"token": token})
    assert r.status_code == 200
    assert f'"/s/{sid}/ws"' in r.text and "Viser" in r.text
    assert r.headers["cache-control"] == "no-store" and r.headers["referrer-policy"] == "no-referrer"
    assert client.get(f"/s/{sid}", params={"token": TOKEN}).status_code == 200  # experimenters watch


def test_viewer_page_refuses_others(client, session, other):
    sid, _ = session
    assert client.get(f"/s/{sid}", params={"token": other[1]}).status_code == 403
    assert client.get(f"/s/{sid}").status_code == 401
    assert client.get("/s/000000000000", params={"token": TOKEN}).status_code == 404


def test_relay_carries_viser_frames(client, session):
    sid, token = session
    with client.websocket_connect(f"/s/{sid}/ws?token={token}", subprotocols=["viser-v1.1.1"]) as ws:
        assert ws.accepted_subprotocol == "viser-v1.1.1"
        assert isinstance(ws.receive_bytes(), bytes)  # the scene, replayed to the new client


def test_relay_checks_token_and_origin(client, session, other):
    sid, token = session
    assert denial(client, f"/s/{sid}/ws?token={other[1]}") == 403
    assert denial(client, f"/s/{sid}/ws?token={token}", headers={"origin": "https://evil.example"}) == 403
    assert denial(client, f"/s/{sid}/ws") == 401
    assert denial(client, "/s/000000000000/ws?token=" + TOKEN) == 404
    same_host = {"origin": "http://testserver"}
    with client.websocket_connect(f"/s/{sid}/ws?token={token}", headers=same_host, subprotocols=["viser-v1.1.1"]):
        pass


def test_unknown_routes_are_404(client):
    assert client.get("/api/nothing").status_code == 404
    with pytest.raises(WebSocketDisconnect), client.websocket_connect("/api/nothing/ws"):
        pass


# -- the whole schema, fuzzed --------------------------------------------------------------------------
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_no_server_errors_anywhere(case, client):
    response = case.call(headers=EXP)
    assert response.status_code < 500, (case.method, case.path, response.status_code, response.text[:300])
