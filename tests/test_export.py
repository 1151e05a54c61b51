"""`dyad export` (issue 20, item 1): a headless pick_and_place run and a live kinesthetic teaching session,
exported as a LeRobot v3.0 dataset, BIDS tables and Parquet per channel, read back and checked against
the recordings they came from.

Both sessions run tests/protocols/export_teach.toml (pick_and_place's first two rounds: a demonstration
by the hand, a taught reproduction with the card): headless through `dyad run`'s `run_protocol`, live as a
`StudyLiveSession` on a fast clock with the simulated teacher's inputs put through the session's real
input queue. The LeRobot dataset is also loaded with LeRobot's own `LeRobotDataset` where the `lerobot`
package is installed (it is not a dependency: see docs/export.md).
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image
from waiting import wait_for

from server.cli import main
from server.live.study_session import StudyLiveSession
from studies.export import FORMATS, export
from studies.export.frames import decode_image
from studies.participants.profiles import make_participant
from studies.protocols.schedule import compile_schedule
from studies.recording.reader import SessionReader, decode_frame_transforms
from studies.run.clock import FastClock
from studies.run.runner import resolve_protocol, run_protocol, world_config_for
from studies.run.seeding import participant_rng
from studies.run.study_records import StudyPlan, StudyRecords

PROTOCOL = Path(__file__).parent / "protocols" / "export_teach.toml"
SEED = 1
LEROBOT_INDEX = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
                 "task_index": "int64"}  # fmt: skip
ARROW = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}


def _live(folder: Path) -> None:
    protocol = resolve_protocol(str(PROTOCOL))
    ps = compile_schedule(protocol, SEED).participants[0]
    records = StudyRecords(folder, f"sqlite:///{folder / 'dyad.db'}")
    control_dt = world_config_for(protocol).control_dt
    teacher = make_participant("kinesthetic_teacher", ps.code, participant_rng(SEED, ps.index), control_dt)
    live = StudyLiveSession(
        StudyPlan(protocol, SEED, ps), records, name="teaching", viewer_port=0, finished_linger=0.0,
        clock=FastClock(), feed=teacher,
    )  # fmt: skip
    try:
        live.open()
        live.start()
        wait_for(lambda: live.outcome is not None, what="the live teaching session to run its rounds")
        wait_for(lambda: live.state == "stopped", what="the live session's thread to end")
    finally:
        live.stop()
        records.close()
    assert live.outcome == "completed", live.status()


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("export")
    run_protocol(str(PROTOCOL), SEED, tmp / "headless", progress=False)
    _live(tmp / "live")
    return {"headless": tmp / "headless", "live": tmp / "live"}


@pytest.fixture(scope="module")
def exported(sources, tmp_path_factory) -> dict[tuple[str, str], Path]:
    out = tmp_path_factory.mktemp("exported")
    done = {}
    for name, folder in sources.items():
        for fmt in FORMATS:
            export(folder, fmt, out / name / fmt)
            done[(name, fmt)] = out / name / fmt
    return done


def _recording(folder: Path) -> Path:
    [mcap] = sorted(folder.rglob("*.mcap"))
    return mcap


def _joint_states(folder: Path) -> list[tuple[float, dict]]:
    with SessionReader(_recording(folder)) as rd:
        return [(m.t, m.data) for m in rd.messages("/joint_states")]


SESSIONS = pytest.mark.parametrize("name", ["headless", "live"])


@SESSIONS
def test_lerobot_dataset_has_the_v3_layout_with_its_dtypes_and_one_frame_per_joint_state(name, sources, exported):
    root = exported[(name, "lerobot")]
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 50
    protocol = resolve_protocol(str(PROTOCOL))
    assert info["dyad"] == {"protocol": protocol.name, "protocol_hash": protocol.hash}
    for required in ("observation.state", "action", "next.reward", "next.done", *LEROBOT_INDEX):
        assert required in info["features"], required
    for key, dtype in LEROBOT_INDEX.items():
        assert info["features"][key]["dtype"] == dtype and info["features"][key]["shape"] == [1]
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert data.schema.metadata[b"dyad.protocol_hash"] == protocol.hash.encode()
    for key, ft in info["features"].items():
        if ft["dtype"] == "video":
            continue
        field = data.schema.field(key)
        if ft["shape"] == [1]:
            assert field.type == ARROW[ft["dtype"]], key
        else:
            assert field.type == pa.list_(ARROW[ft["dtype"]], ft["shape"][0]), key
            assert len(ft["names"]) == ft["shape"][0]
    assert set(data.column_names) == {k for k, ft in info["features"].items() if ft["dtype"] != "video"}
    recorded = _joint_states(sources[name])
    assert data.num_rows == info["total_frames"] == len(recorded)
    assert info["features"]["observation.state"]["names"] == recorded[0][1]["names"]
    state = np.array(data["observation.state"].to_pylist())
    np.testing.assert_array_equal(state, np.array([d["position"] for _, d in recorded], dtype=np.float32))
    assert data["index"].to_pylist() == list(range(data.num_rows))
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert len(episodes) == info["total_episodes"] == 2
    assert sum(e["length"] for e in episodes) == data.num_rows
    rows = data.to_pylist()
    for e in episodes:
        frames = rows[e["dataset_from_index"] : e["dataset_to_index"]]
        assert {r["episode_index"] for r in frames} == {e["episode_index"]}
        assert [r["frame_index"] for r in frames] == list(range(e["length"]))
        assert [r["next.done"] for r in frames] == [False] * (e["length"] - 1) + [True]
        # the action is the servos' targets recorded with the next frame (the episode's last: its own)
        lo, hi = e["dataset_from_index"], e["dataset_to_index"]
        targets = [d["command"] for _, d in recorded[lo + 1 : hi]]
        targets.append(recorded[hi - 1][1]["command"])
        np.testing.assert_array_equal(np.array([r["action"] for r in frames]), np.array(targets, dtype=np.float32))
    # the learner's command is not its effect: away from teach mode the targets lead the arm ...
    pairs = [(a, b) for a, b in zip(rows, rows[1:], strict=False) if a["episode_index"] == b["episode_index"]]
    gap = [np.abs(np.subtract(a["action"], b["observation.state"])).max() for a, b in pairs]
    held = [a["human.intervention"] and b["human.intervention"] for a, b in pairs]
    assert max(g for g, h in zip(gap, held, strict=True) if not h) > 1e-3
    # ... while the arm the person holds has its targets where their hand moved it: the next state, to
    # within the physics step of 2 ms between the targets' update and the state's record
    taught = [g for g, h in zip(gap, held, strict=True) if h]
    assert taught and np.median(taught) < 5e-3, np.median(taught)
    tasks = pq.read_table(root / "meta/tasks.parquet")
    assert tasks["task_index"].to_pylist() == list(range(info["total_tasks"]))
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    assert [e["tasks"] for e in episodes] == [[t] for t in tasks["task"].to_pylist()]
    # the teacher moved the arm by hand (an intervention) and showed the card (the human reward)
    assert any(r["human.intervention"] for r in rows) and any(r["next.reward"] == 1.0 for r in rows)
    stats = json.loads((root / "meta/stats.json").read_text())
    assert set(stats) == set(info["features"])
    assert len(stats["observation.state"]["mean"]) == len(recorded[0][1]["names"])
    assert stats["index"]["count"] == [data.num_rows]


@SESSIONS
def test_lerobot_videos_decode_with_one_frame_per_row_showing_the_recorded_camera(name, sources, exported):
    root = exported[(name, "lerobot")]
    info = json.loads((root / "meta/info.json").read_text())
    videos = [k for k, ft in info["features"].items() if ft["dtype"] == "video"]
    with SessionReader(_recording(sources[name])) as rd:
        cameras = [t for t in rd.topics() if t.startswith("/camera/")]
        last_image = decode_image(list(rd.messages(cameras[0]))[-1].data) if cameras else None
    assert len(videos) == len(cameras) >= 1
    key = videos[0]
    path = root / info["video_path"].format(video_key=key, chunk_index=0, file_index=0)
    with av.open(str(path)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == info["total_frames"]
    assert frames[0].shape == tuple(info["features"][key]["shape"])
    # lossy, but the last frame is the last recorded image
    assert np.abs(frames[-1].astype(int) - last_image.astype(int)).mean() < 8


@SESSIONS
def test_bids_tables_have_the_required_columns_and_every_episode(name, exported):
    root = exported[(name, "bids")]
    description = json.loads((root / "dataset_description.json").read_text())
    assert {"Name", "BIDSVersion"} <= set(description) and description["ProtocolName"] == "export_teach"
    people = [line.split("\t") for line in (root / "participants.tsv").read_text().splitlines()]
    assert people[0][:3] == ["participant_id", "group", "condition"] and len(people) == 2
    assert set(json.loads((root / "participants.json").read_text())) == set(people[0])
    sub = people[1][0]  # P01 headless; the live session is the experimenter's pilot of slot P01
    assert sub.startswith("sub-P01") and sub[4:].isalnum()
    beh = root / sub / "beh"
    events = [line.split("\t") for line in (beh / f"{sub}_task-exportteach_events.tsv").read_text().splitlines()]
    assert events[0][:3] == ["onset", "duration", "trial_type"]
    onsets = [float(r[0]) for r in events[1:]]
    assert onsets == sorted(onsets) and all(float(r[1]) >= 0 for r in events[1:])
    kinds = {r[2] for r in events[1:]}
    assert {"episode", "outcome", "grab", "card", "press"} <= kinds
    assert any(r[2] == "grab" and r[6] == "true" for r in events[1:])  # the wrist taken: kinesthetic teaching
    sidecar = json.loads((beh / f"{sub}_task-exportteach_events.json").read_text())
    assert kinds <= set(sidecar["trial_type"]["Levels"])
    episodes = (beh / f"{sub}_task-exportteach_beh.tsv").read_text().splitlines()
    assert episodes[0].split("\t")[:2] == ["episode", "phase"] and len(episodes) == 1 + 2


@SESSIONS
def test_parquet_tables_hold_every_message_of_their_channel(name, sources, exported):
    root = exported[(name, "parquet")]
    with SessionReader(_recording(sources[name])) as rd:
        topics = rd.topics()
        by_topic: dict[str, list] = {}
        for m in rd.messages():
            by_topic.setdefault(m.topic, []).append(m)
    tables = {p.stem: pq.read_table(p) for p in root.glob("*.parquet")}
    assert {"joint_states", "human_inputs", "learner_decisions", "study_events", "tf"} <= set(tables)
    for t in tables.values():
        assert t.column_names[:3] == ["session", "t", "log_time_ns"]
    joints = tables["joint_states"].to_pylist()
    assert len(joints) == topics["/joint_states"]
    assert [(r["t"], r["position"], r["velocity"], r["command"]) for r in joints] == [
        (m.t, m.data["position"], m.data["velocity"], m.data["command"]) for m in by_topic["/joint_states"]
    ]
    for table, topic in (("human_inputs", "/human_inputs"), ("learner_decisions", "/learner/decisions"),
                         ("study_events", "/study/events"), ("session_metadata", "/session/metadata")):  # fmt: skip
        rows = tables[table].to_pylist()
        assert [(r["t"], json.loads(r["data"])) for r in rows] == [(m.t, m.data) for m in by_topic[topic]], table
    tf = tables["tf"].to_pylist()
    expected = [(m.t, c, *p, *q) for m in by_topic["/tf"] for _, c, p, q in decode_frame_transforms(m.data)]
    assert [(r["t"], r["child"], r["x"], r["y"], r["z"], r["qw"], r["qx"], r["qy"], r["qz"]) for r in tf] == expected
    for topic in topics:
        if topic.startswith("/camera/"):
            images = tables["camera_" + topic.split("/")[2]]
            assert images.num_rows == topics[topic]
            first = decode_image(by_topic[topic][0].data)
            np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(images["data"][0].as_py()))), first)


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_an_export_gives_the_same_bytes_again(fmt, sources, exported, tmp_path):
    export(sources["headless"], fmt, tmp_path / fmt)
    assert _digests(tmp_path / fmt) == _digests(exported[("headless", fmt)])


def test_cli_exports_and_refuses_a_bad_source_or_out_in_one_line_writing_nothing(sources, tmp_path, capsys):
    assert main(["export", str(sources["headless"]), "--format", "bids", "--out", str(tmp_path / "ok")]) == 0
    assert (tmp_path / "ok" / "participants.tsv").is_file()
    capsys.readouterr()
    for argv in (
        ["export", str(tmp_path / "missing"), "--format", "bids", "--out", str(tmp_path / "a")],
        ["export", str(tmp_path), "--format", "parquet", "--out", str(tmp_path / "b")],  # no dyad.db below
        ["export", str(sources["headless"]), "--format", "lerobot", "--out", str(tmp_path / "ok")],  # not empty
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("dyad export: ") and err.count("\n") == 1, err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    with pytest.raises(SystemExit) as exit_:
        main(["export", str(sources["headless"]), "--format", "csv", "--out", str(tmp_path / "c")])
    assert exit_.value.code == 2 and not (tmp_path / "c").exists()
    assert "lerobot, bids, parquet" in capsys.readouterr().err.replace("'", "")


def test_the_command_line_offers_every_export_format():
    from server.cli import EXPORT_FORMATS

    assert tuple(FORMATS) == EXPORT_FORMATS


def test_the_lerobot_package_loads_the_dataset_where_it_is_installed(exported):
    """The documented extra check: `pip install lerobot`, then this test runs instead of skipping."""
    datasets = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    root = exported[("live", "lerobot")]
    ds = datasets.LeRobotDataset("dyad/export_teach", root=root)
    info = json.loads((root / "meta/info.json").read_text())
    assert len(ds) == info["total_frames"]
    assert tuple(ds[0]["observation.state"].shape) == (len(info["features"]["observation.state"]["names"]),)
