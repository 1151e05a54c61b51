"""The `gaze` and `pointing` protocols (seed 000): their schedules, the key results' arithmetic, and the
study run headless (a shortened gaze variant here; the full protocols on three seeds with
`DYAD_FULL_GESTURES=1`, see docs/gestures.md)."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from studies.protocols.protocol import load_named, load_protocol
from studies.protocols.schedule import compile_schedule
from studies.results.gestures import alternates, episodes_to_policy, wilson
from studies.run.session import EpisodeResult

SEEDS = (0, 1, 2)


def test_the_protocols_keep_000s_numbers():
    gaze, pointing = load_named("gaze"), load_named("pointing")
    assert (gaze.participants.training, gaze.participants.test) == (5, 10)
    assert (pointing.participants.training, pointing.participants.test) == (3, 8)
    for protocol, train, test, n_test in (
        (gaze, "gaze_train", "gaze_test", 10),
        (pointing, "pointing_train", "pointing_test", 5),
    ):
        schedule = compile_schedule(protocol, 0)
        eps = [e for p in schedule.participants for e in p.episodes]
        assert sum(e.phase == train for e in eps) == (75 if protocol is gaze else 30)  # 15 a subject; 000's 30
        assert all(
            sum(e.phase == test for e in p.episodes) == n_test for p in schedule.participants if p.role == "test"
        )
        for e in eps:
            if e.phase in (train, test):
                assert e.person_present and {p.x for p in e.placements} == {1.38}  # four objects out of reach
        assert {p.profile for p in schedule.participants} <= {
            "naive",
            "knowledgeable",
            "robot_experienced",
            "bored_tester",
        }
    assert {e.params["stage"] for e in compile_schedule(pointing, 0).participants[0].episodes} == {
        "background", "arm_length", "gaze", "skeleton", "pointing"}  # fmt: skip


def _r(i, policy, stage="gaze", success=True):
    return EpisodeResult("gaze_train", i, "helped", 0.6, success, 0.0, 1.0, {"greedy_policy": {stage: policy}})


def test_the_key_results_arithmetic():
    assert wilson(0, 0) is None
    lo, hi = wilson(55, 100)
    assert 0.45 < lo < 0.46 and 0.64 < hi < 0.65  # the Wilson score interval of 55/100
    assert alternates(["ST(human)", "ST(obj)", "ST(human)"], ("ST(human)", "ST(obj)"))
    assert not alternates(["ST(obj)", "ST(obj)"], ("ST(human)", "ST(obj)"))
    assert not alternates(["ST(human)", "RG(obj)"], ("ST(human)", "ST(obj)"))
    good, bad = ["ST(human)", "ST(obj)"], ["ST(obj)"]
    runs = [bad, good, bad, good, good]
    assert episodes_to_policy([_r(i, p) for i, p in enumerate(runs)], "gaze", tuple(good)) == 4
    assert episodes_to_policy([_r(0, bad)], "gaze", tuple(good)) is None


SHORT = {"arm_length": 6, "gaze_train": 3, "gaze_test": 3}


def _short_gaze(tmp_path: Path) -> Path:
    """Two training subjects and one test subject; the arms' length from six trials (two objects within
    reach, two beyond); a look at the empty scene over a 3 x 3 grid."""
    text = load_named("gaze").source.read_text()
    for name, n in SHORT.items():
        text, k = re.subn(rf'(name = "{name}"\nrole = "(?:training|test)"\nepisodes = )\d+', rf"\g<1>{n}", text)
        assert k == 1, name
    text = text.replace("training = 5\ntest = 10", "training = 2\ntest = 1")
    text = text.replace("x = [0.85, 1.4]\ny = [0.45, 0.45]", "x = [0.92, 0.92]\ny = [0.45, 0.45]")
    text = re.sub(r"x = \[0.85, 1.4\]\ny = \[(-?0.15), (-?0.15)\]", r"x = [1.35, 1.35]\ny = [\1, \2]", text, count=1)
    text = re.sub(r"x = \[0.85, 1.4\]\ny = \[(-?0.15), (-?0.15)\]", r"x = [0.95, 0.95]\ny = [\1, \2]", text, count=1)
    text = text.replace("x = [0.85, 1.4]\ny = [-0.45, -0.45]", "x = [1.35, 1.35]\ny = [-0.45, -0.45]")
    text = text.replace("max_actions = 10\n", "max_actions = 10\nmin_per_class = 2\n")
    text = re.sub(r"pans = \[[^\]]*\]\ntilts = \[[^\]]*\]", "pans = [-0.4, 0.0, 0.4]\ntilts = [0.15, 0.45, 0.75]", text)
    path = tmp_path / "gaze.toml"  # the protocol's name is its file's stem: the gaze key results apply
    path.write_text(text)
    return path


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_gaze_study_runs_headless(tmp_path):
    """Shortened: the look around, six REACHGRAB trials (two objects within reach, two beyond), the repair's
    training and test rounds with simulated people answering gazes by dragging objects."""
    from studies.run.runner import run_protocol

    path = _short_gaze(tmp_path)
    assert load_protocol(path).name == "gaze"
    summary = run_protocol(str(path), 0, tmp_path / "run", progress=False)
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == json.loads(json.dumps(summary))
    # the decision tree's boundary on the object's x lies between the touched and the failed trials
    trials = summary["arm_length_trials"]
    assert {t["touched"] for t in trials} == {True, False}
    assert all(t["options"] == ["by_side", "other_arm", "both_arms"] for t in trials if not t["touched"])
    assert summary["boundary"]["feature"] == "obj_x" and summary["boundary"]["success_below"]
    touched = [t["x"] for t in trials if t["touched"]]
    failed = [t["x"] for t in trials if not t["touched"]]
    assert max(touched) < summary["boundary_x_m"] < min(failed)
    # the repair acts with the head only, and the keys the issue names are there
    for key in ("greedy_policy", "test_success_rate", "test_success_ci95", "success_rate_by_profile", "baseline"):
        assert key in summary
    assert set(summary["greedy_policy"]) <= {"ST(human)", "ST(obj)"}
    lo, hi = summary["test_success_ci95"]
    assert 0 <= lo <= summary["test_success_rate"] <= hi <= 1
    # the people's own logs: the robot's successes are rounds in which the person chose its object
    print("person chose the target", summary["test_person_chose_target_rate"], "contradicted",
          summary["test_successes_person_contradicts"], "success", summary["test_success_rate"])  # fmt: skip
    assert summary["test_person_chose_target_rate"] >= summary["test_success_rate"] - 1e-9
    assert summary["test_successes_person_contradicts"] == 0
    import sqlite3

    db = sqlite3.connect(tmp_path / "run" / "dyad.db")
    rows = [
        json.loads(d) | {"outcome": o}
        for o, d in db.execute("select outcome, data from episodes where phase like 'gaze%'")
    ]
    db.close()
    assert all(set(r["actions"]) <= {"ST(human)", "ST(obj)"} for r in rows)
    outcomes = [r["outcome"] for r in rows]  # before g is known the program runs alone (no_boundary)
    assert set(outcomes) <= {"helped", "no_help", "within_reach", "no_boundary", "object_not_found"}
    assert "helped" in outcomes  # somebody answered a gaze by bringing the object within g


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.skipif(not os.environ.get("DYAD_FULL_GESTURES"), reason="minutes a seed: DYAD_FULL_GESTURES=1")
@pytest.mark.parametrize("seed", SEEDS)
def test_the_full_protocols_show_000s_key_results(tmp_path, seed):
    from studies.run.runner import run_protocol

    gaze = run_protocol("gaze", seed, tmp_path / "gaze", progress=False)
    pointing = run_protocol("pointing", seed, tmp_path / "pointing", progress=False)
    assert alternates(gaze["greedy_policy"], ("ST(human)", "ST(obj)"))
    assert gaze["test_success_rate"] > gaze["baseline"] and gaze["test_success_ci95"][0] > gaze["baseline"]
    assert set(gaze["success_rate_by_profile"]) <= {"naive", "knowledgeable", "robot_experienced", "bored_tester"}
    assert pointing["training_episodes_to_policy"] is not None and pointing["training_episodes_to_policy"] <= 30
    assert pointing["test_success_rate"] > gaze["test_success_rate"]
    assert pointing["reused_skeleton_success_rate"] is not None
    for s in (gaze, pointing):  # touches: the fingertips reach past the grasp point sim/reach.py measures
        assert 0.0 < s["boundary_x_m"] - s["reach_limit_m"] < 0.15
    assert np.isfinite(pointing["reused_skeleton_success_rate"])


def test_the_learner_config_is_strict_and_its_state_round_trips():
    from learning.gestures.config import gesture_config_from_mapping
    from learning.gestures.learner import GestureLearner
    from learning.learner_config import LearnerConfigError

    c = gesture_config_from_mapping({"epsilon": 0.2, "boundary": ["obj_x", 1.14, True],
                                     "perception": {"base": {"process_width": 80}}})  # fmt: skip
    assert c.epsilon == 0.2 and c.perception.base.process_width == 80 and c.boundary == ("obj_x", 1.14, True)
    assert not c.perception.base.learn_background  # a nested table changes its default, not PerceptionConfig()'s
    with pytest.raises(LearnerConfigError, match=r"learner\.config\.perception\.telepathy: unknown key"):
        gesture_config_from_mapping({"perception": {"telepathy": 1}})
    with pytest.raises(LearnerConfigError, match=r"learner\.config\.camera: unknown key"):  # the [world] says that
        gesture_config_from_mapping({"camera": {"width": 80}})
    learner = GestureLearner(None, np.random.default_rng(0), c)
    assert learner.boundary.threshold == 1.14 and learner.entry == ("1", "X")  # REACHGRAB's state after ST(obj)
    learner.subs["gaze"].q.update(("X", "1", "0"), "st_human", 0.5)
    copy = GestureLearner(None, np.random.default_rng(1), c)
    copy.load_state_dict(json.loads(json.dumps(learner.state_dict())))
    assert copy.subs["gaze"].q.value_dict(("X", "1", "0")) == learner.subs["gaze"].q.value_dict(("X", "1", "0"))
    assert copy.boundary.threshold == 1.14 and not copy.background_learned
    assert learner.skeleton_action(("1", "X", "X", "0"), "st_obj") == "st_human"  # the gaze policy's step


def test_the_colour_table_is_the_colour_test_on_every_pixel():
    """The memoised colour test gives the whole-image test's mask bit for bit: on every colour of a
    random image and on colours at the tolerance's edge, learnt in one image and looked up in the next."""
    from learning.gestures.colour_table import ColourTable, colour_test
    from learning.gestures.perception import OBJECT_CHROMATICITY

    rng = np.random.default_rng(3)
    for want in OBJECT_CHROMATICITY.values():
        edge = np.clip(np.round(np.outer(rng.uniform(60, 700, 4000), want) + rng.normal(0, 12, (4000, 3))), 0, 255)
        images = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), edge.astype(np.uint8).reshape(50, 80, 3)]
        table = ColourTable(want, 0.07, 40.0)
        for image in [*images, *images[::-1]]:
            expected = colour_test(image, np.asarray(want), 0.07, 40.0)
            assert np.array_equal(table.mask(image), expected)
        assert colour_test(images[1], np.asarray(want), 0.07, 40.0).any()  # the edge case holds hits


def _sweep(folder: Path, protocol: str, summaries: dict) -> Path:
    seeds = []
    for seed, summary in summaries.items():
        if summary is not None:
            (folder / f"seed-{seed}").mkdir(parents=True)
            (folder / f"seed-{seed}" / "summary.json").write_text(json.dumps(summary))
        seeds.append({"seed": seed, "folder": f"seed-{seed}"})
    (folder / "sweep.json").write_text(json.dumps({"protocol": protocol, "protocol_hash": "cd" * 32, "seeds": seeds}))
    return folder


def test_the_claim_tables_of_a_gaze_and_a_pointing_sweep(tmp_path, capsys):
    from studies.results.gestures import main

    policy = ["ST(human)", "ST(obj)", "ST(human)", "ST(obj)"]
    gaze = {"greedy_policy": policy, "test_success_rate": 0.6, "test_success_ci95": [0.5, 0.7],
            "boundary_x_m": 1.2, "reach_limit_m": 1.12}  # fmt: skip
    pointing = {"training_episodes_to_policy": 12, "reused_skeleton_success_rate": 0.5, "test_success_rate": 0.8,
                "greedy_policy": ["ST(human)", "RG(obj)"], "boundary_x_m": 1.2, "reach_limit_m": 1.12}  # fmt: skip
    g = _sweep(tmp_path / "g", "gaze", {20: gaze, 21: {**gaze, "greedy_policy": ["ST(obj)"], "test_success_rate": 0.9}})
    p = _sweep(
        tmp_path / "p", "pointing", {20: pointing, 21: {**pointing, "training_episodes_to_policy": None}, 22: None}
    )
    assert main(["--tables", str(g), str(p)]) == 0
    out = capsys.readouterr().out
    assert "| gaze greedy policy alternates ST(human) and ST(obj) | 1 | 21 (greedy policy ST(obj)) |" in out
    assert "| gaze boundary within 0.15 m beyond the reach limit | 2 | none |" in out
    fails = "21 (to policy None, greedy policy ST(human) → RG(obj)); 22 (no summary: the run failed)"
    assert f"| pointing policy within 30 training episodes | 1 | {fails} |" in out
    assert "| pointing test success above gaze's | 1 | 21 (pointing 0.8, gaze 0.9) |" in out  # seeds both ran
