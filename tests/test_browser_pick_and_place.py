"""A participant in a real headless Chromium teaches the Katana one drop in a live pick_and_place study
session (seed 002): turns the view with the mouse to look from across the table, drags the robot's wrist
from the pick-up place over box 1, presses the gripper button on the panel and shows the white card; the
cognitive-map learner recruits states and transitions from the drag and sees the card as a reward.

The studio runs in a real uvicorn on a free 127.0.0.1 port in a background thread, its session in a
session host of its own (the default); the study session is a one-episode protocol with the
pick_and_place learner, written for this test. One page load. What the learner has learned is judged
from the session's status (the learner's summary its host pushes) and its recording; where the view was
turned to, from the cameras the page's viser client reports to the server.
"""

from __future__ import annotations

import math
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

from server.viewer.relay import viser_message
from server.viewer.scene_description import CameraView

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
    ) as served:
        yield served


def reported_cameras(page) -> list[CameraView]:
    """The cameras the page's viser client reports to the server as the view turns (its
    ViewerCameraMessage frames, world coordinates as viser's), newest last; filled as Playwright runs."""
    cameras: list[CameraView] = []

    def sent(payload) -> None:
        message = viser_message(payload) if isinstance(payload, bytes) else None
        if message is not None and message.get("type") == "ViewerCameraMessage":
            position, look_at, up = (tuple(map(float, message[k])) for k in ("position", "look_at", "up_direction"))
            cameras.append(CameraView(position, look_at, float(message["fov"]), up))

    page.on("websocket", lambda ws: ws.on("framesent", sent))
    return cameras


def spherical(camera: CameraView) -> tuple[float, float, float]:
    """Where the eye is round the point it looks at: (azimuth [deg] seen from above, 0 on +x: across the
    table; elevation [deg]; distance [m])."""
    x, y, z = np.subtract(camera.position, camera.look_at)
    return (
        math.degrees(math.atan2(y, x)),
        math.degrees(math.atan2(z, math.hypot(x, y))),
        math.sqrt(x * x + y * y + z * z),
    )


def settled(page, cameras: list[CameraView], what: str) -> CameraView:
    """The camera once the page's client stops reporting a new one (its view eases to a stop; it reports
    as it renders, a few times a second in software WebGL on a busy machine)."""

    def still() -> CameraView | None:
        n = len(cameras)
        page.wait_for_timeout(600)  # Playwright takes in the page's frames while it runs
        return cameras[-1] if cameras and len(cameras) == n else None

    return wait_for(still, what=what)


def move_view(page, cameras: list[CameraView], start, button: str, error, tolerance: float) -> CameraView:
    """Drag with `button` from `start`, across and up or down, until both of `error(camera)` are within
    `tolerance`, as a person does: a first small drag to see which way the view goes and how far, then
    drags of about what is left, looking again once the view has stopped after each. The camera, stopped."""
    here = cameras[-1]
    moved, gain = [20.0, 20.0], [0.0, 0.0]  # [px] the first drag; error per pixel, once seen
    for _ in range(8):
        before = error(here)
        if all(abs(e) < tolerance for e in before):
            break
        if any(gain):
            moved = [
                float(np.clip(-e / g, -300, 300)) if g and abs(e) >= tolerance else 0.0
                for e, g in zip(before, gain, strict=True)
            ]
        page.mouse.move(*start)
        page.mouse.down(button=button)
        for s in np.linspace(0.0, 1.0, 11)[1:]:
            page.mouse.move(start[0] + moved[0] * s, start[1] + moved[1] * s)
            page.wait_for_timeout(30)
        page.mouse.up(button=button)
        here = settled(page, cameras, f"the view to stop ({button} drag)")
        for k, after in enumerate(error(here)):
            if abs(moved[k]) >= 1.0 and abs(after - before[k]) > 1e-6:
                gain[k] = (after - before[k]) / moved[k]
    return here


def turn_view(page, cameras: list[CameraView], canvas: dict, goal: CameraView) -> CameraView:
    """Turn the view as a person does, with the mouse, to about `goal`: orbit (a left drag on the empty
    floor) until it looks from goal's side and height, pan (a right drag) until goal's eye is straight
    ahead, zoom in (the wheel) until the eye is there; the camera the page then reports (it looks at a
    point of goal's line of sight)."""
    floor = (canvas["x"] + 90, canvas["y"] + canvas["height"] - 40)  # at the bottom left
    azimuth, elevation, _ = spherical(goal)
    settled(page, cameras, "the page's first camera")

    def ahead(c: CameraView) -> np.ndarray:  # [m] goal's eye from this one: (right, up, forward) on the screen
        forward = np.subtract(c.look_at, c.position)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, c.up)
        right /= np.linalg.norm(right)
        return np.subtract(goal.position, c.position) @ np.array([right, np.cross(right, forward), forward]).T

    def turned(c: CameraView) -> list[float]:
        a, e, _ = spherical(c)
        return [azimuth - a, elevation - e]

    move_view(page, cameras, floor, "left", turned, 2.0)
    here = move_view(page, cameras, floor, "right", lambda c: list(ahead(c)[:2]), 0.01)
    page.mouse.move(canvas["x"] + canvas["width"] / 2, canvas["y"] + canvas["height"] / 2)
    for _ in range(80):
        if ahead(here)[2] <= 0.02:
            break
        page.mouse.wheel(0, -40 if ahead(here)[2] < 0.3 else -120)
        page.wait_for_timeout(120)
        here = cameras[-1]
    here = settled(page, cameras, "the view to stop zooming")
    assert np.linalg.norm(ahead(here)) < 0.1 and np.allclose(turned(here), 0.0, atol=5.0), (here, goal)
    return here


def test_a_participant_demonstrates_one_drop_and_the_learner_maps_it_and_sees_the_reward(studio):
    from studies.recording.reader import SessionReader

    base, app = studio
    created, live = create_session(base, app, {"protocol": "pick_and_place_live", "start": True}, EXP)
    sid = created["id"]

    def learned() -> dict:  # what the learner has learned so far, as the session's status has it
        return live.status().get("learner") or {}

    wait_for(lambda: learned().get("name") == "cognitive_map", what="the study session's learner")
    with launch_browser() as browser:
        page = browser.new_page(viewport=VIEWPORT)
        cameras = reported_cameras(page)
        try:
            open_viewer(page, created["participant_url"], live)
            wait_for(lambda: learned()["active_goal"] == "red", what="the robot to see the red can")
            time.sleep(1.0)

            # The participant turns the view to look at the robot from across the table (the boxes left
            # and right on the screen), then takes the wrist: down towards the pick-up place, over box 1.
            canvas = page.locator("canvas").first.bounding_box()
            camera = turn_view(page, cameras, canvas, FRONT)

            def pixel(point):
                x, y = project(point, camera, canvas["width"], canvas["height"])
                return x + canvas["x"], y + canvas["y"]

            wrist = np.array(live.body_positions()["katana_link5"])
            states_before = learned()["states"]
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
            assert learned()["states"] >= states_before + 3
            assert learned()["transitions"] >= 2

            page.get_by_text("Open gripper").click()
            page.get_by_text("Show white card").click()
            wait_for(lambda: learned()["rewards"] >= 1, what="the learner to see the card")
            wait_for(lambda: not live.status()["card_shown"], what="the card to go down again")
            # eq. 3: while the card was up, the red goal was linked to the transition just performed
            assert learned()["max_goal_weight"]["red"] > 0.1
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
