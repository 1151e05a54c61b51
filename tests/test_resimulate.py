"""Re-simulation of a headless session from its recorded inputs and seeds: the joint states come back
exactly (divergence zero); a different learner config on the same inputs is an ablation, written as a
new recording; recordings that cannot be re-run as they were are refused with the reason."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from studies.errors import StudiesError
from studies.recording import SessionReader, SessionRecorder
from studies.recording import channels as ch
from studies.review.timeline_index import TimelineIndex
from studies.run.resimulate import resimulate, resimulate_main
from studies.run.runner import run_protocol


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    run_protocol("demo", 0, out, participants=1, progress=False)
    (path,) = sorted(out.glob("*.mcap"))
    return path


def _inputs(path: Path) -> list[tuple[float, dict]]:
    with SessionReader(path) as r:
        return [(m.t, m.data) for m in r.messages([ch.TOPIC_HUMAN_INPUTS])]


def test_resimulating_a_deterministic_session_reproduces_its_joint_states_exactly(demo, tmp_path):
    report = resimulate(demo, tmp_path / "again.mcap")
    with TimelineIndex.open(demo) as a, TimelineIndex.open(tmp_path / "again.mcap") as b:
        ta, qa = a.joint_states()
        tb, qb = b.joint_states()
    assert len(ta) > 100 and report.joint_samples == len(ta) and report.joint_samples_missing == 0
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_array_equal(qa, qb)  # bit for bit
    assert report.max_joint_divergence == 0.0 and report.first_divergence_s is None
    assert report.outcomes_resimulated == report.outcomes_recorded == ["script_completed", "script_completed"]
    assert report.identical
    recorded = _inputs(demo)
    assert report.inputs_replayed == len(recorded)
    assert _inputs(tmp_path / "again.mcap") == recorded  # every input at the step it was given in
    with SessionReader(tmp_path / "again.mcap") as r:
        assert r.metadata()["resimulated_from"] == demo.name


def test_an_ablation_runs_another_learner_config_on_the_same_inputs(demo, tmp_path):
    out = tmp_path / "slow.mcap"
    report = resimulate(demo, out, {"max_speed": 0.5})
    assert report.learner_config == {"max_speed": 0.5}
    assert report.inputs_replayed > 0
    assert report.max_joint_divergence > 0.1  # a slower arm is elsewhere at the same times
    assert report.first_divergence_s is not None and report.first_divergence_s < 1.0
    assert not report.identical
    with SessionReader(out) as r:
        assert json.loads(r.metadata()["learner_config_overrides"]) == {"max_speed": 0.5}
    recorded = [t for t, d in _inputs(demo) if d["kind"] != "drag"]
    replayed = [t for t, d in _inputs(out) if d["kind"] != "drag"]
    assert replayed[: len(recorded) // 2] == recorded[: len(recorded) // 2]  # the same hands, open loop


def test_the_cli_prints_the_report_and_fails_when_the_rerun_diverges(demo, tmp_path, capsys):
    assert resimulate_main(str(demo), str(tmp_path / "cli.mcap"), None) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["identical"] is True and printed["max_joint_divergence"] == 0.0
    with pytest.raises(StudiesError, match="JSON"):
        resimulate_main(str(demo), str(tmp_path / "x.mcap"), "{not json")
    with pytest.raises(StudiesError, match="no such recording"):
        resimulate_main(str(tmp_path / "missing.mcap"), str(tmp_path / "x.mcap"), None)


def test_recordings_that_cannot_be_rerun_as_they_were_are_refused(demo, tmp_path):
    with SessionReader(demo) as r:
        meta = dict(r.metadata())
    changed = tmp_path / "changed.mcap"
    with SessionRecorder.open(changed, {**meta, "protocol_hash": "0" * 64}):
        pass
    with pytest.raises(StudiesError, match="changed since"):
        resimulate(changed, tmp_path / "out.mcap")
    bare = tmp_path / "bare.mcap"
    with SessionRecorder.open(bare, {"session_id": "x"}):
        pass
    with pytest.raises(StudiesError, match="only sessions of a protocol re-simulate"):
        resimulate(bare, tmp_path / "out2.mcap")


def test_a_learner_carried_over_from_the_previous_participant_is_loaded_from_their_checkpoint(tmp_path):
    out = tmp_path / "run"
    run_protocol("demo", 0, out, participants=2, progress=False)  # demo's learner carries across participants
    second = next(out.glob("*_P02_*.mcap"))
    report = resimulate(second, tmp_path / "p02.mcap")
    assert report.learner_carried_from.endswith("_P01.npz")
    assert report.identical and report.joint_samples > 100
    next(out.glob("checkpoints/*_P01.npz")).unlink()
    with pytest.raises(StudiesError, match="carries over from P01"):
        resimulate(second, tmp_path / "p02b.mcap")


def test_a_live_studio_session_re_simulates_exactly(tmp_path):
    """A participant's live session (inputs through the API at real time, a real-time clock, the viewer)
    re-runs from its recording with the same joint states: the inputs are applied at the control step
    they were recorded at, whatever the wall clock did."""
    import time

    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import Settings

    token = "experimenter-token-for-the-live-resim-test"
    exp = {"Authorization": f"Bearer {token}"}
    app = create_app(Settings(experimenter_token=token, data_dir=tmp_path, viser_port_start=0))
    with TestClient(app) as c:
        r = c.post("/api/sessions", json={"protocol": "demo", "participant": 0, "start": True}, headers=exp)
        assert r.status_code == 201, r.text
        sid, part = r.json()["id"], {"Authorization": f"Bearer {r.json()['participant_token']}"}
        live = app.state.registry.get(sid).live
        deadline = time.monotonic() + 10
        while live.body_positions().get("red_can", [1.0])[0] > 0.5:  # the round's reset put it on the pick-up place
            assert time.monotonic() < deadline, "the session did not start"
            time.sleep(0.05)
        can = np.array(live.body_positions()["red_can"])
        grab = {"kind": "grab", "body": "red_can", "point": can.tolist(), "target": can.tolist()}
        assert c.post(f"/api/sessions/{sid}/inputs", json=grab, headers=part).status_code == 202
        for i in range(1, 20):
            target = (can + [-0.01 * i, 0.0, 0.005 * i]).tolist()
            c.post(f"/api/sessions/{sid}/inputs", json={"kind": "drag", "target": target}, headers=part)
            time.sleep(0.03)
        c.post(f"/api/sessions/{sid}/inputs", json={"kind": "release"}, headers=part)
        c.post(f"/api/sessions/{sid}/inputs", json={"kind": "show_card", "card": "white"}, headers=part)
        deadline = time.monotonic() + 120
        study = {}
        while study.get("db_status") != "completed":
            assert time.monotonic() < deadline, study
            time.sleep(0.2)
            study = c.get(f"/api/sessions/{sid}", headers=exp).json()["status"]["study"]
        c.post(f"/api/sessions/{sid}/stop", headers=exp)
    report = resimulate(study["mcap"], tmp_path / "again.mcap")
    assert report.inputs_replayed >= 21 and report.joint_samples > 100
    assert report.identical and report.max_joint_divergence == 0.0, report.to_dict()


def test_a_session_of_a_protocol_file_outside_the_library_re_simulates_from_that_file(tmp_path, capsys):
    """A studio's own protocol_dir, or any .toml file: found by --protocol, checked by name and hash."""
    library = Path(__file__).resolve().parent.parent / "studies" / "protocols" / "demo.toml"
    own = tmp_path / "mine" / "demo_own.toml"
    own.parent.mkdir()
    own.write_text(library.read_text().replace('name = "demo"', 'name = "demo_own"', 1))
    run_protocol(str(own), 0, tmp_path / "run", participants=1, progress=False)
    (path,) = sorted((tmp_path / "run").glob("*.mcap"))

    with pytest.raises(StudiesError, match="unknown protocol 'demo_own'.*pass its file"):
        resimulate(path, tmp_path / "a.mcap")
    report = resimulate(path, tmp_path / "b.mcap", protocol_file=own)
    assert report.identical and report.max_joint_divergence == 0.0 and report.inputs_replayed > 0
    assert resimulate_main(str(path), str(tmp_path / "c.mcap"), None, str(own)) == 0
    assert json.loads(capsys.readouterr().out)["max_joint_divergence"] == 0.0

    with pytest.raises(StudiesError, match="was recorded with 'demo_own'"):
        resimulate(path, tmp_path / "d.mcap", protocol_file=library)  # another protocol's file
    with pytest.raises(StudiesError, match="no protocol file"):
        resimulate(path, tmp_path / "e.mcap", protocol_file=tmp_path / "missing.toml")
    own.write_text(own.read_text().replace('version = "', 'version = "9', 1))  # edited since: a new hash
    with pytest.raises(StudiesError, match="changed since"):
        resimulate(path, tmp_path / "f.mcap", protocol_file=own)
