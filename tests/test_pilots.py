"""An experimenter's session is a pilot: a participant row of its own (role `pilot`), joined to its sessions
by id, never to a participant who joined through the study link, before or after a restart of the studio
(the startup demo session too); a withdrawal of that participant leaves the pilots' rows and files; a
pilot's learner is never handed on to a real participant; reports leave pilots out unless asked.
"""

from __future__ import annotations

import csv
import io
import zipfile

from fastapi.testclient import TestClient
from study_path_helpers import EXP, join_and_consent, live_of, play_round, settings, studio, wait_for

from server.app import create_app
from server.cli import main
from studies.storage.database import open_database

STUDY = "study_path"  # tests/protocols/study_path.toml: three short rounds, the learner carried across slots
COOKIE = "dyad_study"


def pilot(client: TestClient, participant: int = 0) -> tuple[str, str, object]:
    """An experimenter's paced session of slot `participant`, started: (id, participant token, live)."""
    r = client.post("/api/sessions", json={"protocol": STUDY, "participant": participant, "paced": True, "start": True},
                    headers=EXP)  # fmt: skip
    assert r.status_code == 201, r.text
    body = r.json()
    return body["id"], body["participant_token"], client.app.state.registry.get(body["id"]).live


def run_through(client: TestClient, sid: str, token: str, live) -> None:
    for _ in range(3):
        play_round(client, sid, token)
    wait_for(lambda: live.record.status == "completed", what="the session to complete")


def sessions_of(client: TestClient, participant_id: int) -> list:
    db = open_database(client.app.state.settings.database_url)
    try:
        return [r for r in db.list_sessions(1) if r.participant_id == participant_id]
    finally:
        db.close()


def test_a_consented_participant_owns_no_experimenter_session_before_or_after_a_restart(tmp_path):
    with studio(tmp_path, 0) as client:
        join_and_consent(client, STUDY)
        cookie = client.cookies.get(COOKIE)
        (person,) = client.get("/api/studies/1/participants", headers=EXP).json()
        assert person["code"] == "P01" and not person["pilot"]

        sid, token, live = pilot(client)  # "participant 0" of the same protocol, every round of it
        run_through(client, sid, token, live)
        assert live.record.participant_id != person["id"] and live.record.code == "P01-pilot1"
        assert sessions_of(client, person["id"]) == []
        status = client.get(f"/study/{STUDY}/status").json()
        assert status["state"] == "consented" and status["completion_code"] is None  # no code for rounds not run
        people = {p["code"]: p for p in client.get("/api/studies/1/participants", headers=EXP).json()}
        assert people["P01-pilot1"]["pilot"] and people["P01-pilot1"]["role"] == "pilot"
        assert people["P01-pilot1"]["pilot_slot"] == 0 and people["P01-pilot1"]["slot"] is None
        (study,) = client.get("/api/studies", headers=EXP).json()
        assert study["participants"] == {"consented": 1} and study["pilots"] == 1
        pilot_files = [live.record.mcap_path, live.record.checkpoint_path]
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)

    # A restart: the studio's startup demo session and another experimenter session are pilots too.
    with TestClient(create_app(settings(tmp_path, 0), demo_protocol=STUDY)) as client:
        demo, _ = client.app.state.demo
        assert demo.live.plan.pilot and demo.live.record.participant_id != person["id"]
        sid, token, live = pilot(client)
        play_round(client, sid, token)
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)
        assert sessions_of(client, person["id"]) == []
        client.cookies.set(COOKIE, cookie)
        assert client.get(f"/study/{STUDY}/status").json()["completion_code"] is None
        pilots = [p for p in client.get("/api/studies/1/participants", headers=EXP).json() if p["pilot"]]
        assert [p["code"] for p in pilots] == ["P01-pilot1", "P01-pilot2", "P01-pilot3"]
        pilot_files.append(live.record.mcap_path)

        # Their withdrawal deletes nothing of the experimenter's: no row, no recording, no checkpoint.
        r = client.delete(f"/api/studies/1/participants/{person['id']}", headers=EXP)
        assert r.status_code == 200 and r.json()["deleted"] == {"sessions": 0, "files": 0}
        left = client.get("/api/studies/1/participants", headers=EXP).json()
        assert [p["code"] for p in left] == ["P01-pilot1", "P01-pilot2", "P01-pilot3"]
        assert [len(p["sessions"]) for p in left] == [1, 1, 1]
        assert all(f.exists() for f in pilot_files), pilot_files


def test_the_next_participant_carries_on_from_the_participant_before_not_a_pilot(tmp_path):
    with studio(tmp_path, 0) as client:
        join_and_consent(client, STUDY)
        sid, token, live = pilot(client)  # the experimenter runs slot 0 through while P01 reads the instructions
        run_through(client, sid, token, live)
        pilot_session = live.record.session_id
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)

        first, token1, live1 = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        assert wait_for(lambda: live1.learner_source, what="the learner") == "new"
        run_through(client, first, token1, live1)
        assert client.get(f"/study/{STUDY}/status").json()["completion_code"]

        client.cookies.clear()
        join_and_consent(client, STUDY, pid="bbbbbbbbbbbbbbbbbbbbbbb2")
        second, _, live2 = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        assert live2.plan.schedule.code == "P02"
        learner = wait_for(lambda: live2.learner_source, what="the learner")
        assert learner == f"carried over from P01 (session {live1.record.session_id}, completed)"
        assert live1.record.session_id != pilot_session
        client.post(f"/api/sessions/{second}/stop", headers=EXP)

        # The pilot of slot 1 carries on from the pilot of slot 0, not from P01.
        sid, _, live = pilot(client, participant=1)
        learner = wait_for(lambda: live.learner_source, what="the learner")
        assert learner == f"carried over from P01-pilot1 (session {pilot_session}, completed)"
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)

        # The report leaves the pilots out, unless asked for them.
        def report(query: str = "") -> list[dict]:
            r = client.get(f"/api/studies/1/report.zip{query}", headers=EXP)
            assert r.status_code == 200, r.text[:300]
            table = zipfile.ZipFile(io.BytesIO(r.content)).read("episodes.csv").decode()
            return list(csv.DictReader(io.StringIO(table)))

        assert {(e["participant"], e["role"]) for e in report()} == {("P01", "training"), ("P02", "training")}
        with_pilots = {(e["participant"], e["role"]) for e in report("?include_pilots=true")}
        assert ("P01-pilot1", "pilot") in with_pilots and ("P01", "training") in with_pilots

    # `dyad report` the same: pilots only with --include-pilots.
    for flags, pilots in (([], False), (["--include-pilots"], True)):
        out = tmp_path / f"report{len(flags)}"
        assert main(["report", str(tmp_path), "--study", "1", "--out", str(out), *flags]) == 0
        roles = {row["role"] for row in csv.DictReader((out / "episodes.csv").open())}
        assert ("pilot" in roles) is pilots
