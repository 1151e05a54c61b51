"""A participant in a real headless Chromium: sees the Katana, drags its wrist, shows the white card;
another participant's link reaches nothing of the session.

The studio runs in a real uvicorn on a free 127.0.0.1 port in a background thread (stopped by the
fixture's finalizer). SwiftShader renders WebGL on the same two cores as the server, so there are
only two tests and one page load each.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from browser_support import BROWSER_MARKS, launch_browser, project, serve_studio, wait_for

SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "screenshots" / "live_katana.png"
VIEWPORT = {"width": 1000, "height": 650}
TOKEN = "experimenter-token-for-the-browser-tests"
EXP = {"Authorization": f"Bearer {TOKEN}"}

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def studio():
    """(base URL, app) of a real uvicorn serving the studio; stopped when the module ends."""
    # The studio's default session hosts: the viewer's scene, the robot's camera images and the status
    # come from the session's host (HostedSession.viewer, .last_observation, .status()).
    with serve_studio(experimenter_token=TOKEN, data_dir=tempfile.mkdtemp(), viser_port_start=0) as served:
        yield served


@pytest.fixture(scope="module")
def browser():
    with launch_browser() as b:
        yield b


def new_session(base: str) -> dict:
    r = httpx.post(
        f"{base}/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP, timeout=30
    )
    assert r.status_code == 201, r.text
    return r.json()


def joints(base: str, sid: str) -> np.ndarray:
    return np.array(httpx.get(f"{base}/api/sessions/{sid}", headers=EXP).json()["status"]["joint_pos"]["arm"])


def white_fraction(img: np.ndarray) -> float:
    return float((img.min(axis=2) > 200).mean())


def test_participant_sees_the_katana_drags_its_wrist_and_shows_the_card(studio, browser):
    base, app = studio
    created = new_session(base)
    sid = created["id"]
    live = app.state.registry.get(sid).live
    page = browser.new_page(viewport=VIEWPORT)
    try:
        response = page.goto(created["participant_url"])
        assert response.status == 200
        page.get_by_text("Show white card").wait_for(timeout=30_000)
        wait_for(lambda: live.status()["viewer_clients"] == 1, what="the relayed viewer client")
        for close in page.locator("button.mantine-Notification-closeButton").all():
            close.click()  # the "software WebGL" notice would cover the scene
        time.sleep(1.5)  # let a few frames render

        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOT))
        canvas = page.locator("canvas").first.bounding_box()
        camera = live.viewer.scene.camera
        wrist = live.body_positions()["katana_link5"]
        x, y = project(wrist, camera, canvas["width"], canvas["height"])
        x, y = x + canvas["x"], y + canvas["y"]
        assert 0 < x < VIEWPORT["width"] and 0 < y < VIEWPORT["height"], (x, y)
        _assert_robot_visible(SCREENSHOT, x, y)

        # Drag the wrist with the mouse: left and down on the screen, then let go.
        q0 = joints(base, sid)
        page.mouse.move(x, y)
        page.mouse.down()
        for i in range(1, 16):
            page.mouse.move(x - 6 * i, y + 3 * i)
            time.sleep(0.05)
        wait_for(lambda: live.status()["held"] == ["arm"], what="the grab to reach the world")
        time.sleep(0.6)
        page.mouse.up()
        wait_for(lambda: live.status()["held"] == [], what="the release")
        q1 = joints(base, sid)
        time.sleep(1.0)
        q2 = joints(base, sid)
        assert np.abs(q1 - q0).max() > 0.05, (q0, q1)  # the arm moved
        assert np.abs(q2 - q1).max() < 0.02, (q1, q2)  # and stays where it was left
        assert live.status()["inputs"]["rejected"] == 0

        # The white card, held up for a while, is what the robot's camera sees.
        before = white_fraction(live.last_observation.images["pickup_camera"])
        page.get_by_text("Show white card").click()
        wait_for(lambda: white_fraction(live.last_observation.images["pickup_camera"]) > 0.3, what="the card")
        assert before < 0.05
        wait_for(lambda: not live.status()["card_shown"], what="the card to go down again")

        # Shift-drag the green can up the screen: it slides over the table, away from the viewer.
        can0 = np.array(live.body_positions()["green_can"])
        cx, cy = project(can0, camera, canvas["width"], canvas["height"])
        cx, cy = cx + canvas["x"], cy + canvas["y"]
        page.keyboard.down("Shift")
        page.mouse.move(cx, cy)
        page.mouse.down()
        heights = []
        for i in range(1, 16):
            page.mouse.move(cx, cy - 5 * i)
            time.sleep(0.05)
            heights.append(live.body_positions()["green_can"][2])
        wait_for(lambda: live.status()["holding"] == "green_can", what="the can in the person's hand")
        time.sleep(0.6)
        page.mouse.up()
        page.keyboard.up("Shift")
        wait_for(lambda: live.status()["holding"] is None, what="the can let go")
        time.sleep(0.5)
        can1 = np.array(live.body_positions()["green_can"])
        assert np.linalg.norm(can1[:2] - can0[:2]) > 0.05, (can0, can1)  # it moved over the table
        # never lifted (in the view's plane the same drag would raise it); pulled by its top it may tip at the end
        assert max(heights) - can0[2] < 0.03 and can1[2] < can0[2] + 0.01, (can0, can1, max(heights))
    finally:
        page.close()
        httpx.post(f"{base}/api/sessions/{sid}/stop", headers=EXP, timeout=30)


def _assert_robot_visible(path: Path, x: float, y: float) -> None:
    """The screenshot shows a scene (not a blank page) with the Katana's ochre links near the wrist."""
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert img.std() > 20, "the screenshot is (nearly) uniform: no scene rendered"
    h, w = img.shape[:2]
    patch = img[max(0, int(y) - 120) : min(h, int(y) + 120), max(0, int(x) - 120) : min(w, int(x) + 120)]
    r, g, b = patch[..., 0], patch[..., 1], patch[..., 2]
    ochre = (r > 120) & (r > g) & (g > b) & (r - b > 90)
    assert ochre.mean() > 0.01, f"no robot-coloured pixels near the wrist ({ochre.mean():.4f})"


def test_another_participant_can_neither_see_nor_drive_the_session(studio, browser):
    base, app = studio
    first, second = new_session(base), new_session(base)
    sid, theirs = first["id"], second["participant_token"]
    try:
        page = browser.new_page(viewport=VIEWPORT)
        try:
            response = page.goto(f"{base}/s/{sid}?token={theirs}")
            assert response.status == 403
        finally:
            page.close()
        assert _relay_status(base, sid, theirs) == 403
        assert _relay_status(base, sid, first["participant_token"]) == 101  # the owner gets through
        r = httpx.post(f"{base}/api/sessions/{sid}/inputs", json={"kind": "release"}, params={"token": theirs})
        assert r.status_code == 403
        assert app.state.registry.get(sid).live.status()["inputs"]["applied"] == 0
    finally:
        for s in (first, second):
            httpx.post(f"{base}/api/sessions/{s['id']}/stop", headers=EXP, timeout=30)


def _relay_status(base: str, sid: str, token: str) -> int:
    """The HTTP status of the viewer relay's websocket handshake, from a browser-like client."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    url = base.replace("http://", "ws://") + f"/s/{sid}/ws?token={token}"
    try:
        with connect(url, origin=base, subprotocols=["viser-v1.1.1"], open_timeout=10):
            return 101
    except InvalidStatus as exc:
        return exc.response.status_code
