"""Seed sweeps (`dyad run PROTOCOL --seeds A-B`): each seed's summary, rows and recordings equal the same
seed run alone, on local processes and on a real two-node Ray cluster started here (one node removed
mid-sweep included); a rerun skips finished seeds and redoes interrupted ones; bad input is one line."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from server.cli import main
from studies.recording.reader import SessionReader
from studies.recording.salvage import is_finished
from studies.run.runner import run_protocol
from studies.run.sweep import parse_seeds, run_sweep
from studies.run.sweep_claims import CLAIM_CHECKS, claim_check, count_claims
from studies.storage.database import open_database
from studies.storage.models import Episode, Participant, StudySession

PROTOCOL = str(Path(__file__).parent / "protocols" / "sweep_demo.toml")  # 3 participants, 3 episodes
DEADLINE_S = 120.0


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def recorded(db_file: Path, folder: Path) -> list[tuple]:
    """The completed sessions of the last study recorded in `folder` (a retried seed's last run): participant,
    seed, episode rows, a digest of the recorded joint states."""
    db = open_database(f"sqlite:///{db_file}")
    out = []
    try:
        with Session(db.engine) as s:
            rows = s.execute(
                select(StudySession, Participant.code, Participant.study_id)
                .join(Participant, Participant.id == StudySession.participant_id)
                .where(StudySession.status == "completed")
                .order_by(StudySession.id)
            ).all()
            rows = [r for r in rows if Path(r[0].mcap_path).parent == folder.resolve()]
            last = max((r[2] for r in rows), default=None)
            for srow, code, study in rows:
                if study != last:
                    continue
                eps = s.scalars(select(Episode).where(Episode.session_id == srow.id).order_by(Episode.index))
                episodes = [(e.index, e.phase, e.outcome, e.reward, e.success, e.ended_at_sim, e.data) for e in eps]
                digest = hashlib.sha256()
                with SessionReader(Path(srow.mcap_path)) as r:
                    for m in r.messages(["/joint_states"]):
                        digest.update(repr((m.t, m.data["position"])).encode())
                out.append((code, srow.seed, episodes, digest.hexdigest()))
    finally:
        db.close()
    return out


@pytest.fixture(scope="module")
def solo(tmp_path_factory):
    """Seeds 0-3, each run alone in its own folder with its own database."""
    root = tmp_path_factory.mktemp("solo")
    runs = {}
    for seed in range(4):
        folder = root / f"s{seed}"
        summary = run_protocol(PROTOCOL, seed, folder, progress=False)
        runs[seed] = (summary, recorded(folder / "dyad.db", folder), (folder / "summary.json").read_bytes())
    return runs


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    return out, run_sweep(PROTOCOL, [0, 1], out, engine="local", jobs=2, progress=False)


def assert_equals_solo(out: Path, seeds: list[int], solo) -> None:
    with contextlib.closing(sqlite3.connect(out / "dyad.db")) as con:  # many writers, one intact database
        assert con.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    for seed in seeds:
        summary, rows, text = solo[seed]
        assert (out / f"seed-{seed}" / "summary.json").read_bytes() == text  # byte for byte
        assert _summary(out / f"seed-{seed}") == summary
        mine = recorded(out / "dyad.db", out / f"seed-{seed}")
        assert [r[0] for r in mine] == ["P01", "P02", "P03"]
        assert mine == rows  # the same episodes and the same recorded motion, seed for seed


def test_local_sweep_equals_each_seed_alone(local_sweep, solo):
    out, sweep = local_sweep
    assert not (out / "seed-0" / "dyad.db").exists()  # one database for the sweep
    assert_equals_solo(out, [0, 1], solo)
    assert solo[0][1] != solo[1][1]  # the seeds differ (where the can stands), so equality means something
    assert [(s["seed"], s["status"]) for s in sweep["seeds"]] == [(0, "ran"), (1, "ran")]
    assert json.loads((out / "sweep.json").read_text()) == sweep
    assert sweep["seeds"][0]["key_results"]["test.success_rate"] == 1.0
    assert sweep["claims"] is None  # no seed paper's protocol


def test_rerun_skips_finished_seeds_and_redoes_an_interrupted_one(local_sweep, solo, tmp_path):
    out, _ = local_sweep
    before = {p: p.stat().st_mtime_ns for p in (out / "seed-0").rglob("*")}
    # seed 1 interrupted: its last session left running, its recording cut mid-file, no summary.json
    folder = out / "seed-1"
    (folder / "summary.json").unlink()
    db = open_database(f"sqlite:///{out / 'dyad.db'}")
    try:
        with Session(db.engine) as s, s.begin():
            last = s.scalars(
                select(StudySession).where(StudySession.mcap_path.like(f"{folder.resolve()}/%"))
                .order_by(StudySession.id.desc())
            ).first()  # fmt: skip
            last_id, cut = last.id, Path(last.mcap_path)
            s.execute(update(StudySession).where(StudySession.id == last_id).values(status="running", ended_at=None))
        # and a session of another seed's folder running now: never salvaged by this sweep
        other = db.add_participant(db.create_study("other", "sweep_demo", "h", "1").id, "P01", "training").id
        busy = db.create_session(other, 9, "h")
        db.update_session_status(busy.id, "running", mcap_path=str((out / "seed-9" / "x.mcap").resolve()))
    finally:
        db.close()
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    assert not is_finished(cut)

    sweep = run_sweep(PROTOCOL, [0, 1], out, engine="local", jobs=2, progress=False)
    assert [(s["seed"], s["status"]) for s in sweep["seeds"]] == [(0, "skipped"), (1, "ran")]
    assert {p: p.stat().st_mtime_ns for p in (out / "seed-0").rglob("*")} == before  # seed 0 untouched
    assert _summary(folder) == solo[1][0]
    db = open_database(f"sqlite:///{out / 'dyad.db'}")
    try:
        assert db.get_session(last_id).status == "recovered" and is_finished(cut)  # salvaged, then run again
        assert db.get_session(busy.id).status == "running"  # another folder's session: left alone
    finally:
        db.close()
    assert len(list(folder.glob("*.mcap"))) == 6  # the first run's three (one salvaged) and the new run's
    assert recorded(out / "dyad.db", folder) == solo[1][1]


@pytest.mark.timeout(900)  # a hang guard: 69 s quiet, past 300 s beside two busy loops (three Ray nodes on two cores)
def test_ray_sweep_on_two_nodes_equals_local_runs_and_survives_a_node_removed(solo, tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        head_id = cluster.head_node.node_id
        second = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = tmp_path / "ray"
        sweep = run_sweep(PROTOCOL, [0, 1, 2, 3], out, engine="ray", address=cluster.address, progress=False)
        assert [s["status"] for s in sweep["seeds"]] == ["ran"] * 4
        assert {s["node"] for s in sweep["seeds"]} == {head_id, second.node_id}  # both nodes ran seeds
        assert_equals_solo(out, [0, 1, 2, 3], solo)  # recordings shipped back, rows pointed at them

        # the second node replaced by a fresh one, removed while it runs a seed: the seed is retried on the head
        cluster.remove_node(second)
        third = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out2 = tmp_path / "ray-removed"
        removed = threading.Event()
        threading.Thread(target=_remove_mid_sweep, args=(cluster, third, out2, removed), daemon=True).start()
        sweep = run_sweep(PROTOCOL, [0, 1, 2, 3], out2, engine="ray", address=cluster.address, progress=False)
        assert removed.is_set()
        assert [s["status"] for s in sweep["seeds"]] == ["ran"] * 4
        assert_equals_solo(out2, [0, 1, 2, 3], solo)
        db = open_database(f"sqlite:///{out2 / 'dyad.db'}")
        try:
            salvaged = db.sessions_with_status("recovered")  # what the removed node's attempt had recorded
        finally:
            db.close()
        assert salvaged and all(Path(r.mcap_path).parent.parent == out2.resolve() for r in salvaged)
        assert all(is_finished(Path(r.mcap_path)) for r in salvaged)
        retried = {int(Path(r.mcap_path).parent.name.removeprefix("seed-")) for r in salvaged}
        assert {s["node"] for s in sweep["seeds"] if s["seed"] in retried} == {head_id}
    finally:
        cluster.shutdown()


def _remove_mid_sweep(cluster, node, out: Path, removed: threading.Event) -> None:
    """Once a seed has come back and two sessions are recording at once (one on each node), remove `node`."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        if list(out.glob("seed-*/summary.json")):
            # SQLite's own connection: open_database here would open and close the file beside the driver's
            with contextlib.closing(sqlite3.connect(out / "dyad.db")) as con:
                running = con.execute("SELECT mcap_path FROM sessions WHERE status = 'running'").fetchall()
            if len(running) == 2 and all(Path(path).is_file() for (path,) in running):  # recordings begun
                cluster.remove_node(node)
                removed.set()
                return
        time.sleep(0.02)


def test_claims_are_counted_by_the_results_scripts_checks():
    from studies.results.declarative import check

    good = {
        "stage1_greedy_policy": ["SEARCH-TRACK", "REACH", "GRASP"], "stage1_episodes_to_policy": 8,
        "stage2_boundary_x_m": 0.61, "reach_limit_m": 0.6, "stage2_mean_reward_before_p5": 0.2,
        "stage2_mean_reward_after_p5": 0.5, "stage3_mean_reward": 0.7,
    }  # fmt: skip
    late = {**good, "stage1_episodes_to_policy": 30, "stage3_mean_reward": 0.4}
    counts = count_claims("declarative", [(1, good), (2, late), (3, {})])
    assert set(counts["by_claim"]) == set(check(good))
    for name, entry in counts["by_claim"].items():
        expected = [1] + ([2] if check(late)[name] else [])
        assert entry["holds_on_seeds"] == expected and entry["holds_on"] == len(expected) and entry["seeds"] == 3
    assert counts["unreadable_seeds"] == [3]
    gaze = count_claims("gaze", [(0, {"greedy_policy": ["ST(human)", "ST(obj)"], "test_success_rate": 0.9,
                                      "test_success_ci95": [0.7, 0.97]})])  # fmt: skip
    assert all(e["holds_on"] == 1 for e in gaze["by_claim"].values()) and len(gaze["by_claim"]) == 2
    pp = {"reproduction_accuracy": 1.0, "post_reversal_accuracy": 0.8, "reversal_rewards_to_switch": 2,
          "states_near_pickup": 9, "states_between_boxes": 3}  # fmt: skip
    held = {k: e["holds_on"] for k, e in count_claims("pick_and_place", [(0, pp)])["by_claim"].items()}
    assert held == {"reproduction_accuracy ≥ 0.9": 1, "post_reversal_accuracy ≥ 0.9": 0,
                    "reversal_rewards_to_switch ≤ 3": 1, "states_near_pickup > states_between_boxes": 1}  # fmt: skip
    assert count_claims("demo", [(0, {})]) is None


@pytest.mark.parametrize("protocol", sorted(CLAIM_CHECKS))
def test_every_claim_check_is_a_results_scripts_function_of_a_protocol_with_key_results(protocol):
    from studies.protocols.protocol import list_protocols
    from studies.results.summary import KEY_RESULTS

    check = claim_check(protocol)
    assert protocol in list_protocols() and protocol in KEY_RESULTS
    assert check.__module__ == CLAIM_CHECKS[protocol].split(":")[0] and check.__module__.startswith("studies.results.")
    empty = count_claims(protocol, [(0, {})])  # a summary without the results: counted, never a crash
    assert empty["unreadable_seeds"] == [0] or all(e["holds_on"] == 0 for e in empty["by_claim"].values())


def test_the_results_scripts_seed_runs_use_the_pool_and_leave_a_failed_run_out(solo, tmp_path, capsys):
    from studies.run.seed_runs import run_seeds

    runs = [(PROTOCOL, 1, tmp_path / "a"), (PROTOCOL, 0, tmp_path / "b"), ("no_such_protocol", 0, tmp_path / "c")]
    walls = run_seeds(runs, jobs=2)
    assert set(walls) == {tmp_path / "a", tmp_path / "b"} and all(w > 0 for w in walls.values())
    assert _summary(tmp_path / "a") == solo[1][0] and _summary(tmp_path / "b") == solo[0][0]
    assert recorded(tmp_path / "a" / "dyad.db", tmp_path / "a") == solo[1][1]  # each folder its own database
    assert "unknown protocol 'no_such_protocol'" in capsys.readouterr().err


def test_seed_lists():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("0,3,5-7,3") == [0, 3, 5, 6, 7]


@pytest.mark.parametrize(
    "args, says",
    [
        (["--seeds", "5-2"], "--seeds 5-2: a range A-B needs A <= B"),
        (["--seeds", "x"], "--seeds takes seeds >= 0"),
        (["--seed", "1", "--seeds", "1-2"], "not allowed with argument --seed"),
        (["--seeds", "1-2", "--engine", "foo"], "invalid choice: 'foo'"),
        (["--seeds", "1-2", "--engine", "ray", "--address", "127.0.0.1:1"], "no Ray head answers there"),
        (["--seed", "1", "--engine", "ray"], "--engine: only with --seeds"),
        (["--seeds", "1", "--database", "sqlite://"], "in-memory SQLite database cannot be shared"),
        (["--seeds", "1", "--database", "no url"], "--database must be a URL"),
    ],
)
def test_bad_sweep_arguments_are_one_line_and_exit_2(args, says, tmp_path, capsys):
    out = tmp_path / "out"
    try:
        code = main(["run", PROTOCOL, *args, "--out", str(out)])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and says in err and err.startswith("dyad run") and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and not out.exists()


def _dyad(*args: str, **env: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", **env}
    return subprocess.run([sys.executable, "-m", "server.cli", *args], capture_output=True, text=True, env=env)


def test_the_command_line_runs_a_sweep_with_its_bar_and_says_no_opengl_before_writing(tmp_path):
    proc = _dyad("run", PROTOCOL, "--seeds", "4", "--out", str(tmp_path / "cli"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"sweep_demo: 1 seeds (1 ran); sweep in {tmp_path / 'cli'}/sweep.json"
    assert "1/1" in proc.stderr and "3/3 episodes" in proc.stderr  # the bar: seeds, and episodes from the rows
    assert _summary(tmp_path / "cli" / "seed-4")["seed"] == 4
    again = _dyad("run", PROTOCOL, "--seeds", "4", "--out", str(tmp_path / "cli"), "--quiet")
    assert "(1 skipped)" in again.stdout and again.stderr == ""
    proc = _dyad("run", PROTOCOL, "--seeds", "0-1", "--out", str(tmp_path / "gl"), MUJOCO_GL="glfw")  # no display
    assert proc.returncode == 2 and proc.stderr.startswith("dyad run: cannot render offscreen")
    assert len(proc.stderr.splitlines()) == 1 and not (tmp_path / "gl").exists()
