"""Session hosts as Ray actors (issue 17 item 2) on a real two-node Ray cluster on this machine: a live study
session placed on the second node, driven through the app's relay (the can dragged up in its 3D view); the node
killed: the session is reported failed within seconds, its recording salvaged, and the participant's reload
resumes it on the head node from its checkpoint. Bad Ray settings fail at start-up in one line."""

from __future__ import annotations

import time

import msgspec
import pytest
from study_path_helpers import EXP, PROTOCOLS, join_and_consent, studio, study_status, wait_for

from studies.recording.reader import SessionReader

STUDY = "ray_hosts"  # the study path's protocol with rounds of ~5.5 s (its own: 0.7 s), long enough to drive
VISER = "viser-v1.1.1"  # the subprotocol viser's client offers
# Ray notices a node gone by its health checks (by default after ~15 s): a test cluster checks often.
FAST_HEALTH = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 200, "health_check_failure_threshold": 3}


def _protocols(folder) -> str:
    text = (PROTOCOLS / "study_path.toml").read_text()
    text = text.replace('name = "study_path"', f'name = "{STUDY}"').replace("linger = 0.3", "linger = 5.0")
    assert f'name = "{STUDY}"' in text and "linger = 5.0" in text
    folder.mkdir()
    (folder / f"{STUDY}.toml").write_text(text)
    return str(folder)


def _status(client, sid: str) -> dict:
    return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]


def _session_of(viewer: str) -> tuple[str, str]:
    return viewer.split("/")[2].split("?")[0], viewer.split("token=")[1]


def _can_drag_target() -> tuple[str, int]:
    """The scene node and instance the viewer lets a participant drag the can by (the same for the same
    scenario: a viewer of this process's own world, closed again)."""
    from server.viewer.scene_description import describe
    from server.viewer.scene_viewer import SceneViewer
    from sim.world import World, WorldConfig

    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 5)
    viewer = SceneViewer(describe(world), lambda event: None, port=0)
    try:
        return viewer.drag_targets["red_can"]
    finally:
        viewer.close()
        world.close()


def _drag(node: tuple[str, int], phase: str, start, end) -> bytes:
    """A browser's viser drag message of `node` from `start` to `end` [m]."""
    return msgspec.msgpack.encode(
        {
            "type": "SceneNodeDragMessage", "phase": phase, "name": node[0], "instance_index": node[1],
            "start_position": [float(v) for v in start], "start_screen_pos": [0.5, 0.5],
            "end_position": [float(v) for v in end], "end_screen_pos": [0.5, 0.5], "button": "left",
            "modifier": None, "owner": "",
        }
    )  # fmt: skip


def _lift_the_can(ws, live, handle) -> list[float] | None:
    """Drag the can up by 0.15 m in the 3D view, from where the latest status has it; where it was, once it
    rose (None: not within a second, as when the host had not yet begun the round and refused the drag)."""
    can = [float(v) for v in live.body_positions()["red_can"]]
    ws.send_bytes(_drag(handle, "start", can, can))
    ws.send_bytes(_drag(handle, "update", can, [can[0], can[1], can[2] + 0.15]))
    try:
        wait_for(lambda: live.body_positions()["red_can"][2] > can[2] + 0.05, 1.0, "the can to rise")
    except AssertionError:
        ws.send_bytes(_drag(handle, "end", can, can))
        return None
    return can


CAMERA = msgspec.msgpack.encode(  # as a browser sends first: viser's client events need its camera
    {
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.2, -1.43, 1.61],
        "image_height": 650, "image_width": 1000, "fov": 0.9, "near": 0.01, "far": 100.0,
        "look_at": [0.44, 0.2, 0.86], "up_direction": [0.0, 0.0, 1.0],
    }
)  # fmt: skip


@pytest.mark.timeout(900)  # a hang guard: 26 s quiet, 100 s beside two busy loops
def test_a_session_on_the_second_node_killed_with_it_resumes_on_the_head_from_its_checkpoint(tmp_path):
    from ray.cluster_utils import Cluster

    head_args = {"num_cpus": 1, "include_dashboard": False, "_system_config": FAST_HEALTH}
    cluster = Cluster(initialize_head=True, head_node_args=head_args)
    try:
        head_id = cluster.head_node.node_id
        second = cluster.add_node(num_cpus=1, resources={"second_node": 1})
        cluster.wait_for_nodes()
        protocols = _protocols(tmp_path / "protocols")
        handle = _can_drag_target()
        with studio(tmp_path, 0, session_hosts="ray", ray_address=cluster.address, protocol_dir=protocols) as client:
            registry = client.app.state.registry
            registry.ray_options = {"resources": {"second_node": 0.01}}  # this participant's host: on the second node
            join_and_consent(client, STUDY)
            opened = client.post(f"/study/{STUDY}/session")
            assert opened.status_code == 200, opened.text  # e.g. the host not up within its opening time
            sid, token = _session_of(opened.json()["viewer"])
            registry.ray_options = {}
            host = _status(client, sid)["host"]
            assert host["kind"] == "ray" and host["node_id"] == second.node_id != head_id
            assert registry.get(sid).live.viewer_host == host["node_ip"]  # the viewer reached at its node's IP

            wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="round 1 to wait")
            assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": True}
            wait_for(lambda: not study_status(client, sid)["study"]["waiting_for_participant"], what="round 1")
            live = registry.get(sid).live
            with client.websocket_connect(f"/s/{sid}/ws?token={token}", subprotocols=[VISER]) as ws:
                assert len(ws.receive_bytes()) > 0  # the relay reached the node's viewer with its key: the scene
                ws.send_bytes(CAMERA)
                can = wait_for(lambda: _lift_the_can(ws, live, handle), 10, "the can lifted through the relay")
                assert _status(client, sid)["holding"] == "red_can"
                ws.send_bytes(_drag(handle, "end", can, [can[0], can[1], can[2] + 0.15]))
            # a 5.5 s round: slower than real time on a loaded machine, with Ray's nodes beside it
            wait_for(lambda: study_status(client, sid)["study"]["results"], 90, "round 1 to end")  # checkpoint
            wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="round 2 to wait")
            assert client.post(f"/api/sessions/{sid}/ready", params={"token": token}).json() == {"started": True}
            wait_for(lambda: not study_status(client, sid)["study"]["waiting_for_participant"], what="round 2")
            crashed = study_status(client, sid)["study"]

            cluster.remove_node(second, allow_graceful=False)  # the node dies with the session's host
            killed_at = time.monotonic()
            failed = wait_for(lambda: (s := _status(client, sid))["state"] == "failed" and s, 10, "the lost session")
            assert (noticed := time.monotonic() - killed_at) < 5.0, noticed
            assert second.node_id[:12] in failed["error"] and "was lost" in failed["error"], failed["error"]

            db = registry.records.db
            row_id = crashed["db_session"]
            row = wait_for(lambda: (r := db.get_session(row_id)).status == "recovered" and r, 10, "the salvage")
            assert [e.index for e in db.episodes_of(row.id)] == [0]  # round 2 never ended
            with SessionReader(row.mcap_path) as rec:  # salvaged where the node wrote it: the indexed reader opens it
                assert rec.topics()["/study/events"] >= 2  # the start and end of round 1, at least

            r = client.get(f"/study/{STUDY}/session", follow_redirects=False)  # the participant's reload
            assert r.status_code == 303, r.text
            sid2, _ = _session_of(r.headers["location"])
            assert sid2 != sid
            now = wait_for(lambda: (s := study_status(client, sid2))["study"]["waiting_for_participant"] and s)
            assert now["study"]["episode"] == 2 and now["study"]["learner_state"].startswith("resumed at episode 2")
            assert now["host"]["kind"] == "ray" and now["host"]["node_id"] == head_id  # on the node that is left
    finally:
        cluster.shutdown()


def test_ray_hosts_with_no_cluster_at_the_address_fail_at_start_in_one_line(tmp_path):
    from server.hosts.ray_host import RayEngineError

    with (
        pytest.raises(RayEngineError, match="no Ray head answers there"),
        studio(tmp_path, 0, session_hosts="ray", ray_address="127.0.0.1:1"),
    ):
        pass


@pytest.mark.parametrize(
    "args, said",
    [
        (
            ["--engine", "ray", "--address", "127.0.0.1:1"],
            "dyad serve: --address 127.0.0.1:1: no Ray head answers there",
        ),
        (["--engine", "ray", "--address", "nowhere"], "dyad serve: --address must be HOST:PORT of a Ray head"),
        (["--address", "127.0.0.1:6379"], "dyad serve: --address: only with --engine ray"),
    ],
)
def test_dyad_serve_with_a_bad_ray_address_says_so_in_one_line(args, said, tmp_path, capsys):
    from server.cli import main

    data = tmp_path / "data"
    assert main(["serve", "--port", "0", "--data", str(data), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(said) and err.count("\n") == 1, err
    assert not data.exists()  # nothing written
