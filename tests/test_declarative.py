"""The `declarative` protocol (seed 001): its schedule, the simulated teacher on the real world, the key
results' arithmetic, and the study run headless (a shortened variant here; all four seeds, full length,
with `DYAD_FULL_DECLARATIVE=1`, or `python -m studies.results.declarative` (docs/declarative.md))."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from studies.protocols.protocol import load_named, load_protocol
from studies.protocols.schedule import ObjectPlacement, ScheduledEpisode, compile_schedule
from studies.results.declarative import TARGET, episodes_to_policy
from studies.run.session import EpisodeResult

PHASES = {
    "background": 1,
    "stage1_train": 30,
    "stage1_test": 5,
    "stage2_before_p5": 10,
    "stage2_train": 30,
    "stage2_test": 10,
    "stage3_explore": 30,
    "stage3_train": 30,
    "stage3_test": 10,
}
# Whole blocks of four where the placement is blocked (a cut mid-block is no longer half beyond reach), and
# stage 2's learning with p5 long enough to reach the refined states' values (16 trials left seed 1 grasping
# at balls beyond reach in the test).
SHORT = {"stage1_train": 14, "stage1_test": 2, "stage2_train": 24, "stage2_test": 4, "stage3_explore": 12,
         "stage3_train": 8, "stage3_test": 4}  # fmt: skip
SEEDS = (1, 2, 3, 4)
BINS = (0.99, 1.12, 1.25)  # stage2_before_p5's x bins: within far | within near | beyond near | beyond far


def test_the_protocol_keeps_001s_stages_and_numbers():
    protocol = load_named("declarative")
    assert {p.name: p.episodes for p in protocol.phases} == PHASES
    assert protocol.learner.kind == "control_basis" and protocol.robot == "dexter"
    schedule = compile_schedule(protocol, 3)
    (person,) = schedule.participants
    assert person.profile == "dexter_teacher"
    by_phase = {}
    for ep in person.episodes:
        by_phase.setdefault(ep.phase, []).append(ep)
    right_only = [ep.placements[0] for ep in by_phase["stage2_before_p5"]]
    assert all(p.y < 0 for p in right_only)  # 001 Fig. 5: the data set from the right arm only
    xs = np.array([p.x for p in right_only])
    assert 4 <= (xs > 1.12).sum() <= 6  # 001 §III-C: out of reach half the time (ten trials end mid-block)
    for b in range(2):  # each whole block of four: within far/near, beyond near/far once each
        assert sorted(np.digitize(xs[4 * b : 4 * b + 4], BINS)) == [0, 1, 2, 3], b
    assert xs[xs < 1.12].max() >= 0.99 and xs[xs > 1.12].min() <= 1.25  # balls near the limit on both sides
    for name in ("stage2_train", "stage2_test", "stage3_explore", "stage3_train", "stage3_test"):
        xs = np.array([ep.placements[0].x for ep in by_phase[name]])
        ys = np.array([ep.placements[0].y for ep in by_phase[name]])
        assert ((xs <= 1.08) | (xs >= 1.16)).all()  # within or beyond, never in the teacher's gap
        for b in range(len(xs) // 4):  # every whole block of four: within/beyond x left/right once each
            block = slice(4 * b, 4 * b + 4)
            cells = {(bool(x > 1.12), bool(y > 0)) for x, y in zip(xs[block], ys[block], strict=True)}
            assert len(cells) == 4, (name, b)
    assert not any(ep.person_present for ph in ("stage1_train", "stage2_train") for ep in by_phase[ph])
    assert all(ep.person_present for ep in by_phase["stage3_train"])
    assert by_phase["stage3_explore"][0].params["epsilon"] == 0.5
    assert compile_schedule(protocol, 3).to_json() == schedule.to_json()


def test_a_blocked_mixture_needs_a_block_its_shares_divide(tmp_path):
    from studies.errors import ProtocolError

    text = load_named("declarative").source.read_text().replace("block = 4\n", "block = 3\n", 1)
    path = tmp_path / "declarative.toml"
    path.write_text(text)
    with pytest.raises(ProtocolError, match="block"):
        load_protocol(path)


def _result(phase, i, policy, reward=1.0):
    return EpisodeResult(phase, i, "stopped", reward, None, 0.0, 1.0, {"greedy_policy": policy})


def test_episodes_to_policy_counts_until_the_policy_holds_to_the_end():
    good, bad = ["search_track", "reach", "grasp"], ["search_track"]
    runs = [bad, bad, good, bad, good, good, good]
    assert episodes_to_policy([_result("stage1_train", i, p) for i, p in enumerate(runs)], TARGET) == 5
    assert episodes_to_policy([_result("stage1_train", 0, bad)], TARGET) is None


@pytest.fixture
def teacher_world():
    from sim.world import World, WorldConfig

    world = World(WorldConfig(render_cameras=False))
    yield world
    world.close()


def _episode(world, teacher, mode, ball, present, params=None, steps=600, arm=None, index=0):
    from studies.participants.participant import PersonView

    params = {"teacher": mode, **(params or {})}
    ep = ScheduledEpisode("stage3", index, True, present, 40.0, (ObjectPlacement("ball", *ball, 0.0),), params)
    world.reset("dexter_table", 0, {"ball": ball}, person_present=present)
    view = PersonView(world)
    teacher.begin_episode(ep, view)
    for k in range(steps):
        command = {} if arm is None or k < 50 else {"left_arm": np.array(arm)}
        world.step(command, teacher.poll(view))
    teacher.end_episode("done")
    return world.ground_truth().object_pos["ball"]


def test_the_teacher_clears_the_table_and_brings_an_unreachable_ball_when_the_robot_reaches(teacher_world):
    from studies.participants.dexter_teacher import AWAY, DexterTeacher

    teacher = DexterTeacher("P01", np.random.default_rng(0))
    ball = _episode(teacher_world, teacher, "clear_table", (0.9, 0.3), False, steps=400)
    assert np.linalg.norm(ball - AWAY) < 0.05  # behind the robot, out of its view
    reaching = (0.0, 0.5, 0.0, 2.2, 0.0, -0.5, 0.0)
    ball = _episode(teacher_world, teacher, "help", (1.35, 0.3), True, arm=reaching)
    assert teacher.log[-1]["helped"] and abs(ball[0] - 0.85) < 0.03 and ball[2] < 0.9  # on the table, nearer
    ball = _episode(teacher_world, teacher, "help", (1.35, 0.3), True)  # the robot does not reach: no help
    assert not teacher.log[-1]["helped"] and abs(ball[0] - 1.35) < 0.01
    ball = _episode(teacher_world, teacher, "help", (0.9, 0.3), True, arm=reaching)  # it can reach that one
    assert not teacher.log[-1]["helped"]


def test_the_teacher_is_away_in_the_share_of_episodes_the_phase_says(teacher_world):
    from studies.participants.dexter_teacher import DexterTeacher, present_in

    teacher = DexterTeacher("P01", np.random.default_rng(1))
    for i in range(6):
        _episode(teacher_world, teacher, "help", (1.35, 0.3), True, {"presence": 0.5}, steps=3, index=i)
        assert teacher_world.person.present == teacher.log[-1]["present"]
    assert [rec["present"] for rec in teacher.log] == [True, False] * 3
    assert sum(present_in(i, 0.3) for i in range(10)) == 3 and all(present_in(i, 1.0) for i in range(5))


def _short_protocol(tmp_path: Path) -> Path:
    text = load_named("declarative").source.read_text()
    for name, n in SHORT.items():
        text, k = re.subn(rf'(name = "{name}"\nrole = "training"\nepisodes = )\d+', rf"\g<1>{n}", text)
        assert k == 1, name
    path = tmp_path / "declarative.toml"  # the protocol's name is its file's stem
    path.write_text(text)
    return path


def _check(summary: dict, max_episodes: int = 15) -> None:
    assert summary["stage1_greedy_policy"] == TARGET
    assert summary["stage1_episodes_to_policy"] is not None and summary["stage1_episodes_to_policy"] <= max_episodes
    assert summary["stage2_boundary_feature"] == "obj_x"
    assert abs(summary["stage2_boundary_x_m"] - summary["reach_limit_m"]) < 0.05
    assert summary["stage2_mean_reward_before_p5"] < summary["stage2_mean_reward_after_p5"]
    assert summary["stage3_mean_reward"] > summary["stage2_mean_reward_after_p5"]


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a hang guard only: ~2 min of one core quiet (79 episodes), 12 min on a crowded machine
def test_the_study_runs_headless_and_finds_001s_key_results(tmp_path):  # that beside two busy loops
    """A shortened declarative study (fewer trials per phase, same stages), one seed, end to end."""
    from studies.run.runner import run_protocol

    path = _short_protocol(tmp_path)
    assert load_protocol(path).name == "declarative"
    summary = run_protocol(str(path), 1, tmp_path / "run", progress=False)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["stage2_boundary_x_m"] is not None
    _check(summary, max_episodes=SHORT["stage1_train"])


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.skipif(not os.environ.get("DYAD_FULL_DECLARATIVE"), reason="~8 min a seed: DYAD_FULL_DECLARATIVE=1")
@pytest.mark.parametrize("seed", SEEDS)
def test_the_full_study_finds_001s_key_results(tmp_path, seed):
    from studies.run.runner import run_protocol

    _check(run_protocol("declarative", seed, tmp_path / f"s{seed}", progress=False))
