"""Erasure that holds: a Prolific participant joins the real studio (`serve`, its log in a file), runs the
study, comes back from another browser by their ids, withdraws; then no byte of any file under the data
folder (dyad.db, its WAL and shared-memory file included) and no line of the server's log holds their
Prolific ids, their completion code or any of their tokens. While their data is there it is 0600 in
0700 folders; what they are shown names no path on the studio's disk."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import httpx
from browser_support import free_port
from study_path_helpers import (
    EXP,
    PROTOCOLS,
    TOKEN,
    consent_fields,
    join_and_consent,
    play_round,
    studio,
    study_status,
    wait_for,
)
from websockets.sync.client import connect

STUDY = "study_path"
IDS = {  # distinctive, so that a stray copy anywhere is found
    "PROLIFIC_PID": "ZZPID7f3a9c1e5b2d4f60a8c3e1",
    "STUDY_ID": "ZZSTUDY4b1e8d2c6a9f0e3d7b5a",
    "SESSION_ID": "ZZSESS9d2c4e6f8a1b3c5d7e9f",
}
SERVER = textwrap.dedent(
    """
    import sys
    from server.serve import serve
    from server.settings import Settings
    s = Settings(experimenter_token=sys.argv[1], data_dir=sys.argv[2], port=int(sys.argv[3]),
                 protocol_dir=sys.argv[4], viser_port_start=0, study_requests_per_minute=100000)
    serve(s, demo_protocol=None)
    """
)


def test_a_withdrawn_participant_leaves_no_byte_in_the_data_folder_or_the_log(tmp_path):
    data, log = tmp_path / "data", tmp_path / "server.log"
    port = free_port()
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    env.pop("DYAD_EXPERIMENTER_TOKEN", None)
    with open(log, "wb") as out:
        args = [sys.executable, "-c", SERVER, TOKEN, str(data), str(port), str(PROTOCOLS)]
        proc = subprocess.Popen(args, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    secrets: dict[str, str] = dict(IDS)
    shown: list[str] = []  # every text the participant's browser was given
    try:
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=30) as client:
            wait_for(lambda: _up(client, proc), 60, "the studio to answer")
            page = client.get(f"/study/{STUDY}/join", params=IDS)
            assert page.status_code == 200, page.text
            r = client.post(f"/study/{STUDY}/consent", json={"accept": True, **consent_fields(page.text), **IDS})
            assert r.status_code == 201, r.text
            secrets["cookie"] = client.cookies.get("dyad_study")
            viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
            sid, token = viewer.split("/")[2].split("?")[0], viewer.split("token=")[1]
            secrets["viewer token"] = token
            shown.append(client.get(viewer).text)  # the viewer page, its token in the query string
            play_round(client, sid, token)
            own = client.get(f"/api/sessions/{sid}", params={"token": token})  # the participant's own status
            assert own.status_code == 200
            shown.append(own.text)
            study = own.json()["status"]["study"]
            assert study["mcap"] == f"{study['study']}_P01_s{study['db_session']}.mcap"  # a name, not a path
            # The same request again with the token percent-encoded into other parameters, as a link may be:
            client.get("/api/health", params={"next": f"/s/{sid}?token={token}", "x": f"token%3D{token}"})
            client.get(f"/api/sessions/{sid}", headers={"Authorization": f"Bearer {token}"})
            with connect(f"ws://127.0.0.1:{port}/s/{sid}/ws?token={token}", subprotocols=["viser-v1.1.1"]) as ws:
                assert ws.recv(timeout=30)  # the relay passes the scene through: uvicorn logged the handshake
            for _ in range(2):
                play_round(client, sid, token)
            wait_for(lambda: study_status(client, sid)["state"] == "finished", what="the session's end")
            progress = wait_for(lambda: (p := client.get(f"/study/{STUDY}/status").json())["completion_code"] and p)
            secrets["completion code"] = progress["completion_code"]
            shown.append(client.get(f"/study/{STUDY}/complete").text)
            report = client.get("/api/studies/1/report", headers=EXP)  # a built report, with their episodes
            assert report.status_code == 200 and "P01" in report.text
            for download in ("/api/studies/1/report.zip", "/api/studies/1/export/bids"):  # pseudonymous: P01 only
                files = _unzipped(client.get(download, headers=EXP))
                assert b"P01" in b"".join(files.values()), download
                assert not [v for v in IDS.values() if v.encode() in b"".join(files.values())], download

            files = [p for p in data.rglob("*") if p.is_file()]
            names = {p.relative_to(data).parts[0] for p in files}
            assert {"dyad.db", "dyad.db-wal", "recordings", "checkpoints", "reports"} <= names, names
            assert _modes(data) == ({0o700}, {0o600}), "folders 0700 and files 0600"
            assert all(v.encode() in _all_bytes(data) for v in IDS.values())  # there, before the withdrawal

        with httpx.Client(base_url=base, timeout=30) as again:  # another browser: back by their Prolific ids
            r = again.get(f"/study/{STUDY}/join", params=IDS, follow_redirects=False)
            assert r.status_code == 303, r.text
            secrets["second cookie"] = again.cookies.get("dyad_study")
            r = again.post(f"/study/{STUDY}/withdraw", json={"confirm": True})
            assert r.status_code == 200 and r.json()["withdrawn"], r.text
            shown.append(r.text)
            shown.append(again.get(r.json()["next"]).text)
            left = _holding(data, secrets)
            assert not left, f"still in the data folder after the withdrawal: {left}"
            assert (data / "dyad.db-wal").stat().st_size == 0  # checkpointed and truncated
            assert not (data / "reports" / "study1").exists()
            error = again.get("/api/studies/1/report", headers=EXP)  # nothing left to report
            assert error.status_code == 422 and "no finished episode" in error.text
            shown.append(error.text)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)  # a graceful stop: the database closed, the log flushed
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)

    text = log.read_text()
    assert f"GET /study/{STUDY}/join?… HTTP/1.1" in text  # the access log was written, its query strings cut
    assert f'"WebSocket /s/{sid}/ws?…" [accepted]' in text  # and uvicorn's websocket lines
    assert "withdrawn" in text  # and the studio's own lines
    leaks = {what: line for line in text.splitlines() for what, v in {**secrets, "experimenter token": TOKEN}.items()
             if v in line}  # fmt: skip
    assert not leaks, f"in the server's log: {leaks}"
    left = _holding(data, secrets)
    assert not left, f"in the data folder after the studio stopped: {left}"
    assert not [t for t in shown if str(tmp_path) in t], "an absolute path was shown to the participant"


def test_an_experimenters_delete_erases_as_a_withdrawal_does(tmp_path):
    """DELETE /api/studies/{id}/participants/{p} from the dashboard: the same erasure, the WAL emptied."""
    ids = {k: v.replace("ZZ", "YY") for k, v in IDS.items()}
    with studio(tmp_path, 8990) as client:
        join_and_consent(client, STUDY, pid=ids["PROLIFIC_PID"], STUDY_ID=ids["STUDY_ID"], SESSION_ID=ids["SESSION_ID"])
        (person,) = client.get("/api/studies/1/participants", headers=EXP).json()
        assert person["prolific_pid"] == ids["PROLIFIC_PID"]  # the experimenter sees it, until the delete
        assert all(v.encode() in _all_bytes(tmp_path) for v in ids.values())
        r = client.delete(f"/api/studies/1/participants/{person['id']}", headers=EXP)
        assert r.status_code == 200, r.text
        assert not _holding(tmp_path, ids) and (tmp_path / "dyad.db-wal").stat().st_size == 0


def _up(client: httpx.Client, proc: subprocess.Popen) -> bool:
    assert proc.poll() is None, f"the studio exited with {proc.returncode}"
    try:
        return client.get("/api/health").status_code == 200
    except httpx.TransportError:
        return False


def _unzipped(response: httpx.Response) -> dict[str, bytes]:
    assert response.status_code == 200, response.text
    with zipfile.ZipFile(io.BytesIO(response.content)) as z:
        return {name: z.read(name) for name in z.namelist()}


def _all_bytes(folder: Path) -> bytes:
    return b"".join(p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file())


def _holding(folder: Path, secrets: dict[str, str]) -> dict[str, list[str]]:
    """`grep -a` for each secret over every byte of every file under the folder: what is found, where."""
    found: dict[str, list[str]] = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            raw = p.read_bytes()
            for what, value in secrets.items():
                if value.encode() in raw:
                    found.setdefault(what, []).append(str(p.relative_to(folder)))
    return found


def _modes(folder: Path) -> tuple[set[int], set[int]]:
    """The permission bits of the folder and every folder under it, and of every file."""
    paths = [folder, *folder.rglob("*")]
    return {p.stat().st_mode & 0o777 for p in paths if p.is_dir()}, {
        p.stat().st_mode & 0o777 for p in paths if p.is_file()
    }
