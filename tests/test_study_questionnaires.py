"""Questionnaires on the study path and the Prolific round trip, through the app (real SQLite, a real live
session of one round): the block due before the session, drafts kept, required items and bad answers
refused with a message per item, the session refused until it is answered; after the session the
completion page sends the participant to the blocks after it, and only then does the status give the
study-wide completion code and the completion URL. Bad links get an HTML page in the study's style."""

from __future__ import annotations

import csv
import json
import re

import pytest
from study_path_helpers import EXP, PID, join_and_consent, live_of, play_round, studio

STUDY = "study_prolific"
IDS = {"STUDY_ID": "st-9", "SESSION_ID": "se-9"}
ABOUT = {"age": 31, "robots_before": "never", "devices": ["mouse", "touchpad"], "expect": 4, "comments": "none"}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with studio(tmp_path_factory.mktemp("studio"), 8930, open_studies=[STUDY]) as c:
        yield c


def saved_answers(page: str) -> dict:
    return json.loads(re.search(r"saved = (\{.*?\});", page).group(1))


def godspeed_and_tlx() -> tuple[dict, dict]:
    from studies.questionnaires.blocks import GODSPEED, NASA_TLX

    godspeed = {f"{s}_{k}": 1 + (k % 5) for s, pairs in GODSPEED.items() for k in range(1, len(pairs) + 1)}
    return godspeed, {key: 5 * k for k, key in enumerate(NASA_TLX)}


def test_a_participant_answers_before_and_after_the_session_then_gets_the_study_code(client, tmp_path):
    client.cookies.clear()
    first = join_and_consent(client, STUDY, PID, **IDS)
    assert first["next"] == f"/study/{STUDY}/questionnaire"
    r = client.get(f"/study/{STUDY}/instructions", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/study/{STUDY}/questionnaire"
    assert client.post(f"/study/{STUDY}/session").status_code == 409  # not before the questionnaire
    page = client.get(f"/study/{STUDY}/questionnaire")
    assert page.status_code == 200 and "Working with a robot arm" in page.text and "About you" in page.text
    assert "Internal:" not in page.text  # the protocol's description is not the participants' title

    url = f"/study/{STUDY}/questionnaire/about_you"
    draft = client.post(url, json={"answers": {"age": 31, "expect": 9}, "final": False})
    assert draft.status_code == 422 and set(draft.json()["errors"]) == {"expect"} and draft.json()["saved"] == ["age"]
    assert saved_answers(client.get(f"/study/{STUDY}/questionnaire").text) == {"age": 31}  # a reload shows it
    bad = {"age": 12, "robots_before": "sometimes", "devices": ["mouse", "pen"], "expect": 0, "comments": "x" * 501}
    r = client.post(url, json={"answers": bad, "final": True})
    assert r.status_code == 422 and set(r.json()["errors"]) == set(bad), r.text
    assert "from 18 to 99" in r.json()["errors"]["age"] and "500 characters" in r.json()["errors"]["comments"]
    r = client.post(url, json={"answers": {"age": 31}, "final": True})
    assert r.status_code == 422 and set(r.json()["errors"]) == {"robots_before", "expect"}  # the required ones
    assert client.post(url, json={"answers": {"nope": 1}, "final": False}).status_code == 422
    for body in (b'{"answers": {"age": NaN}, "final": true}', b'{"answers": {"age": {"x": 1}}}', b'{"final": 1}'):
        r = client.post(url, content=body, headers={"Content-Type": "application/json"})
        assert r.status_code == 422 and "NaN" not in r.text, (body, r.text)  # refused, never a 500
    r = client.post(url, json={"answers": ABOUT, "final": True})
    assert r.status_code == 200 and r.json()["next"] == f"/study/{STUDY}/instructions", r.text
    assert client.post(url, json={"answers": ABOUT, "final": True}).status_code == 409  # answered already

    viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
    sid, token, live = live_of(client, viewer)
    play_round(client, sid, token)
    from waiting import wait_for

    wait_for(lambda: client.get(f"/study/{STUDY}/status").json().get("next"), 30, "the session's end")
    status = client.get(f"/study/{STUDY}/status").json()
    assert status["completion_code"] is None and status["completion_url"] is None
    r = client.get(f"/study/{STUDY}/complete", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/study/{STUDY}/questionnaire"
    page = client.get(f"/study/{STUDY}/questionnaire").text
    assert "Your impression of the robot" in page and "Moving rigidly" in page and "Quiescent" in page
    assert "Please rate your emotional state on these scales:" in page and "Bartneck" in page
    godspeed, tlx = godspeed_and_tlx()
    assert client.post(f"/study/{STUDY}/questionnaire/workload", json={"answers": tlx}).status_code == 409
    assert (
        client.post(f"/study/{STUDY}/questionnaire/godspeed", json={"answers": godspeed, "final": True}).json()["next"]
        == f"/study/{STUDY}/questionnaire"
    )
    client.cookies.clear()  # back from another browser with their own link: to the next block due
    r = client.get(f"/study/{STUDY}/join", params={"PROLIFIC_PID": PID, **IDS}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/study/{STUDY}/questionnaire", r.text
    page = client.get(f"/study/{STUDY}/questionnaire").text
    assert "How hurried or rushed was the pace of the task?" in page and "Hart &amp; Staveland" in page
    assert client.post(f"/study/{STUDY}/questionnaire/workload", json={"answers": {**tlx, "effort": 7},
                                                                       "final": True}).status_code == 422  # fmt: skip
    r = client.post(f"/study/{STUDY}/questionnaire/workload", json={"answers": tlx, "final": True})
    assert r.json()["next"] == f"/study/{STUDY}/complete"
    wait_for(lambda: client.get(f"/study/{STUDY}/status").json()["completion_code"], 30, "the completion code")
    status = client.get(f"/study/{STUDY}/status").json()
    assert status["completion_code"] == "C1DYAD42"  # the study-wide code, once everything is committed
    assert status["completion_url"] == "https://app.prolific.com/submissions/complete?cc=C1DYAD42"

    db = client.app.state.registry.records.db
    (person,) = [p for p in db.list_participants(1) if p.prolific_pid == PID]
    rows = db.answers_of(person.id)
    assert {n: r.complete for n, r in rows.items()} == {"about_you": True, "godspeed": True, "workload": True}
    assert (
        rows["about_you"].answers == ABOUT and rows["workload"].answers == tlx and rows["godspeed"].block == "godspeed"
    )

    r = client.get("/api/studies/1/answers", headers=EXP)
    assert r.status_code == 200 and {a["questionnaire"] for a in r.json()} == {"about_you", "godspeed", "workload"}

    from studies.report.build import build_report

    build_report(client.app.state.settings.data_dir, tmp_path / "report", study=1)
    with open(tmp_path / "report" / "answers.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 5 + 24 + 6
    row = next(r for r in table if r["item"] == "devices")
    assert (row["participant"], row["questionnaire"], row["value"]) == (person.code, "about_you", "mouse;touchpad")
    tlx_rows = [r for r in table if r["questionnaire"] == "workload"]
    assert [int(r["value"]) for r in tlx_rows] == list(tlx.values()) and tlx_rows[0]["scale"] == "mental"
    report = (tmp_path / "report" / "report.html").read_text()
    assert "Questionnaires" in report and "raw_tlx" in report and "perceived_safety" in report

    r = client.post(f"/study/{STUDY}/withdraw", json={"confirm": True})  # the answers go with the participant
    assert r.status_code == 200 and db.study_answers(1) == []


def test_a_bad_prolific_id_gets_a_page_in_the_studys_style_and_api_clients_json(client):
    client.cookies.clear()
    html = {"Accept": "text/html,application/xhtml+xml"}
    r = client.get(f"/study/{STUDY}/join", params={"PROLIFIC_PID": "<script>x", **IDS}, headers=html)
    assert r.status_code == 422 and r.headers["content-type"].startswith("text/html")
    assert "Working with a robot arm" in r.text and "PROLIFIC_PID" in r.text and "<script>x" not in r.text
    assert "&lt;script" not in r.text  # not echoed at all
    r = client.get(f"/study/{STUDY}/join", params={"PROLIFIC_PID": "<script>x"})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/json")
    r = client.get(f"/study/{STUDY}/nowhere", headers=html)
    assert r.status_code == 404 and "no such page" in r.text and "Working with a robot arm" in r.text
    assert client.get(f"/study/{STUDY}/nowhere").headers["content-type"].startswith("application/json")
    r = client.get(f"/study/{STUDY}/instructions", headers=html)
    assert r.status_code == 401 and "<h1>Sorry</h1>" in r.text and "Working with a robot arm" in r.text
    assert client.get("/api/studies/1/nothing", headers=html).headers["content-type"].startswith("application/json")
