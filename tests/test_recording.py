"""Session recording: what is written reads back (indexed readers), and a SIGKILL'd file is salvaged."""

from __future__ import annotations

import io
import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from PIL import Image

from sim.geometry import GeomSpec, Pose
from studies.recording import RecordingError, SessionReader, SessionRecorder, salvage
from studies.recording import channels as ch
from studies.recording.reader import proto_fields

REPO = Path(__file__).resolve().parents[1]
FRAMES = ("base", "hand", "can")
C45 = float(np.sqrt(0.5))
META = {"session_id": "s-001", "study": "handover", "participant_count": 2, "pilot": True}
GEOMS = [
    # Capsule turned 90 degrees about x: its axis (local z) points along world -y.
    GeomSpec("hand", "capsule", (0.02, 0.05), (0.0, 0.0, 0.1), (C45, C45, 0.0, 0.0), (0.8, 0.2, 0.2, 1.0)),
    GeomSpec("hand", "box", (0.1, 0.2, 0.3), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3, 0.5)),
    GeomSpec("can", "cylinder", (0.03, 0.06), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 1.0)),
    GeomSpec("world", "plane", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 1.0)),
]
JSON_PAYLOADS = {
    ch.TOPIC_JOINT_STATES: lambda i: {"robot": "arm", "names": ["j1", "j2"], "position": [0.1 * i, -0.2]},
    ch.TOPIC_HUMAN_INPUTS: lambda i: {
        "participant": "p1",
        "kind": "drag",
        "target": "can",
        "value": [i, 0, 0],
    },
    ch.TOPIC_LEARNER_DECISIONS: lambda i: {"learner": "bc", "decision": "ask_for_help", "confidence": 0.4},
    ch.TOPIC_STUDY_EVENTS: lambda i: {"event": "trial_start", "trial": i},
    ch.TOPIC_SESSION_METADATA: lambda i: {"ended": False, "note": f"update {i}"},
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """3 s at 30 Hz: transforms of 3 frames, one scene, 10 images, logs, JSON on every JSON channel.

    Returns (path, written) where written lists (topic, t, payload) for every message."""
    path = tmp_path_factory.mktemp("rec") / "session.mcap"
    rng = np.random.default_rng(0)
    written: list[tuple[str, float, object]] = [(ch.TOPIC_SESSION_METADATA, 0.0, None)]
    with SessionRecorder.open(path, META) as rec:
        rec.write_scene(0.0, GEOMS)
        written.append((ch.TOPIC_SCENE, 0.0, None))
        for i in range(90):
            t = _q(i / 30)
            quats = rng.normal(size=(3, 4))
            quats /= np.linalg.norm(quats, axis=1, keepdims=True)
            poses = [Pose(name, rng.normal(size=3), quats[k]) for k, name in enumerate(FRAMES)]
            rec.write_transforms(t, poses)
            written.append((ch.TOPIC_TF, t, poses))
            if i % 9 == 0:
                image = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
                rec.write_image(t, "wrist", image)
                written.append((ch.camera_topic("wrist"), t, image))
            if i % 3 == 0:
                rec.write_json(ch.TOPIC_JOINT_STATES, t, JSON_PAYLOADS[ch.TOPIC_JOINT_STATES](i))
                written.append((ch.TOPIC_JOINT_STATES, t, JSON_PAYLOADS[ch.TOPIC_JOINT_STATES](i)))
            if i % 30 == 15:
                rec.write_log(t, "info", f"tick {i}")
                written.append((ch.TOPIC_LOG, t, None))
                for topic in (ch.TOPIC_HUMAN_INPUTS, ch.TOPIC_LEARNER_DECISIONS, ch.TOPIC_STUDY_EVENTS):
                    rec.write_json(topic, t, JSON_PAYLOADS[topic](i))
                    written.append((topic, t, JSON_PAYLOADS[topic](i)))
        rec.write_json(ch.TOPIC_SESSION_METADATA, 3.0, JSON_PAYLOADS[ch.TOPIC_SESSION_METADATA](1))
        written.append((ch.TOPIC_SESSION_METADATA, 3.0, None))
    return path, written


def _q(t: float) -> float:
    """A time as it reads back: MCAP stores integer nanoseconds."""
    return round(t * 1e9) / 1e9


def _counts(written) -> dict[str, int]:
    counts: dict[str, int] = {}
    for topic, _, _ in written:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


EXPECTED_SCHEMAS = {
    ch.TOPIC_TF: ("foxglove.FrameTransforms", "protobuf", "protobuf"),
    ch.TOPIC_SCENE: ("foxglove.SceneUpdate", "protobuf", "protobuf"),
    "/camera/wrist/compressed": ("foxglove.CompressedImage", "protobuf", "protobuf"),
    ch.TOPIC_LOG: ("foxglove.Log", "protobuf", "protobuf"),
    ch.TOPIC_JOINT_STATES: ("dyad.JointStates", "jsonschema", "json"),
    ch.TOPIC_HUMAN_INPUTS: ("dyad.HumanInput", "jsonschema", "json"),
    ch.TOPIC_LEARNER_DECISIONS: ("dyad.LearnerDecision", "jsonschema", "json"),
    ch.TOPIC_STUDY_EVENTS: ("dyad.StudyEvent", "jsonschema", "json"),
    ch.TOPIC_SESSION_METADATA: ("dyad.SessionMetadata", "jsonschema", "json"),
}


def test_plain_mcap_reader_sees_exact_channels_schemas_counts_and_index(recording):
    path, written = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        found = {
            c.topic: (
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                c.message_encoding,
            )
            for c in summary.channels.values()
        }
        assert found == EXPECTED_SCHEMAS
        assert summary.chunk_indexes, "finished file must have a chunk index"
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        assert counts == _counts(written)
        assert {m.name: m.metadata for m in reader.iter_metadata()} == {
            "session": {
                "session_id": "s-001",
                "study": "handover",
                "participant_count": "2",
                "pilot": "true",
                "format_version": str(ch.RECORDING_FORMAT_VERSION),
            }
        }


def test_session_reader_counts_metadata_and_decoded_json(recording):
    path, written = recording
    with SessionReader(path) as rd:
        assert rd.topics() == _counts(written)
        assert rd.metadata() == {**META, "format_version": ch.RECORDING_FORMAT_VERSION}
        assert not rd.recovered
        assert rd.time_range() == (0.0, 3.0)
        got = [(m.topic, m.t, m.data) for m in rd.messages(topics=[ch.TOPIC_JOINT_STATES, ch.TOPIC_STUDY_EVENTS])]
    want = [(tp, t, p) for tp, t, p in written if tp in (ch.TOPIC_JOINT_STATES, ch.TOPIC_STUDY_EVENTS)]
    assert sorted(got, key=lambda m: (m[1], m[0])) == sorted(want, key=lambda m: (m[1], m[0]))


def test_time_range_returns_exactly_the_messages_in_range(recording):
    path, written = recording
    start, end = 1.0, 2.0  # both are exact message times: bounds are inclusive
    with SessionReader(path) as rd:
        got = sorted((m.topic, m.t) for m in rd.messages(start=start, end=end))
        tf_only = [m.t for m in rd.messages(topics=ch.TOPIC_TF, start=start)]
    assert got == sorted((tp, t) for tp, t, _ in written if start <= t <= end)
    assert tf_only == [t for tp, t, _ in written if tp == ch.TOPIC_TF and t >= start]


def test_poses_at_returns_latest_written_pose(recording):
    path, written = recording
    tfs = [(t, poses) for tp, t, poses in written if tp == ch.TOPIC_TF]
    with SessionReader(path) as rd:
        for query, (t_expected, poses) in [(0.0, tfs[0]), (1.0, tfs[30]), (1.01, tfs[30]), (99.0, tfs[-1])]:
            got = rd.poses_at(query)
            assert set(got) == set(FRAMES), t_expected
            for p in poses:
                np.testing.assert_allclose(got[p.name][0], p.pos, rtol=0, atol=1e-12)
                np.testing.assert_allclose(got[p.name][1], p.quat, rtol=0, atol=1e-12)


def test_images_decode_to_the_written_pixels(recording):
    path, written = recording
    images = [img for tp, _, img in written if tp == ch.camera_topic("wrist")]
    with SessionReader(path) as rd:
        got = [m.data for m in rd.messages(topics=[ch.camera_topic("wrist")])]
    with open(path, "rb") as f:
        schema = next(s for s in make_reader(f).get_summary().schemas.values() if s.name.endswith("Image"))
    assert len(got) == len(images) == 10
    field = _descriptor_fields(schema.data)["foxglove.CompressedImage"]
    for data, image in zip(got, images, strict=True):
        fields = dict(proto_fields(data))
        assert bytes(fields[field["format"]]) == b"png"
        np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(bytes(fields[field["data"]])))), image)


def _descriptor_fields(schema_data: bytes) -> dict[str, dict[str, int]]:
    """{message name: {field name: number}} from a protobuf FileDescriptorSet (the schema record)."""
    out: dict[str, dict[str, int]] = {}

    def message(buf, prefix):
        fields, name = {}, ""
        for f, v in proto_fields(buf):
            if f == 1:
                name = bytes(v).decode()
            elif f == 2:
                d = dict(proto_fields(v))
                fields[bytes(d[1]).decode()] = d[3]
        out[prefix + name] = fields

    for _, file in proto_fields(schema_data):
        parts = dict.fromkeys((1, 2), b"")
        msgs = []
        for f, v in proto_fields(file):
            if f == 2:
                parts[2] = bytes(v)
            elif f == 4:
                msgs.append(v)
        for m in msgs:
            message(m, parts[2].decode() + ".")
    return out


def test_scene_has_one_frame_locked_entity_per_body_with_primitives(recording):
    path, _ = recording
    with open(path, "rb") as f:
        schema, _, msg = next(make_reader(f).iter_messages(topics=[ch.TOPIC_SCENE]))
    d = _descriptor_fields(schema.data)
    su, ent, cube, sphere, pose, vec = (
        d[f"foxglove.{n}"]
        for n in ("SceneUpdate", "SceneEntity", "CubePrimitive", "SpherePrimitive", "Pose", "Vector3")
    )

    def xyz(buf):  # a Vector3 (proto3 leaves zeros out)
        v = dict(proto_fields(buf))
        return [v.get(vec[a], 0.0) for a in "xyz"]

    entities = {}
    for f, v in proto_fields(msg.data):
        if f == su["entities"]:
            e = list(proto_fields(v))
            ids = [bytes(x).decode() for k, x in e if k == ent["id"]]
            assert ids == [bytes(x).decode() for k, x in e if k == ent["frame_id"]]
            kinds = {k: [dict(proto_fields(x)) for j, x in e if j == ent[k]] for k in ("cubes", "spheres", "cylinders")}
            entities[ids[0]] = (kinds, dict(e).get(ent["frame_locked"]))
    assert set(entities) == {"hand", "can", "world"}
    assert all(locked == 1 for _, locked in entities.values())
    count = {body: {k: len(v) for k, v in kinds.items()} for body, (kinds, _) in entities.items()}
    assert count["hand"] == {"cubes": 1, "spheres": 2, "cylinders": 1}  # box + capsule
    assert count["can"] == {"cubes": 0, "spheres": 0, "cylinders": 1}
    assert count["world"] == {"cubes": 1, "spheres": 0, "cylinders": 0}  # plane as a thin cube
    hand = entities["hand"][0]
    assert xyz(hand["cubes"][0][cube["size"]]) == pytest.approx([0.2, 0.4, 0.6])  # 2 x half-extents
    ends = sorted(xyz(dict(proto_fields(s[sphere["pose"]]))[pose["position"]]) for s in hand["spheres"])
    assert ends == [pytest.approx([0, -0.05, 0.1]), pytest.approx([0, 0.05, 0.1])]  # capsule ends on -y, +y


def _validator():
    """A draft 2020-12 validator factory: jsonschema if installed, else jsonschema_rs, else None."""
    try:
        import jsonschema

        def make(schema):
            jsonschema.Draft202012Validator.check_schema(schema)
            return jsonschema.Draft202012Validator(schema).validate

        return make
    except ImportError:
        pass
    try:
        import jsonschema_rs

        def make(schema):
            assert jsonschema_rs.meta.is_valid(schema), "schema is not valid draft 2020-12"
            return jsonschema_rs.Draft202012Validator(schema).validate

        return make
    except ImportError:
        return None


def test_json_payloads_validate_against_their_stored_schema(recording):
    make = _validator()
    if make is None:
        pytest.skip("neither jsonschema nor jsonschema_rs is installed: payload validation not checked")
    path, _ = recording
    seen = set()
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                stored = json.loads(schema.data)
                assert stored == ch.JSON_CHANNELS[channel.topic][1]
                make(stored)(json.loads(msg.data))
                seen.add(channel.topic)
    assert seen == set(ch.JSON_CHANNELS)


def test_write_json_unknown_topic_names_valid_topics(tmp_path):
    with SessionRecorder.open(tmp_path / "x.mcap", {}) as rec:
        with pytest.raises(RecordingError) as err:
            rec.write_json("/joint_state", 0.0, {})
        for topic in ch.JSON_CHANNELS:
            assert topic in str(err.value)
        with pytest.raises(RecordingError):
            rec.write_transforms(-1.0, [])
        with pytest.raises(RecordingError):
            rec.write_image(0.0, "cam", np.zeros((4, 4, 3), dtype=np.float32))
        with pytest.raises(RecordingError):
            rec.write_json(ch.TOPIC_STUDY_EVENTS, 0.0, {"event": "x", "value": float("nan")})
    with pytest.raises(RecordingError):
        SessionRecorder.open(tmp_path / "x.mcap", {})  # never overwrite a recording silently


def test_two_open_recorders_do_not_share_channels(tmp_path):
    a = SessionRecorder.open(tmp_path / "a.mcap", {"session_id": "a"})
    b = SessionRecorder.open(tmp_path / "b.mcap", {"session_id": "b"})
    a.write_log(0.1, "info", "only in a")
    b.write_json(ch.TOPIC_STUDY_EVENTS, 0.1, {"event": "only in b"})
    a.close()
    b.close()
    with SessionReader(tmp_path / "a.mcap") as ra, SessionReader(tmp_path / "b.mcap") as rb:
        assert ra.topics() == {ch.TOPIC_SESSION_METADATA: 1, ch.TOPIC_LOG: 1}
        assert rb.topics() == {ch.TOPIC_SESSION_METADATA: 1, ch.TOPIC_STUDY_EVENTS: 1}
        assert ra.metadata()["session_id"] == "a" and rb.metadata()["session_id"] == "b"


def test_salvage_leaves_a_finished_file_untouched(recording):
    path, written = recording
    before = (path.read_bytes(), path.stat().st_mtime_ns)
    report = salvage(path)
    assert not report.was_truncated
    assert report.messages_recovered == len(written)
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from sim.geometry import Pose
    from studies.recording import SessionRecorder
    rec = SessionRecorder.open(sys.argv[1], {"session_id": "killed"})
    print("ready", flush=True)
    t0, i = time.monotonic(), 0
    while True:  # ~200 msg/s until killed; never closed
        t = time.monotonic() - t0
        rec.write_json("/study/events", t, {"event": "tick", "i": i, "wall_time": time.time()})
        rec.write_transforms(t, [Pose("hand", np.array([t, 0.0, 0.0]), np.array([1.0, 0, 0, 0]))])
        i += 2
        time.sleep(0.01)
    """
)


@pytest.mark.slow
def test_sigkilled_recording_is_salvaged_losing_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(2.5)
        killed_at = time.time()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
        child.stdout.close()

    with open(path, "rb") as f, pytest.raises((McapError, ValueError, struct.error)):
        list(make_reader(f).iter_messages())
    with pytest.raises(RecordingError):
        SessionReader(path)

    report = salvage(path)
    assert report.was_truncated and report.messages_recovered > 0

    with open(path, "rb") as f:  # the plain indexed reader accepts it now
        reader = make_reader(f)
        assert reader.get_summary().chunk_indexes
        assert {m.name: m.metadata for m in reader.iter_metadata()}["salvage"] == {"recovered": "true"}
    with SessionReader(path) as rd:
        assert rd.recovered
        assert rd.metadata()["session_id"] == "killed"
        assert sum(rd.topics().values()) == report.messages_recovered
        ticks = [m.data for m in rd.messages(topics=[ch.TOPIC_STUDY_EVENTS])]
        assert report.last_time == pytest.approx(rd.time_range()[1])
        last_tf = max(m.t for m in rd.messages(topics=[ch.TOPIC_TF]))
        assert rd.poses_at(report.last_time)["hand"][0][0] == pytest.approx(last_tf, abs=1e-6)
    newest = max(m["wall_time"] for m in ticks)
    assert killed_at - newest <= 1.2, f"lost {killed_at - newest:.2f} s of messages"
    assert [m["i"] for m in ticks] == list(range(0, 2 * len(ticks), 2)), "a gap before the torn tail"
    assert not salvage(path).was_truncated  # idempotent
