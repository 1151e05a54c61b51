"""The experimenter's dashboard API over HTTP: studies, participants, learning curves that grow as a session
runs, assignment decisions, MCAP downloads once closed, the report, and withdrawal by the experimenter."""

from __future__ import annotations

import io
import re
import zipfile

from study_path_helpers import EXP, PID, join_and_consent, live_of, play_round, studio, wait_for

from studies.recording.reader import SessionReader

STUDY = "study_path"


def test_the_dashboard_follows_a_study_as_it_runs(tmp_path):
    with studio(tmp_path, 8920) as client:
        join_and_consent(client, STUDY, STUDY_ID="st", SESSION_ID="se")
        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token, live = live_of(client, viewer)

        (study,) = client.get("/api/studies", headers=EXP).json()
        assert study["protocol"] == STUDY and study["join_path"] == f"/study/{STUDY}/join"
        assert study["participants"] == {"consented": 1} or study["participants"] == {"active": 1}
        sessions = client.get(f"/api/studies/{study['id']}/curves", headers=EXP).json()
        assert [len(s["episodes"]) for s in sessions] == [0]

        lengths = []
        for _ in range(2):  # the curve grows by one point per round, while the session runs
            play_round(client, sid, token)
            (curve,) = client.get(f"/api/studies/{study['id']}/curves", headers=EXP).json()
            lengths.append(len(curve["episodes"]))
            assert curve["participant"] == "P01" and curve["status"] == "running"
        assert lengths == [1, 2]
        assert curve["episodes"][0] == {
            "index": 0, "phase": "rounds", "reward": 0.0, "success": True, "outcome": "script_completed"
        }  # fmt: skip

        (person,) = client.get(f"/api/studies/{study['id']}/participants", headers=EXP).json()
        assert (person["code"], person["prolific_pid"], person["study_id_ext"], person["session_id_ext"]) == (
            "P01", PID, "st", "se"
        )  # fmt: skip
        assert person["consent_version"] == "2" and person["enrollment"] == "running" and person["slot"] == 0
        (row,) = person["sessions"]
        assert row["status"] == "running" and not row["recording"]
        url = f"/api/studies/{study['id']}/sessions/{row['id']}/recording"
        r = client.get(url, headers=EXP)
        assert r.status_code == 409 and "not closed yet" in r.text  # still being written
        (decision,) = client.get(f"/api/studies/{study['id']}/assignments", headers=EXP).json()
        assert decision["kind"] == "assign" and decision["slot"] == 0 and decision["reason"] == "assigned"

        # Pause and stop, as the dashboard's buttons do, through the sessions API.
        assert client.post(f"/api/sessions/{sid}/pause", headers=EXP).json()["status"]["state"] == "paused"
        stopped = client.post(f"/api/sessions/{sid}/stop", headers=EXP).json()["status"]
        assert stopped["state"] == "stopped" and stopped["study"]["db_status"] == "aborted"
        r = client.get(url, headers=EXP)
        assert r.status_code == 200 and r.content[:8] == b"\x89MCAP0\r\n"
        saved = tmp_path / "download.mcap"
        saved.write_bytes(r.content)
        with SessionReader(saved) as rec:
            assert rec.metadata()["participant"] == "P01" and rec.topics()["/joint_states"] > 0

        r = client.get(f"/api/studies/{study['id']}/report", headers=EXP)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html"), r.text[:300]
        assert "<html" in r.text.lower()
        r = client.get(f"/api/studies/{study['id']}/report.zip", headers=EXP)
        names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
        assert "report.html" in names and "episodes.csv" in names

        deleted = client.delete(f"/api/studies/{study['id']}/participants/{person['id']}", headers=EXP).json()
        assert deleted["withdrawn"] and deleted["deleted"]["sessions"] == 1
        assert client.get(f"/api/studies/{study['id']}/participants", headers=EXP).json() == []
        assert not list((tmp_path / "recordings").glob("*P01*")) and not list((tmp_path / "checkpoints").glob("*P01*"))
        assert not (tmp_path / "reports" / f"study{study['id']}").exists()  # the report had their episodes
        wait_for(lambda: not live.alive, what="the session to be gone")


def test_the_dashboard_page_loads_nothing_from_elsewhere(tmp_path):
    with studio(tmp_path, 8930) as client:
        page = client.get("/dashboard")
        assert page.status_code == 200 and "experimenter's dashboard" in page.text
        sources = re.findall(r'(?:src|href)="([^"]+)"', page.text)
        assert sources and all(s.startswith("/") for s in sources), sources
        for name in ("dashboard.js", "study.js", "study.css", "uPlot.iife.min.js", "uPlot.min.css"):
            asset = client.get(f"/static/study/{name}")
            text = asset.text.replace('"http://www.w3.org/2000/svg"', "")  # SVG's namespace name, not a fetch
            text = text.replace("/*! https://github.com/leeoniya/uPlot (v1.6.32) */", "")  # its banner comment
            assert asset.status_code == 200 and "http://" not in text and "https://" not in text, name
        licence = client.get("/static/study/uPlot.LICENSE")  # the vendored chart library's licence, beside it
        assert licence.status_code == 200 and "MIT License" in licence.text
