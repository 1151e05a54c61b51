"""Seed 001's stage 3 live: a participant in a real headless Chromium is the teacher. The control-basis
learner looks at the empty table, then finds a ball beyond its reach and starts to reach for it; the
participant drags the ball closer with the mouse, and the robot sees where it now lies.

The studio runs in a real uvicorn (as in test_browser_live) with the test protocol
tests/protocols/declarative_live.toml (one look at the empty table, one stage-3 trial, 160 x 120
cameras). One page load. What is asserted comes from the world, the session's database rows and its
MCAP recording: the ball lay beyond the measured reach limit, the person's drag brought it within it,
and the robot's fingertips then touched it there (its reach goes to its own triangulation of the ball);
the trial ended on the learner's own outcome with the person in its view.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import httpx
import numpy as np
import pytest
from browser_support import (
    BROWSER_MARKS,
    create_session,
    drag,
    launch_browser,
    open_viewer,
    project,
    serve_studio,
    wait_for,
)

PROTOCOLS = Path(__file__).resolve().parent / "protocols"
SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "screenshots" / "live_declarative.png"
TOKEN = "experimenter-token-for-the-declarative-browser-test"
EXP = {"Authorization": f"Bearer {TOKEN}"}
SEED = 2  # with it the fresh learner's first actions are SEARCH-TRACK, then REACH (the run is deterministic
# until the person acts: simulated time, seeded learner)
DRAG_M = 0.66  # [m] along the screen's horizontal, towards the robot: x falls by ~0.42 m, y by ~0.51 m

VIEWPORT = {"width": 1000, "height": 650}
TIPS = tuple(f"{side}_hand_f{i}_tip" for side in ("left", "right") for i in (1, 2, 3))  # the fingertips

pytestmark = BROWSER_MARKS


def at_rest(live, still_m: float = 0.002, over_s: float = 0.2):
    """A condition for wait_for: the ball moved less than `still_m` [m] over the last `over_s` seconds of
    the robot's time (judged from the world's published state, whatever the machine's speed)."""
    last = {}

    def still() -> bool:
        t, ball = live.status()["sim_time"], np.array(live.body_positions()["ball"])
        if not last:
            last.update(t=t, ball=ball)
            return False
        if t - last["t"] < over_s:
            return False
        moved = float(np.linalg.norm(ball - last["ball"]))
        last.update(t=t, ball=ball)
        return moved < still_m

    return still


@pytest.fixture(scope="module")
def studio():
    with serve_studio(
        experimenter_token=TOKEN,
        data_dir=tempfile.mkdtemp(),
        protocol_dir=PROTOCOLS,
        viser_port_start=0,  # default session hosts: the viewer's scene and the world's config come from the host
    ) as served:
        yield served


def test_the_participant_brings_an_unreachable_ball_within_the_robots_reach(studio):
    from sim.reach import reach_limit
    from studies.recording.reader import SessionReader
    from studies.storage.database import open_database

    base, app = studio
    reach = reach_limit()  # measured from the world's model [m]
    created, live = create_session(base, app, {"protocol": "declarative_live", "seed": SEED}, EXP)
    sid = created["id"]
    with launch_browser() as browser:
        page = browser.new_page(viewport=VIEWPORT)
        try:
            open_viewer(page, created["participant_url"], live)
            assert httpx.post(f"{base}/api/sessions/{sid}/start", headers=EXP, timeout=30).status_code == 200

            # The look at the empty table, then the trial: the robot finds the ball and starts to reach.
            def reaching():
                study = live.status()["study"]
                return study["phase"] == "stage3" and study["learner_status"] == "reaching for the ball"

            wait_for(reaching, 40, "the robot to reach for the ball in the stage-3 trial")
            ball = np.array(live.body_positions()["ball"])
            assert ball[0] > reach + 0.1, (ball, reach)  # beyond reach, where the protocol put it
            assert live.status()["present"]  # the person is at the table

            # Drag the ball with the mouse, left along the screen: on viser's camera-facing drag plane
            # that is along the table, towards the robot (the pointer path is projected from the world).
            canvas = page.locator("canvas").first.bounding_box()
            camera = live.viewer.scene.camera
            forward = np.subtract(camera.look_at, camera.position)
            right = np.cross(forward, camera.up)
            right /= np.linalg.norm(right)
            x0, y0 = project(ball, camera, canvas["width"], canvas["height"])
            x1, y1 = project(ball - DRAG_M * right, camera, canvas["width"], canvas["height"])
            ox, oy = canvas["x"], canvas["y"]
            within = lambda: live.body_positions()["ball"][0] < reach - 0.1  # noqa: E731
            # The person watches the ball and stops their hand once it is within reach. Eight moves: in
            # the headless browser each takes 0.4-0.9 s (its software renderer draws a frame per move),
            # so even eight make a hand-over of 3-7 s, slower than a person's.
            drag(page, (ox + x0, oy + y0), [(ox + x1, oy + y1)], steps=8, pause=0.05, until=within)
            wait_for(lambda: live.status()["holding"] == "ball", what="the grab to reach the world")
            wait_for(within, what=f"the ball to come within reach (at {live.body_positions()['ball']})")
            # They set it down: the hand holds still until the ball has stopped in it, then lets go. (Let go
            # while it still follows the pointer, the ball rolls on with the hand's speed: on a slow machine a
            # mouse move is a jump of centimetres, and MuJoCo's ball has no rolling resistance.)
            wait_for(at_rest(live), what="the ball to come to rest in the person's hand")
            page.mouse.up()
            wait_for(lambda: live.status()["holding"] is None, what="the release")
            brought = np.array(live.body_positions()["ball"])
            released_at = live.status()["sim_time"]  # the robot goes on reaching, now for a ball it can get
            wait_for(lambda: live.status()["sim_time"] > released_at + 1.0, what="a second of the robot's reach")
            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SCREENSHOT))

            # The trial ends (the learner's outcome: a grasp, or its action budget) and the session with it.
            # Meanwhile the robot's hand goes to where the ball now lies (it saw it there).
            trial_over = lambda: len(live.status()["study"]["results"]) == 2  # noqa: E731
            wait_for(trial_over, 120, "the stage-3 trial to end")  # up to 40 s of the robot's time
        finally:
            page.close()
    study = live.status()["study"]
    httpx.post(f"{base}/api/sessions/{sid}/stop", headers=EXP, timeout=30)
    assert brought[0] < reach - 0.05 and 0.0 < brought[1] < 0.45, brought  # within reach, still on its left
    assert live.status()["inputs"]["rejected"] == 0

    # The learner saw it: its own triangulation of the ball, in the trial's episode row.
    db = open_database(app.state.settings.database_url)
    try:
        rows = {e.phase: e for e in db.episodes_of(study["db_session"])}
    finally:
        db.close()
    assert rows["background"].outcome == "background_learned"
    trial = rows["stage3"]
    # Ended by the learner (a grasp, its budget of 8 actions) or by the phase's 40 s clock when its last
    # actions run long: which, depends on where the person let go (a loaded run: the clock, at its 7th
    # action). What the person's help must bring about is the touch checked below.
    assert trial.outcome in ("grasped", "action_budget", "timeout"), trial.outcome
    if trial.outcome != "timeout":  # the learner ended it: its account of the trial is in the row
        assert trial.data["actions"][:2] == ["search_track", "reach"]
        assert trial.data["other_area"] > 0.01  # the person across the table is in the robot's view
    # (a trial the clock ended has no learner account in its row; its decisions are in the recording)

    # The recording has the person's hand on the ball and the learner's decisions.
    with SessionReader(study["mcap"]) as rec:
        inputs = [m for m in rec.messages(["/human_inputs"])]
        decisions = [m.data["details"] for m in rec.messages(["/learner/decisions"])]
        # After the release its fingertips touched the ball (radius 0.064 m) where the person had put it:
        # the reach went to the learner's own triangulation of the ball, the only place it knows the ball
        # from. Every recorded pose counts: the touch can be brief, as when the approach knocks the ball
        # and it rolls away (MuJoCo's ball has no rolling resistance).
        released, end = inputs[-1].t, rec.time_range()[1]
        gap, ball_at = [], []
        for t in np.arange(released, end, 0.02):
            pose = rec.poses_at(t)
            gap.append(min(np.linalg.norm(pose[h][0] - pose["ball"][0]) for h in TIPS))
            ball_at.append(pose["ball"][0])
    touched = np.flatnonzero(np.array(gap) < 0.1)
    assert len(touched), min(gap)
    touch = int(touched[0])  # the first touch (a later one may follow a knock that rolled the ball away)
    assert np.linalg.norm(ball_at[touch] - brought) < 0.05, (ball_at[touch], brought)  # where it was put
    inputs = [m.data for m in inputs]
    kinds = [i["kind"] for i in inputs]
    assert kinds[0] == "grab" and inputs[0]["body"] == "ball" and kinds[-1] == "release" and "drag" in kinds
    assert [d.get("action") for d in decisions if "action" in d][:2] == ["search_track", "reach"]


def test_the_declarative_protocol_runs_live_in_its_own_world(studio):
    """The study's own protocol as a live session: its [world] (320 x 240 cameras) and its learner,
    stepping at real time, the robot looking at the empty table first (no browser needed for this)."""
    base, app = studio
    created, live = create_session(base, app, {"protocol": "declarative", "start": True}, EXP)
    sid = created["id"]
    try:
        wait_for(lambda: live.status()["sim_time"] > 1.0, what="the session to step")
        study = live.status()["study"]
        assert (study["protocol"], study["learner"], study["phase"]) == ("declarative", "control_basis", "background")
        assert study["learner_status"] == "looking at the empty table" and study["db_status"] == "running"
        config = live.world.config
        assert (config.image_width, config.image_height, config.camera_rate_hz) == (320, 240, 10.0)
    finally:
        httpx.post(f"{base}/api/sessions/{sid}/stop", headers=EXP, timeout=30)
    assert live.status()["study"]["db_status"] == "aborted"
