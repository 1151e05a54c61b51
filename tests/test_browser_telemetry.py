"""The participant's live page in a real headless Chromium: a drag before "Start the round" is refused
and said on screen, then the timed round counts down in the panel; the page's telemetry reaches the
studio (pings, inputs, a hidden tab's time) and the dashboard shows it with the experimenter's flags.

Headless Chromium 156 keeps every page "visible" (a new tab over it, a minimised window and
`Page.setWebLifecycleState` leave `document.visibilityState` alone, tried), so the test hides the tab
as the browser would report it (visibilityState "hidden" and a visibilitychange event) and freezes it
with CDP `Page.setWebLifecycleState` (timers stop, as Chrome does to a background tab) while it is
hidden. The studio runs in a real uvicorn; one page load for both tests.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from browser_support import BROWSER_MARKS, create_session, drag, launch_browser, open_viewer, project, serve_studio
from waiting import wait_for

from server.viewer.scene_description import CAMERAS

SHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"
VIEWPORT = {"width": 1000, "height": 650}
TOKEN = "experimenter-token-for-the-telemetry-browser-test"
EXP = {"Authorization": f"Bearer {TOKEN}"}
TIMEOUT_S = 40
PROTOCOL = f"""
format_version = 1
name = "countdown_live"
version = "1"
description = "One timed Katana round with a still arm: for the countdown and telemetry browser test."
robot = "katana"
scenario = "katana_pick_place"
seed = 0

[learner]
kind = "scripted"
carry_across_participants = false

[learner.config]
linger = 120.0
[[learner.config.waypoints]]
arm = [0.0, 1.75, -1.75, -1.55, 0.0]
gripper = [0.3]

[participants]
kind = "real"
training = 1
test = 0

[consent]
version = "1"
text = "Test consent."

[instructions]
text = "Watch the robot; you have {TIMEOUT_S} s."

[[phases]]
name = "watch"
role = "training"
episodes = 1
exploration = false
person_present = true
timeout_s = {TIMEOUT_S}.0
"""
# The tab hidden and shown again, as the browser reports it (headless Chromium never hides a page itself).
HIDE = """() => {
  Object.defineProperty(document, "visibilityState", {configurable: true, get: () => "hidden"});
  document.dispatchEvent(new Event("visibilitychange"));
}"""
SHOW = """() => { delete document.visibilityState; document.dispatchEvent(new Event("visibilitychange")); }"""
COUNTDOWN = re.compile(r"Time left in this round: (\d+) s")

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def viewer():
    data = Path(tempfile.mkdtemp())
    (data / "protocols").mkdir()
    (data / "protocols" / "countdown_live.toml").write_text(PROTOCOL)
    # The studio's default session hosts: the input queue's length and the countdown come from the host's status.
    with serve_studio(experimenter_token=TOKEN, data_dir=data, protocol_dir=data / "protocols", viser_port_start=0,
                      telemetry_hidden_fraction=0.1) as (base, app):  # fmt: skip
        created, live = create_session(base, app, {"protocol": "countdown_live", "start": True, "paced": True}, EXP)
        with launch_browser() as browser:
            page = browser.new_page(viewport=VIEWPORT)
            open_viewer(page, created["participant_url"], live)
            yield {"base": base, "app": app, "live": live, "page": page, "browser": browser, "data": data}
            page.close()


def shown_seconds(page) -> int | None:
    found = COUNTDOWN.search(page.locator("body").inner_text())
    return int(found.group(1)) if found else None


def test_a_drag_before_the_round_is_said_on_screen_then_the_round_counts_down(viewer):
    page, live = viewer["page"], viewer["live"]
    page.get_by_text(f"The round lasts up to {TIMEOUT_S} s").wait_for(timeout=30_000)
    assert live.status()["study"]["waiting_for_participant"]

    # The participant drags the wrist before starting the round: nothing moves, and the panel says why.
    canvas = page.locator("canvas").first.bounding_box()

    def pixel(point):
        x, y = project(point, CAMERAS["katana"], canvas["width"], canvas["height"])
        return x + canvas["x"], y + canvas["y"]

    wrist = np.array(live.body_positions()["katana_link5"])
    drag(page, pixel(wrist), [pixel(wrist + [0.0, 0.12, 0.0])], steps=10)
    page.mouse.up()
    page.get_by_text("The round has not started: press Start the round first.").wait_for(timeout=20_000)
    page.screenshot(path=str(SHOTS / "live_not_started.png"))
    assert live.status()["study"]["early_inputs"] >= 1 and live.status()["held"] == [] and len(live.inputs) == 0
    assert np.linalg.norm(np.array(live.body_positions()["katana_link5"]) - wrist) < 0.01

    # Started, the round shows the seconds it has left, about once a second, and they go down.
    page.get_by_role("button", name="Start the round").click()
    first = wait_for(lambda: shown_seconds(page), timeout=20, what="the countdown on the panel")
    assert first <= TIMEOUT_S
    later = wait_for(lambda: (s := shown_seconds(page)) is not None and s <= first - 2 and s, timeout=20,
                     what="the countdown to go down")  # fmt: skip
    assert 0 < later < first
    assert not page.get_by_text("The round has not started").is_visible()
    page.screenshot(path=str(SHOTS / "live_countdown.png"))


def test_the_pages_telemetry_records_a_hidden_tab_and_the_dashboard_flags_it(viewer):
    from studies.storage.database import open_database

    page, live = viewer["page"], viewer["live"]
    session = live.record.session_id
    db = open_database(f"sqlite:///{viewer['data'] / 'dyad.db'}")

    def rows():
        return db.telemetry_of_session(session)

    try:
        wait_for(lambda: any(r.rtt_ms for r in rows()), timeout=30, what="a report with round trips")
        # The tab goes to the background: hidden (reported at once), then frozen for a while.
        page.evaluate(HIDE)
        wait_for(lambda: any(r.hidden for r in rows()), timeout=20, what="the report sent as the tab hid")
        cdp = page.context.new_cdp_session(page)
        cdp.send("Page.enable")
        cdp.send("Page.setWebLifecycleState", {"state": "frozen"})
        before = live.seconds_left()
        wait_for(lambda: live.seconds_left() <= before - 3.0, timeout=20, what="3 s of the session with the tab hidden")
        cdp.send("Page.setWebLifecycleState", {"state": "active"})
        page.evaluate(SHOW)
        hidden = wait_for(lambda: (h := sum(r.hidden_ms for r in rows())) >= 3000 and h, timeout=20,
                          what="the hidden time recorded")  # fmt: skip
        assert hidden < 60_000
        reports = rows()
        assert sum(r.inputs for r in reports) >= 2  # the drag's press and the button's click
        assert sum(r.frames for r in reports) > 0 and len({r.load_id for r in reports}) == 1

        # A reload is a second page load of the session page: its reports come with a new load id.
        assert page.reload().status == 200
        wait_for(lambda: len({r.load_id for r in rows()}) == 2, timeout=30, what="the reloaded page's report")
    finally:
        db.close()

    # The dashboard shows it with the experimenter's flag (here tab hidden > 10 %, DYAD_TELEMETRY_HIDDEN_FRACTION).
    board = viewer["browser"].new_page(viewport={"width": 1200, "height": 900})
    try:
        board.goto(viewer["base"] + "/dashboard")
        board.fill("#token", TOKEN)
        board.locator("#login button").click()
        row = board.locator("#telemetry tbody tr").first
        row.wait_for(timeout=30_000)
        hidden_cell = row.locator("td.hidden-time").inner_text()
        assert float(hidden_cell.split(" s")[0]) >= 3.0
        assert row.locator("td").nth(6).inner_text() == "1"  # reloads
        board.locator("#telemetry .flag", has_text="tab hidden").wait_for(timeout=10_000)
        board.locator("#telemetry").scroll_into_view_if_needed()
        board.screenshot(path=str(SHOTS / "dashboard_telemetry.png"), full_page=True)
    finally:
        board.close()
