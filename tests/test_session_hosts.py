"""Session hosts (issue 16 items 1 and 2): each live session in its own process; kill -9 of one host fails
that session alone within a second, the others keep real time, and the participant's reload resumes it in
a new host from its last checkpoint, its recording salvaged."""

from __future__ import annotations

import os
import pickle
import signal
import time

import pytest
from study_path_helpers import EXP, join_and_consent, play_round, studio, study_status, wait_for

from server.hosts.messages import Control, HostSpec
from server.live.registry import SessionRegistry
from server.viewer.scene_description import CAMERAS
from studies.recording.reader import SessionReader

STUDY = "study_path"
CONTROL_DT = 0.01  # [s] the worlds' control step


def _free_play(client, with_token: bool = False):
    r = client.post("/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP)
    assert r.status_code == 201, r.text
    return (r.json()["id"], r.json()["participant_token"]) if with_token else r.json()["id"]


def _status(client, sid: str) -> dict:
    return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]


def test_sessions_created_through_the_app_run_in_their_own_processes(tmp_path):
    with studio(tmp_path, 0, session_hosts="process") as client:
        (a, token), b = _free_play(client, with_token=True), _free_play(client)
        pids = {sid: _status(client, sid)["host"]["pid"] for sid in (a, b)}
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
        for sid in (a, b):  # stepping in its host, its state pushed to the app
            wait_for(lambda sid=sid: _status(client, sid)["steps"] > 50, what=f"session {sid} to step")
            entry = client.app.state.registry.get(sid)
            assert entry.live.viewer_port and entry.live.viewer_key  # reached through the relay with its key
        inputs, person = f"/api/sessions/{a}/inputs", {"Authorization": f"Bearer {token}"}
        assert client.post(inputs, json={"kind": "show_card", "colour": "white"}, headers=person).status_code == 202
        wait_for(lambda: _status(client, a)["card_shown"], 5.0, "the card, shown in the host's world")
        live = client.app.state.registry.get(a).live  # what a test reads of a LiveSession, from the host
        assert live.viewer.scene.camera == CAMERAS["katana"] and live.viewer.client_count == 0
        assert live.world.config.control_dt == CONTROL_DT and live.world.robot == "katana" and len(live.inputs) == 0
        # the host's camera shows the card once a frame rendered after it comes back (a busy machine: later)
        white = lambda o: o is not None and o.images and (o.images["pickup_camera"].min(axis=2) > 200).mean() > 0.3  # noqa: E731
        seen = wait_for(lambda: white(o := live.last_observation) and o, what="an observation showing the card")
        assert seen.images["pickup_camera"].ndim == 3
        grab = {"kind": "grab", "body": "katana_link5", "point": [3.0, 0.0, 0.5], "target": [3.0, 0.0, 0.5]}
        r = client.post(inputs, json=grab, headers=person)  # refused in the app, by the host's rules and poses
        assert r.status_code == 422 and "katana_link5" in r.text, r.text
        r = client.post(f"/api/sessions/{a}/pause", headers=EXP)  # controls answer at once, as in-process
        assert r.status_code == 200 and r.json()["status"]["state"] == "paused"
        assert client.post(f"/api/sessions/{a}/start", headers=EXP).json()["status"]["state"] == "running"
        r = client.post(f"/api/sessions/{a}/ready", headers=EXP)  # free play has no rounds to start
        assert r.status_code == 409 and "not paced" in r.json()["detail"], r.text
        r = client.post(f"/api/sessions/{b}/stop", headers=EXP)
        assert r.json()["status"]["state"] == "stopped"
        assert client.post(f"/api/sessions/{b}/pause", headers=EXP).status_code == 409
    assert not any(_alive(pid) for pid in pids.values())  # the app's shutdown ended every host


def test_kill_9_of_a_host_fails_that_session_alone_and_the_reload_resumes_it(tmp_path):
    with studio(tmp_path, 0, session_hosts="process") as client:
        other = _free_play(client)
        join_and_consent(client, STUDY)
        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token = viewer.split("/")[2].split("?")[0], viewer.split("token=")[1]
        play_round(client, sid, token)  # round 1 ends: a checkpoint at episode 2
        wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="round 2 to wait")
        # the other's late steps (> 5 ms behind) in a second of its time before the kill: what this machine's
        # load makes late anyway, for the second after the kill to be judged against
        base0 = _status(client, other)
        wait_for(lambda: _status(client, other)["sim_time"] >= base0["sim_time"] + 1.0, 5.0, "1 s before the kill")
        late_anyway = _status(client, other)["late_steps"] - base0["late_steps"]
        crashed = study_status(client, sid)["study"]
        pid = _status(client, sid)["host"]["pid"]
        assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": True}
        before = _status(client, other)  # and round 2 (under a second) is killed before it ends, however busy

        os.kill(pid, signal.SIGKILL)
        killed_at = time.monotonic()
        # Reported within a second on this machine (benchmarks/bench_hosts.py: 28-148 ms); a test waits up
        # to 3 s, as two busy loops beside the suite delay the watcher thread's wake-up.
        failed = wait_for(lambda: (s := _status(client, sid))["state"] == "failed" and s, 3.0, "the killed session")
        assert time.monotonic() - killed_at < 3.0 and f"pid {pid}" in failed["error"]
        assert _status(client, other)["host"]["snapshot_age_s"] < 0.5  # the other's status is fresh
        assert failed["host"]["exitcode"] == -signal.SIGKILL

        t0, sim0 = time.monotonic(), _status(client, other)["sim_time"]
        wait_for(lambda: _status(client, other)["sim_time"] >= sim0 + 1.0, 5.0, "1 s of the other session")
        wall = time.monotonic() - t0
        after = _status(client, other)
        assert after["state"] == "running" and 0.8 < wall < 1.5, wall  # real time, at the snapshots' 20 Hz
        # no more than the load makes late anyway (a second's count varies: threefold and 10 steps of slack)
        assert after["late_steps"] - before["late_steps"] <= 3 * late_anyway + 10, (late_anyway, before, after)

        db = client.app.state.registry.records.db
        row = wait_for(lambda: (r := db.get_session(crashed["db_session"])).status == "recovered" and r, 5.0, "salvage")
        assert [e.index for e in db.episodes_of(row.id)] == [0]  # round 2 never ended
        with SessionReader(row.mcap_path) as rec:  # salvaged: the indexed reader opens it
            assert rec.topics()["/study/events"] >= 2  # the start and end of round 1, at least

        r = client.get(f"/study/{STUDY}/session", follow_redirects=False)  # the participant's reload
        assert r.status_code == 303, r.text
        sid2 = r.headers["location"].split("/")[2].split("?")[0]
        assert sid2 != sid
        now = wait_for(lambda: (s := study_status(client, sid2))["study"]["waiting_for_participant"] and s, what="it")
        assert now["study"]["episode"] == 2 and now["study"]["learner_state"].startswith("resumed at episode 2")
        assert now["host"]["pid"] not in (pid, os.getpid())
        assert _status(client, other)["state"] == "running"


def test_a_participants_two_requests_at_once_open_one_session_beside_another_participants(tmp_path):
    """Sessions open outside the study path's lock (a host takes a second or two to start): two requests of
    one participant at once still share one session, and another participant's opens beside them."""
    from concurrent.futures import ThreadPoolExecutor

    from fastapi.testclient import TestClient

    with studio(tmp_path, 0, session_hosts="process") as first:
        second = TestClient(first.app)
        study = "study_groups"  # twelve slots, learners not shared: two people at once
        join_and_consent(first, study)
        join_and_consent(second, study, pid="6a0b1d2f3c4e5f6071829304")
        with ThreadPoolExecutor(3) as pool:
            asks = [pool.submit(c.post, f"/study/{study}/session") for c in (first, first, second)]
            viewers = [f.result().json()["viewer"] for f in asks]
        assert viewers[0] == viewers[1] and viewers[2] != viewers[0]
        registry = first.app.state.registry
        assert len(registry.list()) == 2 and all(e.live.state == "running" for e in registry.list())


def test_an_experimenters_sessions_of_one_protocol_opened_at_once_are_pilots_of_one_study(tmp_path):
    """Each host writes its session's rows from its own process: three experimenter sessions of one protocol
    asked for at once all open, as three pilots with codes of their own, in one study row."""
    from concurrent.futures import ThreadPoolExecutor

    from sqlalchemy import text

    from studies.storage.database import open_database

    with studio(tmp_path, 0, session_hosts="process") as client:
        body = {"protocol": "study_groups", "start": False}
        with ThreadPoolExecutor(3) as pool:
            answers = list(pool.map(lambda _: client.post("/api/sessions", json=body, headers=EXP), range(3)))
        assert [r.status_code for r in answers] == [201] * 3, [r.text for r in answers]
        db = open_database(client.app.state.settings.database_url)
        try:
            with db.engine.connect() as conn:
                assert conn.execute(text("SELECT count(*) FROM studies")).scalar() == 1
                codes = [c for (c,) in conn.execute(text("SELECT code FROM participants WHERE role = 'pilot'"))]
        finally:
            db.close()
        assert len(codes) == 3 == len(set(codes)), codes
        for r in answers:
            client.post(f"/api/sessions/{r.json()['id']}/stop", headers=EXP)


APP_ALONE = """
import sys, uvicorn
from server.app import create_app
from server.serve import uvicorn_config
from server.settings import Settings
s = Settings(experimenter_token=sys.argv[1], data_dir=sys.argv[2], port=int(sys.argv[3]), protocol_dir=sys.argv[4],
             viser_port_start=0, session_hosts="process")
uvicorn.Server(uvicorn_config(create_app(s), s, log_level="warning")).run()
"""


def test_a_host_whose_app_dies_closes_its_recording_and_exits(tmp_path):
    """kill -9 of the app alone (not its hosts): each host sees its pipe end, stops its session as a stop
    does (the recording finished, the row aborted) and exits; no host outlives its app."""
    import subprocess
    import sys

    import httpx
    from browser_support import free_port
    from study_path_helpers import PROTOCOLS, TOKEN

    from studies.storage.database import open_database

    port = free_port()
    args = [sys.executable, "-c", APP_ALONE, TOKEN, str(tmp_path), str(port), str(PROTOCOLS)]
    app = subprocess.Popen(args, env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
            wait_for(lambda: _up(client), 30, "the studio subprocess")
            r = client.post("/api/sessions", json={"protocol": STUDY, "paced": True, "start": True}, headers=EXP)
            assert r.status_code == 201, r.text
            sid = r.json()["id"]
            wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="the first round")
            status = _status(client, sid)
        app.kill()
        app.wait(10)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    wait_for(lambda: not _alive(status["host"]["pid"]), 15, "the host to exit after its app")
    db = open_database(f"sqlite:///{tmp_path / 'dyad.db'}")
    row = db.get_session(status["study"]["db_session"])
    assert row.status == "aborted"  # stopped by its host, not left running for a restart to salvage
    with SessionReader(row.mcap_path) as rec:  # finished: the indexed reader opens it as it is
        assert rec.topics()


def _up(client) -> bool:
    import httpx

    try:
        return client.get("/api/health").status_code == 200
    except httpx.TransportError:
        return False


def test_a_host_spec_is_picklable_and_checked(tmp_path):
    registry = SessionRegistry(protocol_dir=os.path.join(os.path.dirname(__file__), "protocols"))
    plan = registry.plan(STUDY, None, 0, paced=True)
    spec = HostSpec("s1", "study", plan.protocol.scenario, plan.seed, plan=plan, data_dir=str(tmp_path),
                    database_url=f"sqlite:///{tmp_path}/dyad.db")  # fmt: skip
    assert pickle.loads(pickle.dumps(spec)) == spec  # what a spawned (or remote) host receives
    with pytest.raises(ValueError, match="needs a plan"):
        HostSpec("s2", "study", "katana_pick_place", 0)
    with pytest.raises(ValueError, match="controls: "):
        Control(1, "explode")
    with pytest.raises(ValueError, match="session_hosts='thread'"):
        SessionRegistry(session_hosts="process", learner_factory=object)


def _alive(pid: int) -> bool:
    """The process runs (an exited one not yet reaped, a zombie, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
