"""A reviewer in a real headless Chromium opens a recorded session, scrubs the timeline, jumps to an event,
and sees the scene and the learner panel change (screenshots docs/screenshots/review_*.png).

The studio runs in a real uvicorn on a free 127.0.0.1 port (as in test_browser_live.py), serving a data
folder with one `dyad run demo` session. One page load: SwiftShader shares the two cores with the server.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from browser_support import BROWSER_MARKS, launch_browser, project, serve_studio, wait_for

SHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"
VIEWPORT = {"width": 1100, "height": 700}
TOKEN = "experimenter-token-for-the-review-browser-test"

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def studio():
    from studies.run.runner import run_protocol

    data = Path(tempfile.mkdtemp())
    run_protocol("demo", 0, data, participants=1, progress=False)  # session 1 of data/dyad.db
    with serve_studio(experimenter_token=TOKEN, data_dir=data, viser_port_start=0) as served:
        yield served


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def test_reviewer_scrubs_to_an_event_and_sees_the_scene_and_the_learner_change(studio):
    base, app = studio
    with launch_browser() as browser:
        page = browser.new_page(viewport=VIEWPORT)
        try:
            response = page.goto(f"{base}/review/1?token={TOKEN}")
            assert response.status == 200
            page.get_by_text("Next event").wait_for(timeout=30_000)
            viewer = app.state.reviews.get(1)
            wait_for(lambda: viewer.client_count == 1, what="the relayed review client")
            for close in page.locator("button.mantine-Notification-closeButton").all():
                close.click()  # the "software WebGL" notice would cover the scene
            page.get_by_text("No decision yet.").wait_for(timeout=10_000)  # t = 0: the learner has not decided
            # The panels are docked beside the scene, not over it: the canvas ends where they begin.
            canvas = page.locator("canvas").first.bounding_box()
            timeline = page.get_by_text("Time [s]").first.bounding_box()
            events = page.get_by_text("Next event").first.bounding_box()
            assert canvas["x"] + canvas["width"] <= min(timeline["x"], events["x"]) + 1, (canvas, timeline, events)
            assert canvas["width"] >= 0.55 * VIEWPORT["width"]
            time.sleep(1.5)
            SHOTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SHOTS / "review_start.png"))
            assert viewer.t == 0.0

            # Scrub: drag the timeline's thumb 40 % along its track; the server seeks as it moves.
            track = page.locator(".mantine-Slider-track").first.bounding_box()
            thumb = page.get_by_role("slider").first.bounding_box()
            end = viewer.index.end
            x0, y0 = thumb["x"] + thumb["width"] / 2, thumb["y"] + thumb["height"] / 2
            page.mouse.move(x0, y0)
            page.mouse.down()
            for k in range(1, 9):
                page.mouse.move(x0 + (track["x"] + 0.4 * track["width"] - x0) * k / 8, y0)
                time.sleep(0.05)
            page.mouse.up()
            wait_for(lambda: 0.25 * end < viewer.t < 0.55 * end, what="the scrub to reach the viewer")
            scrubbed = viewer.t

            # Jump to the next event: the first marker after the scrubbed time.
            page.get_by_text("Next event").click()
            marker = next(m for m in viewer.index.markers if m.t > scrubbed + 1e-6)
            wait_for(lambda: viewer.t == marker.t, what=f"the jump to {marker.label}")
            decision = viewer.index.decision_at(marker.t).data["decision"]
            page.get_by_text(decision, exact=False).first.wait_for(timeout=10_000)  # the learner panel changed
            assert page.get_by_text("No decision yet.").count() == 0
            time.sleep(1.5)
            page.screenshot(path=str(SHOTS / "review_event.png"))
        finally:
            page.close()

    # The scene changed where the recording says a body moved (the can the person carried, the card).
    before, after = _pixels(SHOTS / "review_start.png"), _pixels(SHOTS / "review_event.png")
    assert before.std() > 20, "no scene rendered"
    then = {p.name: p.pos for p in viewer.index.poses_at(0.0)}
    now = {p.name: p.pos for p in viewer.index.poses_at(marker.t)}
    visible = [n for n in then if then[n][2] > -5 and now[n][2] > -5]  # not parked below the floor
    moved = max(visible, key=lambda n: np.linalg.norm(now[n] - then[n]))
    assert np.linalg.norm(now[moved] - then[moved]) > 0.05
    x, y = project(then[moved], viewer.scene.camera, canvas["width"], canvas["height"])
    x, y = x + canvas["x"], y + canvas["y"]
    h, w = before.shape[:2]
    patch = (slice(max(0, int(y) - 40), min(h, int(y) + 40)), slice(max(0, int(x) - 40), min(w, int(x) + 40)))
    changed = np.abs(before[patch] - after[patch]).max(axis=2) > 40
    assert changed.mean() > 0.05, f"the scene where {moved} was did not change ({changed.mean():.4f})"
