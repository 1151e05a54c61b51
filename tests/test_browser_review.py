"""A reviewer in a real headless Chromium opens a recorded session, scrubs the timeline, jumps to an event,
and sees the scene and the learner panel change (screenshots docs/screenshots/review_*.png).

The studio runs in a real uvicorn on a free 127.0.0.1 port (as in test_browser_live.py), serving a data
folder with one `dyad run demo` session. One page load: SwiftShader shares the two cores with the server.
"""

from __future__ import annotations

import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
SHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"
VIEWPORT = {"width": 1100, "height": 700}
TOKEN = "experimenter-token-for-the-review-browser-test"

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="!!! /usr/bin/chromium MISSING: BROWSER TESTS NOT RUN"),
]


@pytest.fixture(scope="module")
def studio():
    import uvicorn

    from server.app import create_app
    from server.serve import uvicorn_config
    from server.settings import Settings
    from studies.runner import run_protocol

    data = Path(tempfile.mkdtemp())
    run_protocol("demo", 0, data, participants=1, progress=False)  # session 1 of data/dyad.db
    settings = Settings(experimenter_token=TOKEN, data_dir=data, port=free_port(), viser_port_start=8760)
    app = create_app(settings)
    server = uvicorn.Server(uvicorn_config(app, settings, log_level="warning"))
    thread = threading.Thread(target=server.run, name="uvicorn-review-test", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{settings.port}", app
    finally:
        server.should_exit = True
        thread.join(20)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def project(point, camera, width: float, height: float) -> tuple[float, float]:
    """Pixel of a world point through viser's initial camera (pinhole; fov vertical, in radians)."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (camera.position, camera.look_at, camera.up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    rel = np.asarray(point, dtype=float) - eye
    x, y, z = rel @ right, rel @ true_up, rel @ forward
    focal = (height / 2) / np.tan(camera.fov / 2)
    return width / 2 + focal * x / z, height / 2 - focal * y / z


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def test_reviewer_scrubs_to_an_event_and_sees_the_scene_and_the_learner_change(studio):
    from playwright.sync_api import sync_playwright

    base, app = studio
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            response = page.goto(f"{base}/review/1?token={TOKEN}")
            assert response.status == 200
            page.get_by_text("Next event").wait_for(timeout=30_000)
            viewer = app.state.reviews.get(1)
            wait_for(lambda: viewer.client_count == 1, 10, "the relayed review client")
            for close in page.locator("button.mantine-Notification-closeButton").all():
                close.click()  # the "software WebGL" notice would cover the scene
            page.get_by_text("No decision yet.").wait_for(timeout=10_000)  # t = 0: the learner has not decided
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
            wait_for(lambda: 0.25 * end < viewer.t < 0.55 * end, 10, "the scrub to reach the viewer")
            scrubbed = viewer.t

            # Jump to the next event: the first marker after the scrubbed time.
            page.get_by_text("Next event").click()
            marker = next(m for m in viewer.index.markers if m.t > scrubbed + 1e-6)
            wait_for(lambda: viewer.t == marker.t, 10, f"the jump to {marker.label}")
            decision = viewer.index.decision_at(marker.t).data["decision"]
            page.get_by_text(decision, exact=False).first.wait_for(timeout=10_000)  # the learner panel changed
            assert page.get_by_text("No decision yet.").count() == 0
            time.sleep(1.5)
            page.screenshot(path=str(SHOTS / "review_event.png"))
        finally:
            browser.close()

    # The scene changed where the recording says a body moved (the can the person carried, the card).
    before, after = _pixels(SHOTS / "review_start.png"), _pixels(SHOTS / "review_event.png")
    assert before.std() > 20, "no scene rendered"
    then = {p.name: p.pos for p in viewer.index.poses_at(0.0)}
    now = {p.name: p.pos for p in viewer.index.poses_at(marker.t)}
    visible = [n for n in then if then[n][2] > -5 and now[n][2] > -5]  # not parked below the floor
    moved = max(visible, key=lambda n: np.linalg.norm(now[n] - then[n]))
    assert np.linalg.norm(now[moved] - then[moved]) > 0.05
    x, y = project(then[moved], viewer.scene.camera, VIEWPORT["width"], VIEWPORT["height"])
    h, w = before.shape[:2]
    patch = (slice(max(0, int(y) - 40), min(h, int(y) + 40)), slice(max(0, int(x) - 40), min(w, int(x) + 40)))
    changed = np.abs(before[patch] - after[patch]).max(axis=2) > 40
    assert changed.mean() > 0.05, f"the scene where {moved} was did not change ({changed.mean():.4f})"
