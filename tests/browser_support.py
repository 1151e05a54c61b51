"""What the browser tests share: Debian's Chromium, a real uvicorn serving the studio on a free port in a
background thread, a Playwright browser, creating a live session, waiting, projecting world points to
the viewer's pixels, and dragging with the mouse.

SwiftShader renders WebGL on the same two cores as the server, so each test file keeps to a page load or
two; `BROWSER_MARKS` marks a module `browser` and skips it, loudly, where Chromium is missing.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from waiting import wait_for  # noqa: F401 (used here and re-exported)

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
SCREENSHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"

if not CHROMIUM.exists():
    warnings.warn(
        "BROWSER TESTS NOT RUN: /usr/bin/chromium is missing (`make setup` installs Debian's chromium)",
        stacklevel=1,
    )
BROWSER_MARKS = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="!!! /usr/bin/chromium MISSING: BROWSER TESTS NOT RUN (make setup installs it)"
    ),
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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


@contextlib.contextmanager
def serve_studio(**settings_options) -> Iterator[tuple[str, object]]:
    """(base URL, app) of a real uvicorn serving `create_app(Settings(port=<free>, **settings_options))`;
    stopped, and checked stopped, on exit."""
    import uvicorn

    from server.app import create_app
    from server.serve import uvicorn_config
    from server.settings import Settings

    settings = Settings(port=free_port(), **settings_options)
    app = create_app(settings)
    server = uvicorn.Server(uvicorn_config(app, settings, log_level="warning"))
    thread = threading.Thread(target=server.run, name="uvicorn-browser-test", daemon=True)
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
        assert not thread.is_alive(), "uvicorn did not stop"


@contextlib.contextmanager
def launch_browser():
    """A headless Chromium through Playwright, closed on exit."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def open_viewer(page, url: str, live) -> None:
    """Load a participant's viewer page and wait until its panel is up and its client reached the session;
    close viser's "software WebGL" notice, which would cover the scene."""
    assert page.goto(url).status == 200
    page.get_by_text("Show white card").wait_for(timeout=30_000)
    wait_for(lambda: live.status()["viewer_clients"] == 1, what="the relayed viewer client")
    for close in page.locator("button.mantine-Notification-closeButton").all():
        close.click()


def create_session(base: str, app, body: dict, headers: dict) -> tuple[dict, object]:
    """POST /api/sessions with `body` as the experimenter: (the created session's JSON, its LiveSession)."""
    import httpx

    r = httpx.post(f"{base}/api/sessions", json=body, headers=headers, timeout=60)
    assert r.status_code == 201, r.text
    created = r.json()
    return created, app.state.registry.get(created["id"]).live


def uncover(page, x: float, y: float) -> None:
    """A person who wants to take what lies under viser's floating control panel minimises the panel
    first (its "Minimize panel" button): afterwards the point (x, y) shows the scene's canvas."""
    on_canvas = "([x, y]) => { const e = document.elementFromPoint(x, y); return !!e && e.tagName === 'CANVAS'; }"
    if page.evaluate(on_canvas, [x, y]):
        return
    page.locator('[aria-label="Minimize panel"]').first.click()
    page.wait_for_function(on_canvas, arg=[x, y], timeout=10_000)


def drag(page, start, goals, steps: int = 30, pause: float = 0.04, until=None) -> None:
    """Mouse down at `start` (pixels), move through each goal in `steps` steps, keep the button down.
    What lies under the control panel is uncovered first (`uncover`).

    `until()`, when given, is asked after every move: once it holds the hand stops where it is, as a
    person watching the object stops once it is where they want it (on a slow machine each move of the
    browser's mouse takes longer, and a blind path would carry the object further than they meant)."""
    uncover(page, *start)
    page.mouse.move(*start)
    page.mouse.down()
    here = np.asarray(start, float)
    for goal in goals:
        goal = np.asarray(goal, float)
        for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
            page.mouse.move(*(here + (goal - here) * s))
            if until is not None and until():
                return
            time.sleep(pause)
        here = goal
