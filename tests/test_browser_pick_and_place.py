"""A participant in a real headless Chromium teaches the Katana one drop in a live pick_and_place study
session (seed 002): drags its wrist with the mouse from the pick-up place over box 1, presses the
gripper button on the panel and shows the white card; the cognitive-map learner recruits states and
transitions from the drag and sees the card as a reward.

The studio runs in a real uvicorn on a free 127.0.0.1 port in a background thread; the study session is
a one-episode protocol with the pick_and_place learner, written for this test. One page load.
"""

from __future__ import annotations

import tempfile
import time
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

from server.viewer.scene_viewer import CameraView

SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "screenshots" / "live_pick_and_place.png"
VIEWPORT = {"width": 1000, "height": 650}
TOKEN = "experimenter-token-for-the-pick-and-place-browser-test"
EXP = {"Authorization": f"Bearer {TOKEN}"}
PROTOCOL = """
format_version = 1
name = "pick_and_place_live"
version = "1"
description = "One demonstration of seed 002's pick-and-place, taught live: for the browser test."
robot = "katana"
scenario = "katana_pick_place"
seed = 0

[learner]
kind = "cognitive_map"
carry_across_participants = false

[learner.config]
ir_grasp_range = 0.06
vigilance = 0.05

[participants]
kind = "real"
training = 1
test = 0

[consent]
version = "1"
text = "Test consent."

[instructions]
text = "Take the robot's wrist and show it where the red can goes, open the gripper, show the card."

[[phases]]
name = "demo_red"
role = "training"
episodes = 1
exploration = true
person_present = true
timeout_s = 600.0

[phases.params]
can = "red_can"
box = "box1"
judge = "can_dropped"

[phases.placement]
object = "red_can"
distribution = "fixed"
x = 0.40
y = 0.0
"""

FRONT = CameraView(position=(1.05, 0.3, 1.45), look_at=(0.25, 0.3, 0.98), fov=0.9)  # across the table

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def studio():
    """(base URL, app) of a real uvicorn serving the studio with the test's protocol; stopped at the end."""
    data = Path(tempfile.mkdtemp())
    (data / "protocols").mkdir()
    (data / "protocols" / "pick_and_place_live.toml").write_text(PROTOCOL)
    with serve_studio(
        experimenter_token=TOKEN,
        data_dir=data,
        protocol_dir=data / "protocols",
        viser_port_start=0,
        session_hosts="thread",  # it reads the in-process learner and viewer
    ) as served:
        yield served


def test_a_participant_demonstrates_one_drop_and_the_learner_maps_it_and_sees_the_reward(studio):
    from studies.recording.reader import SessionReader

    base, app = studio
    created, live = create_session(base, app, {"protocol": "pick_and_place_live", "start": True}, EXP)
    sid = created["id"]
    learner = wait_for(lambda: live._session is not None and live._session.learner, what="the study session")
    with launch_browser() as browser:
        page = browser.new_page(viewport=VIEWPORT)
        try:
            open_viewer(page, created["participant_url"], live)
            wait_for(lambda: learner.map_.active_goal == "red", what="the robot to see the red can")
            time.sleep(1.0)

            # The participant turns the view to look at the robot from across the table (the boxes left
            # and right on the screen), then takes the wrist: down towards the pick-up place, over box 1.
            camera = FRONT
            (client,) = live.viewer.server.get_clients().values()
            client.camera.position, client.camera.look_at = camera.position, camera.look_at
            time.sleep(1.5)
            canvas = page.locator("canvas").first.bounding_box()

            def pixel(point):
                x, y = project(point, camera, canvas["width"], canvas["height"])
                return x + canvas["x"], y + canvas["y"]

            wrist = np.array(live.body_positions()["katana_link5"])
            states_before = learner.map_.n_states
            drag(page, pixel(wrist), [pixel((0.30, 0.05, 1.02)), pixel((0.30, 0.30, 1.05))])
            wait_for(lambda: live.status()["held"] == ["arm"], what="the grab to reach the world")
            time.sleep(0.5)
            page.screenshot(path=str(SCREENSHOT))
            page.mouse.up()
            wait_for(lambda: live.status()["held"] == [], what="the release")
            moved = np.array(live.body_positions()["katana_link5"]) - wrist
            assert np.linalg.norm(moved) > 0.08, moved  # the wrist went where the hand took it
            assert live.body_positions()["katana_link5"][1] > wrist[1] + 0.15  # towards box 1 (+y)
            # the drag was categorised into new proprioceptive states and transitions between them
            assert learner.map_.n_states >= states_before + 3
            assert len(learner.map_.transitions_) >= 2

            page.get_by_text("Open gripper").click()
            page.get_by_text("Show white card").click()
            wait_for(lambda: learner.rewards_ >= 1, what="the learner to see the card")
            wait_for(lambda: not live.status()["card_shown"], what="the card to go down again")
            # eq. 3: while the card was up, the red goal was linked to the transition just performed
            assert float(np.max(learner.map_.goal_weights_["red"])) > 0.1
            assert live.status()["inputs"]["rejected"] == 0
        finally:
            page.close()
            stop = httpx.post(f"{base}/api/sessions/{sid}/stop", headers=EXP, timeout=30)
    study = stop.json()["status"]["study"]
    with SessionReader(study["mcap"]) as rec:
        inputs = [m.data for m in rec.messages(["/human_inputs"])]
        decisions = [m.data["details"] for m in rec.messages(["/learner/decisions"])]
    assert any(i.get("kind") == "press" and i.get("button") == "gripper" for i in inputs)
    assert any(i.get("kind") == "show_card" for i in inputs)
    events = [e["event"] for d in decisions for e in d["events"]]
    assert "state_recruited" in events and "transition_learned" in events and "reward" in events
