"""A live study's episode rows are the rows a headless run writes (`studies.run.rows`): the same keys, the
phase's episode number and its exploration filled, so a live study's report has those columns too.

The live side is a participant who joined through the study link and played every round; the headless
side is `dyad run` of the same protocol and seed with a simulated participant.
"""

from __future__ import annotations

import csv
import io
import zipfile

from study_path_helpers import EXP, PROTOCOLS, join_and_consent, live_of, play_round, studio, wait_for

from studies.run.runner import run_protocol
from studies.storage.database import open_database

STUDY = "study_path"


def _rows(db_url: str) -> list:
    db = open_database(db_url)
    try:
        return [ep for s in db.list_sessions(1) for ep in db.episodes_of(s.id)]
    finally:
        db.close()


def test_a_live_study_writes_the_episode_rows_a_headless_run_writes_and_its_report_has_them(tmp_path):
    with studio(tmp_path / "studio", 0) as client:
        join_and_consent(client, STUDY)
        sid, token, live = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        for _ in range(3):
            play_round(client, sid, token)
        wait_for(lambda: live.record.status == "completed", what="the session to complete")
        r = client.get("/api/studies/1/report.zip", headers=EXP)
        assert r.status_code == 200, r.text[:300]
        table = zipfile.ZipFile(io.BytesIO(r.content)).read("episodes.csv").decode()
        live_rows = _rows(client.app.state.settings.database_url)

    episodes = list(csv.DictReader(io.StringIO(table)))
    assert [(e["participant"], e["phase"], e["phase_episode"]) for e in episodes] == [
        ("P01", "rounds", "0"), ("P01", "rounds", "1"), ("P01", "rounds", "2")
    ]  # fmt: skip
    assert [e["exploration"] for e in episodes] == ["true"] * 3
    assert [e["episode"] for e in episodes] == ["0", "1", "2"]

    run_protocol(str(PROTOCOLS / f"{STUDY}.toml"), 5, tmp_path / "run", participants=1, progress=False)
    headless_rows = _rows(f"sqlite:///{tmp_path / 'run' / 'dyad.db'}")
    assert len(live_rows) == len(headless_rows) == 3
    for live_row, headless_row in zip(live_rows, headless_rows, strict=True):
        assert (live_row.index, live_row.phase) == (headless_row.index, headless_row.phase)
        assert sorted(live_row.data) == sorted(headless_row.data)
        assert live_row.data["phase_episode"] == headless_row.data["phase_episode"] == live_row.index
        assert live_row.data["exploration"] is headless_row.data["exploration"] is True
