"""The dashboard's export downloads: a study's finished sessions as `dyad export` writes them, one zip per
format, read back from the archive; an unknown study or format, or a study with nothing finished, is a 4xx."""

from __future__ import annotations

import io
import json
import tempfile
import time
import zipfile
from pathlib import Path

import pyarrow.parquet as pq
from study_path_helpers import EXP, join_and_consent, live_of, play_round, studio, wait_for

from studies.export import FORMATS

STUDY = "study_path"


def _zip(response) -> zipfile.ZipFile:
    assert response.status_code == 200, response.text[:300]
    assert response.headers["content-type"] == "application/zip"
    return zipfile.ZipFile(io.BytesIO(response.content))


def test_each_export_format_downloads_as_a_zip_of_the_studys_sessions(tmp_path):
    with studio(tmp_path, 8940) as client:
        join_and_consent(client, STUDY)
        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token, live = live_of(client, viewer)
        (study,) = client.get("/api/studies", headers=EXP).json()
        url = f"/api/studies/{study['id']}/export"

        r = client.get(f"{url}/bids", headers=EXP)  # the session runs: nothing finished yet
        assert r.status_code == 409 and "no finished session" in r.json()["detail"]

        play_round(client, sid, token)
        client.post(f"/api/sessions/{sid}/stop", headers=EXP)
        wait_for(lambda: not live.alive, what="the session to end")

        archives, started = {}, time.time() - 1
        for fmt in FORMATS:
            r = client.get(f"{url}/{fmt}", headers=EXP)
            assert r.headers["content-disposition"] == f'attachment; filename="study{study["id"]}_{fmt}.zip"'
            archives[fmt] = _zip(r)

        lerobot = archives["lerobot"]
        info = json.loads(lerobot.read("meta/info.json"))
        assert info["codebase_version"] == "v3.0" and info["total_episodes"] >= 1
        data = pq.read_table(io.BytesIO(lerobot.read("data/chunk-000/file-000.parquet")))
        assert data.num_rows == info["total_frames"] > 0
        assert {"observation.state", "action", "episode_index", "timestamp"} <= set(data.column_names)

        bids = archives["bids"]
        participants = bids.read("participants.tsv").decode().splitlines()
        assert participants[0].split("\t")[0] == "participant_id" and participants[1].startswith("sub-P01")
        (events,) = [n for n in bids.namelist() if n.endswith("_events.tsv")]
        assert events == "sub-P01/beh/sub-P01_task-studypath_events.tsv"  # BIDS labels are alphanumeric
        header, *rows = bids.read(events).decode().splitlines()
        assert header.split("\t")[:3] == ["onset", "duration", "trial_type"] and rows

        parquet = archives["parquet"]
        joints = pq.read_table(io.BytesIO(parquet.read("joint_states.parquet")))
        assert joints.num_rows > 0 and "session" in joints.column_names
        left = list(Path(tempfile.gettempdir()).glob(f"dyad-export-{study['id']}-*"))
        assert not [p for p in left if p.stat().st_mtime >= started], left  # each export's folder is gone


def test_export_downloads_refuse_what_they_cannot_serve_with_a_4xx(tmp_path):
    with studio(tmp_path, 8945) as client:
        join_and_consent(client, STUDY)  # a study row, with no session yet
        (study,) = client.get("/api/studies", headers=EXP).json()
        url = f"/api/studies/{study['id']}/export"
        assert client.get(f"{url}/bids").status_code == 401  # the experimenter's token, as every /api route
        r = client.get(f"{url}/parquet", headers=EXP)
        assert r.status_code == 409 and "no finished session" in r.json()["detail"]
        r = client.get("/api/studies/999/export/bids", headers=EXP)
        assert r.status_code == 404 and "no study 999" in r.json()["detail"]
        r = client.get(f"{url}/csv", headers=EXP)
        assert r.status_code == 422 and all(f in r.text for f in FORMATS)  # the formats it offers
