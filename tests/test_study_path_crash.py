"""A studio killed with SIGKILL mid-session: on restart the torn recording is salvaged, its session marked
`recovered`, and the participant who comes back resumes from the last checkpoint (world and learner state)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import httpx
from browser_support import free_port
from study_path_helpers import (
    EXP,
    PROTOCOLS,
    TOKEN,
    assert_same_bodies,
    checkpoint_bodies,
    join_and_consent,
    play_round,
    studio,
    study_status,
    wait_for,
)

from studies.recording.reader import SessionReader
from studies.run.checkpoint import Checkpoint

STUDY = "study_path"
SERVER = textwrap.dedent(
    """
    import sys, uvicorn
    from server.app import create_app
    from server.serve import uvicorn_config
    from server.settings import Settings
    s = Settings(experimenter_token=sys.argv[1], data_dir=sys.argv[2], port=int(sys.argv[3]),
                 protocol_dir=sys.argv[4], viser_port_start=0, study_requests_per_minute=100000)
    uvicorn.Server(uvicorn_config(create_app(s), s, log_level="warning")).run()
    """
)


def test_after_a_crash_the_participant_resumes_from_the_last_checkpoint(tmp_path):
    port = free_port()
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    args = [sys.executable, "-c", SERVER, TOKEN, str(tmp_path), str(port), str(PROTOCOLS)]
    proc = subprocess.Popen(args, env=env, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=30) as client:
            wait_for(lambda: _up(client), 30, "the studio subprocess")
            join_and_consent(client, STUDY)
            cookie = client.cookies.get("dyad_study")
            viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
            sid, token = viewer.split("/")[2].split("?")[0], viewer.split("token=")[1]
            play_round(client, sid, token)
            play_round(client, sid, token)
            wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="round 3 to wait")
            st = client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]
            r = client.post(f"/api/sessions/{sid}/ready", params={"token": token})  # round 3 under way...
            assert r.json() == {"started": True}
            time.sleep(0.3)
        os.killpg(proc.pid, signal.SIGKILL)  # ...when the studio dies
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)

    study = st["study"]
    checkpoint = Checkpoint.load(tmp_path / "checkpoints" / f"{study['study']}_P01_s{study['db_session']}.npz")
    assert checkpoint.cursor == 2 and checkpoint.learner == {"episodes_run": 2}  # from the end of round 2
    with studio(tmp_path, 8990) as client:
        client.cookies.set("dyad_study", cookie, path=f"/study/{STUDY}")
        r = client.get(f"/study/{STUDY}/session", follow_redirects=False)
        assert r.status_code == 303
        sid2 = r.headers["location"].split("/")[2].split("?")[0]
        now = wait_for(lambda: (s := study_status(client, sid2))["study"]["waiting_for_participant"] and s, what="it")
        assert now["study"]["episode"] == 3 and now["study"]["learner_state"].startswith("resumed at episode 3")
        live = client.app.state.registry.get(sid2).live
        # the world of the checkpoint: every body where it has it, as the session's host shows them
        assert_same_bodies(live.body_positions(), checkpoint_bodies(checkpoint, PROTOCOLS / f"{STUDY}.toml"))
        db = client.app.state.registry.records.db
        crashed = db.get_session(study["db_session"])
        assert crashed.status == "recovered"
        assert [e.index for e in db.episodes_of(crashed.id)] == [0, 1]  # round 3 never ended: not in the database
        with SessionReader(crashed.mcap_path) as rec:  # salvaged: the indexed reader opens it
            assert rec.topics()["/study/events"] >= 4  # the starts and ends of rounds 1 and 2, at least
        client.post(f"/api/sessions/{sid2}/stop", headers=EXP)


def _up(client: httpx.Client) -> bool:
    try:
        return client.get("/api/health").status_code == 200
    except httpx.TransportError:
        return False
