"""Seed 000's pointing live: a participant in a real headless Chromium answers Dexter's pointing gesture.
The robot (the prospective learner) looks at the scene, finds the object it wants beyond its reach and
stretches its arm towards it; the scripted participant sees which object the arm points at (the one
nearest the robot's hand) and drags it with the mouse into the robot's reach; the round ends with the
robot's object monitor going 0 -> 1 (success).

The studio runs in a real uvicorn (as in test_browser_live) with tests/protocols/pointing_live.toml. One
page load. What is asserted comes from the world, the session's database rows and its recording.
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
    SCREENSHOTS,
    create_session,
    drag,
    launch_browser,
    open_viewer,
    project,
    serve_studio,
    wait_for,
)

PROTOCOLS = Path(__file__).resolve().parent / "protocols"
SCREENSHOT = SCREENSHOTS / "live_pointing.png"
TOKEN = "experimenter-token-for-the-gestures-browser-test"
EXP = {"Authorization": f"Bearer {TOKEN}"}
SEED = 0
VIEWPORT = {"width": 1000, "height": 650}
OBJECTS = ("red_block", "blue_cylinder", "yellow_ball", "green_box")
G_X = 1.14  # [m] the learner's g (x below it), the `boundary` of tests/protocols/pointing_live.toml

pytestmark = BROWSER_MARKS


def on_drag_plane(grab, goal_xy, camera) -> np.ndarray:
    """The point of viser's camera-facing drag plane through `grab` that lies over `goal_xy` (x, y) [m]."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (camera.position, camera.look_at, camera.up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    A = np.column_stack((right, true_up))[:2]
    a, b = np.linalg.solve(A, np.asarray(goal_xy, float) - np.asarray(grab, float)[:2])
    return np.asarray(grab, float) + a * right + b * true_up


@pytest.fixture(scope="module")
def studio():
    with serve_studio(
        experimenter_token=TOKEN,
        data_dir=tempfile.mkdtemp(),
        protocol_dir=PROTOCOLS,
        viser_port_start=0,  # the studio's default session hosts: the viewer's scene comes from the host
    ) as served:
        yield served


def _pointed_at(live) -> tuple[str, str] | None:
    """(arm side, object) when a hand of the robot is stretched out (x > 0.8 m) towards an object: the one
    nearest the line from the shoulder through the hand, as a person sees it."""
    pos = live.body_positions()
    for side in ("left", "right"):
        palm, shoulder = np.array(pos[f"{side}_hand_palm"]), np.array(pos[f"{side}_wam_link1"])
        if palm[0] < 0.8:
            continue
        d = (palm - shoulder) / np.linalg.norm(palm - shoulder)
        off = {
            n: np.linalg.norm(np.array(pos[n]) - shoulder - ((np.array(pos[n]) - shoulder) @ d) * d) for n in OBJECTS
        }
        return side, min(off, key=off.get)
    return None


def test_the_participant_answers_the_robots_pointing_by_dragging_the_object_into_reach(studio):
    from sim.reach import reach_limit
    from studies.recording.reader import SessionReader
    from studies.storage.database import open_database

    base, app = studio
    reach = reach_limit()
    created, live = create_session(base, app, {"protocol": "pointing_live", "seed": SEED}, EXP)
    sid = created["id"]
    with launch_browser() as browser:
        page = browser.new_page(viewport=VIEWPORT)
        try:
            open_viewer(page, created["participant_url"], live)
            assert httpx.post(f"{base}/api/sessions/{sid}/start", headers=EXP, timeout=30).status_code == 200

            # The look at the scene, then the round: the robot stretches an arm out towards the object it wants.
            def pointing():
                study = live.status()["study"]
                return study["phase"] == "pointing" and _pointed_at(live)

            side, wanted = wait_for(pointing, 45, "the robot to point at an object")
            assert live.status()["present"]  # the person is at the table
            start = np.array(live.body_positions()[wanted])
            assert start[0] > reach + 0.2, (start, reach)  # beyond reach, where the scenario put it
            time.sleep(0.5)
            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SCREENSHOT))

            # Drag it with the mouse to over x = 0.8 m in front of that arm, along viser's drag plane (which
            # faces the camera: the object is carried above the table, and dropped when let go).
            canvas = page.locator("canvas").first.bounding_box()
            camera = live.viewer.scene.camera
            goal = on_drag_plane(start, (0.8, float(np.clip(start[1], -0.3, 0.3))), camera)
            x0, y0 = project(start, camera, canvas["width"], canvas["height"])
            x1, y1 = project(goal, camera, canvas["width"], canvas["height"])
            ox, oy = canvas["x"], canvas["y"]
            drag(page, (ox + x0, oy + y0), [(ox + x1, oy + y1)], steps=20, pause=0.05)
            wait_for(lambda: live.status()["holding"] == wanted, what="the grab to reach the world")
            # The round ends as soon as the robot sees the object within g, perhaps while it is still carried
            # (the session then stops stepping, and the object stays where it was).
            ended = lambda: len(live.status()["study"]["results"]) == 2  # noqa: E731
            within = lambda: live.body_positions()[wanted][0] < reach - 0.05  # noqa: E731
            wait_for(
                lambda: within() or ended(), what=f"the object to come within reach ({live.body_positions()[wanted]})"
            )
            brought = np.array(live.body_positions()[wanted])
            time.sleep(0.3)
            page.mouse.up()
            wait_for(ended, 30, "the round to end")
        finally:
            page.close()
    study = live.status()["study"]
    httpx.post(f"{base}/api/sessions/{sid}/stop", headers=EXP, timeout=30)
    assert brought[0] < G_X, brought  # where the robot's g holds: brought towards its reach
    assert live.status()["inputs"]["rejected"] == 0

    db = open_database(app.state.settings.database_url)
    try:
        rows = {e.phase: e for e in db.episodes_of(study["db_session"])}
    finally:
        db.close()
    assert rows["background"].outcome == "background_learned"
    round_ = rows["pointing"]
    assert (round_.outcome, round_.success) == ("helped", True), (round_.outcome, round_.data)
    assert round_.data["object_of_interest"] == wanted  # the person read the pointing right
    assert "RG(obj)" in round_.data["actions"]
    assert round_.data["object_position"][0] < G_X  # the robot's own triangulation: within g

    with SessionReader(study["mcap"]) as rec:
        inputs = [m.data for m in rec.messages(["/human_inputs"])]
    kinds = [i["kind"] for i in inputs]
    assert kinds[0] == "grab" and inputs[0]["body"] == wanted and "drag" in kinds
