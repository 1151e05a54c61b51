"""Bad input on the study path and the dashboard API: clear 4xx answers naming the problem, never a 500."""

from __future__ import annotations

import pytest
from study_path_helpers import EXP, PID, TOKEN, consent_fields, join_and_consent, studio

from studies.storage.database import open_database

STUDY = "study_path"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with studio(tmp_path_factory.mktemp("studio"), 8890, open_studies=["study_path", "study_groups"]) as c:
        yield c


def test_unknown_closed_and_malformed_studies(client):
    assert client.get("/study/moon/join").status_code == 404
    assert "no study 'demo' is open here" in client.get("/study/demo/join").text  # offered, but not open
    for bad in ("Bad..Name", "a" * 80, "%00", "-x"):
        r = client.get(f"/study/{bad}/join")
        assert r.status_code in (404, 422), (bad, r.status_code)
    page = client.get("/study/moon/join", headers={"Accept": "text/html"})
    assert page.status_code == 404 and page.headers["content-type"].startswith("text/html") and "Sorry" in page.text


def test_malformed_platform_ids_are_refused(client):
    for params in ({"PROLIFIC_PID": "<script>"}, {"PROLIFIC_PID": "x" * 65}, {"STUDY_ID": "a b"}, {"SESSION_ID": ""}):
        r = client.get(f"/study/{STUDY}/join", params=params)
        assert r.status_code == 422, (params, r.text)
        assert "<script>" not in r.text  # never echoed


def test_bad_consent_bodies(client):
    fields = consent_fields(client.get(f"/study/{STUDY}/join").text)
    cases = [
        ({"accept": False, **fields}, 422),
        ({**fields}, 422),
        ({"accept": True, "version": "1", "text_hash": fields["text_hash"]}, 409),  # an older text's version
        ({"accept": True, "version": "2", "text_hash": "0" * 64}, 409),  # not the text shown
        ({"accept": True, **fields, "PROLIFIC_PID": "drop table"}, 422),
        ({"accept": True, **fields, "extra": 1}, 422),
    ]
    for body, expected in cases:
        r = client.post(f"/study/{STUDY}/consent", json=body)
        assert r.status_code == expected, (body, r.text)
    r = client.post(f"/study/{STUDY}/consent", content=b"\xff not json", headers={"Content-Type": "application/json"})
    assert r.status_code in (400, 422)  # the body is not JSON
    assert "changed" in client.post(f"/study/{STUDY}/consent", json=cases[2][0]).json()["detail"]


def test_pages_need_the_participants_token(client):
    client.cookies.clear()
    for method, path in (("GET", "instructions"), ("GET", "complete"), ("GET", "status"), ("POST", "session"),
                         ("GET", "session")):  # fmt: skip
        r = client.request(method, f"/study/{STUDY}/{path}")
        assert r.status_code == 401 and "study through its link" in r.json()["detail"], (path, r.text)
        r = client.request(method, f"/study/{STUDY}/{path}", params={"token": "not-a-token"})
        assert r.status_code == 401, (path, r.text)
    assert client.post(f"/study/{STUDY}/withdraw", json={"confirm": True}).status_code == 401


def test_a_token_of_one_study_does_not_open_another(client):
    join_and_consent(client, "study_groups", pid=PID)
    token = client.cookies.get("dyad_study")
    client.cookies.clear()
    r = client.get(f"/study/{STUDY}/instructions", params={"token": token})
    assert r.status_code == 403 and "another study" in r.text
    assert client.post("/study/study_groups/withdraw", params={"token": token}, json={}).status_code == 422
    r = client.post("/study/study_groups/withdraw", params={"token": token}, json={"confirm": True})
    assert r.status_code == 200


def test_the_dashboard_api_needs_the_experimenter(client):
    for path in ("/api/studies", "/api/studies/1/participants", "/api/studies/1/curves", "/api/studies/1/report"):
        assert client.get(path).status_code == 401
        assert client.get(path, headers={"Authorization": "Bearer wrong-token-of-some-length"}).status_code == 401
    live = client.post("/api/sessions", json={"scenario": "katana_pick_place"}, headers=EXP).json()
    participant = {"Authorization": f"Bearer {live['participant_token']}"}
    assert client.get("/api/studies", headers=participant).status_code == 403
    client.post(f"/api/sessions/{live['id']}/stop", headers=EXP)
    for path in ("/api/studies/0/curves", "/api/studies/abc/curves", "/api/studies/99999999999/curves"):
        assert client.get(path, headers=EXP).status_code == 422, path
    assert client.get("/api/studies/4242/curves", headers=EXP).status_code == 404
    assert client.get("/api/studies/1/sessions/77/recording", headers=EXP).status_code in (404, 409)
    assert client.delete("/api/studies/1/participants/999", headers=EXP).status_code == 404
    assert client.get("/static/study/../settings.py").status_code == 404
    assert client.get("/static/study/secret.txt").status_code == 404
    assert client.get("/dashboard", params={"token": TOKEN}).status_code == 200


def test_a_flood_gets_429(tmp_path):
    with studio(tmp_path, 8900, study_requests_per_minute=20) as c:
        codes = [c.get(f"/study/{STUDY}/join").status_code for _ in range(30)]
        assert codes[:20] == [200] * 20 and set(codes[20:]) == {429}
        r = c.get(f"/study/{STUDY}/join")
        assert r.headers["retry-after"] == "60" and "too many requests" in r.json()["detail"]
        assert c.get("/api/health").status_code == 200  # the rest of the studio is unaffected


def test_a_full_studio_asks_the_participant_to_come_back(tmp_path):
    with studio(tmp_path, 8905, max_live_sessions=1) as c:
        busy = c.post("/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP).json()
        join_and_consent(c, "study_groups")
        r = c.post("/study/study_groups/session")
        assert r.status_code == 503 and r.headers["retry-after"] == "60" and "try again" in r.json()["detail"]
        c.post(f"/api/sessions/{busy['id']}/stop", headers=EXP)
        viewer = c.post("/study/study_groups/session").json()["viewer"]  # once a place is free
        c.post(f"/api/sessions/{viewer.split('/')[2].split('?')[0]}/stop", headers=EXP)


def test_a_prolific_id_alone_does_not_reopen_someone_elses_enrollment(tmp_path):
    """Coming back without the cookie (another browser) reopens the enrollment only with the attempt's own
    SESSION_ID too: a Prolific id is seen by researchers and other studies, so it is no credential."""
    with studio(tmp_path, 9030) as client:
        join_and_consent(client, STUDY, STUDY_ID="st-1", SESSION_ID="attempt-1")
        client.cookies.clear()
        stranger = client.get(f"/study/{STUDY}/join", params={"PROLIFIC_PID": PID}, follow_redirects=False)
        assert stranger.status_code == 409 and "taken part in this study already" in stranger.text
        assert not client.cookies.get("dyad_study")
        guess = client.get(
            f"/study/{STUDY}/join", params={"PROLIFIC_PID": PID, "SESSION_ID": "attempt-2"}, follow_redirects=False
        )
        assert guess.status_code == 409 and not client.cookies.get("dyad_study")
        fields = consent_fields(client.get(f"/study/{STUDY}/join").text)  # the plain link: a consent form
        again = client.post(f"/study/{STUDY}/consent", json={"accept": True, **fields, "PROLIFIC_PID": PID})
        assert again.status_code == 409 and "taken part" in again.json()["detail"]  # no second person for one id
        db = open_database(client.app.state.settings.database_url)
        try:
            assert [p.prolific_pid for p in db.list_participants(1)] == [PID]
        finally:
            db.close()
        back = client.get(
            f"/study/{STUDY}/join", params={"PROLIFIC_PID": PID, "SESSION_ID": "attempt-1"}, follow_redirects=False
        )
        assert back.status_code == 303 and back.headers["location"] == f"/study/{STUDY}/instructions"
        assert client.cookies.get("dyad_study")
