"""Helpers of the study-path tests: a studio on the test protocols, a participant walking the path."""

from __future__ import annotations

import re
from pathlib import Path

from fastapi.testclient import TestClient
from waiting import wait_for  # noqa: F401 (used here and re-exported)

from server.app import create_app
from server.settings import Settings

PROTOCOLS = Path(__file__).resolve().parent / "protocols"
TOKEN = "experimenter-token-for-the-study-path-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}
PID = "5f9a0c1e2b3d4e5f60718293"  # a Prolific id has 24 hex digits


def settings(data: Path, port: int, **more) -> Settings:
    options = dict(experimenter_token=TOKEN, data_dir=data, protocol_dir=PROTOCOLS, viser_port_start=port)
    options.setdefault("study_requests_per_minute", 100_000)
    options.update(more)
    return Settings(**options)


def studio(data: Path, port: int, **more) -> TestClient:
    return TestClient(create_app(settings(data, port, **more)))


def consent_fields(page: str) -> dict:
    """The consent version and text hash a consent page shows (what the browser posts back)."""
    version = re.search(r"version: (\"[^\"]*\"), text_hash: \"([0-9a-f]{64})\"", page)
    assert version, "no consent version and hash in the page"
    return {"version": version.group(1).strip('"'), "text_hash": version.group(2)}


def next_pid(client: TestClient, study: str) -> str:
    """The Prolific id of the next person to join `study` on this client: PID for the first, then PID-2,
    PID-3... (one id is one participant: the studio refuses a second consent for an id enrolled)."""
    joined = client.__dict__.setdefault("_dyad_people", {})
    joined[study] = joined.get(study, 0) + 1
    return PID if joined[study] == 1 else f"{PID}-{joined[study]}"


def join_and_consent(client: TestClient, study: str, pid: str | None = "", **ids) -> dict:
    """A new person joins `study` by its link and consents; `pid` "" (the default) gives them their own
    Prolific id (`next_pid`), None none."""
    pid = next_pid(client, study) if pid == "" else pid
    params = {"PROLIFIC_PID": pid, **ids} if pid else dict(ids)
    page = client.get(f"/study/{study}/join", params=params)
    assert page.status_code == 200, page.text
    body = {"accept": True, **consent_fields(page.text), **({"PROLIFIC_PID": pid} if pid else {}), **ids}
    r = client.post(f"/study/{study}/consent", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def live_of(client: TestClient, viewer_path: str):
    sid = viewer_path.split("/")[2].split("?")[0]
    return sid, viewer_path.split("token=")[1], client.app.state.registry.get(sid).live


def study_status(client: TestClient, sid: str) -> dict:
    return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]


def play_round(client: TestClient, sid: str, token: str) -> int:
    """Start the waiting round as the participant does, and wait for it to end; the results so far."""
    wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="the round to wait")
    done = len(study_status(client, sid)["study"]["results"])
    r = client.post(f"/api/sessions/{sid}/ready", params={"token": token})
    assert r.status_code == 200 and r.json() == {"started": True}, r.text
    wait_for(lambda: len(study_status(client, sid)["study"]["results"]) > done, what="the round to end")
    return done + 1


def checkpoint_bodies(checkpoint, protocol_path: Path) -> dict[str, list[float]]:
    """Every body's world position [m] in the world `checkpoint` saved, restored in a World of the
    protocol's [world]: what a participant resuming from it sees (its session host publishes the same)."""
    from sim.world import World
    from studies.protocols.protocol import load_protocol
    from studies.run.runner import world_config_for

    world = World(world_config_for(load_protocol(protocol_path)))
    try:
        world.set_state(checkpoint.world)
        return {p.name: [float(v) for v in p.pos] for p in world.poses()}
    finally:
        world.close()


def assert_same_bodies(seen: dict[str, list[float]], saved: dict[str, list[float]]) -> None:
    """Every body of `saved` where it is in `seen` (the published poses), to 1e-9 m."""
    import numpy as np

    assert seen.keys() == saved.keys(), sorted(set(seen) ^ set(saved))
    for name, pos in saved.items():
        np.testing.assert_allclose(seen[name], pos, atol=1e-9, err_msg=name)
