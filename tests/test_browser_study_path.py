"""The whole participant path in a real headless Chromium — study link, consent, instructions, the live 3D
session (three rounds, one reload on the way), the completion code — and the experimenter's dashboard.

A real uvicorn serves the studio on a free 127.0.0.1 port (as in test_browser_live.py). The 3D viewer is
loaded twice (the first visit and the reload); the other pages are light HTML. Screenshots go to
docs/screenshots/study_consent.png, study_completion.png and dashboard.png.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import httpx
import pytest
from browser_support import BROWSER_MARKS, launch_browser, serve_studio
from study_path_helpers import EXP, PID, PROTOCOLS, TOKEN, wait_for

SHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"
VIEWPORT = {"width": 1000, "height": 650}
STUDY = "study_path"

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def studio():
    with serve_studio(
        experimenter_token=TOKEN, data_dir=tempfile.mkdtemp(), viser_port_start=0, protocol_dir=PROTOCOLS
    ) as served:
        yield served


@pytest.fixture(scope="module")
def browser():
    with launch_browser() as b:
        yield b


def status(base: str, sid: str) -> dict:
    return httpx.get(f"{base}/api/sessions/{sid}", headers=EXP, timeout=10).json()["status"]


def test_a_participant_goes_from_the_link_to_the_completion_code(studio, browser):
    base, app = studio
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    try:
        page.goto(f"{base}/study/{STUDY}/join?PROLIFIC_PID={PID}&STUDY_ID=st-1&SESSION_ID=se-1")
        page.get_by_text("Consent form, version 2").wait_for()
        assert page.locator("#accept").is_disabled()  # not before the box is ticked
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / "study_consent.png"))
        page.locator("#agree").check()
        page.locator("#accept").click()
        page.get_by_text("Watch the robot move its arm.").wait_for()
        assert page.url.endswith(f"/study/{STUDY}/instructions")

        page.get_by_role("button", name="Start the session").click()
        page.wait_for_url("**/s/*", timeout=30_000)  # the live 3D session (first viewer load)
        sid = page.url.split("/s/")[1].split("?")[0]
        live = app.state.registry.get(sid).live
        for k in range(3):
            page.get_by_role("button", name="Start the round").wait_for(timeout=30_000)
            if k == 1:  # a reload mid-session comes back to the same session, where it was (second load)
                t = status(base, sid)["sim_time"]
                page.reload()
                page.get_by_role("button", name="Start the round").wait_for(timeout=30_000)
                assert page.url.split("/s/")[1].split("?")[0] == sid and status(base, sid)["sim_time"] == t
            wait_for(lambda: status(base, sid)["viewer_clients"] == 1, what="the viewer client")
            page.get_by_role("button", name="Start the round").click()
            wait_for(lambda k=k: len(status(base, sid)["study"]["results"]) > k, 30, f"round {k + 1} to end")
        page.get_by_role("link", name="Continue to the completion page").click(timeout=30_000)
        page.wait_for_url(f"**/study/{STUDY}/complete", timeout=30_000)
        page.locator("#completion-code").wait_for(state="visible", timeout=20_000)
        code = page.locator("#completion-code").inner_text()
        page.screenshot(path=str(SHOTS / "study_completion.png"))
        db = app.state.registry.records.db
        (enrollment,) = db.enrollments_of(1)
        assert enrollment.completion_code == code and len(code) == 8 and enrollment.state == "completed"
        session = db.list_sessions(1)[-1]
        assert session.status == "completed" and live.record.session_id == session.id
        (person,) = db.list_participants(1)
        assert (person.prolific_pid, person.study_id_ext, person.session_id_ext) == (PID, "st-1", "se-1")
    finally:
        context.close()


def test_the_dashboard_shows_studies_live_sessions_participants_and_curves(studio, browser):
    base, app = studio
    r = httpx.post(f"{base}/api/sessions", json={"protocol": STUDY, "participant": 1, "paced": True, "start": True},
                   headers=EXP, timeout=30)  # fmt: skip
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    try:
        page.goto(f"{base}/dashboard")
        page.locator("#token").fill(TOKEN)
        page.locator("#login button").click()
        page.locator("#live tbody tr").first.wait_for()
        page.locator("#participants tbody tr").first.wait_for()
        wait_for(lambda: page.locator("#curve").get_attribute("data-points") == "3", what="the curve's points")
        assert page.locator("#curve").get_attribute("data-series") == "2"  # P01's 3 rounds, the pilot's none yet
        assert page.locator("#curve canvas").count() == 1 and "P01 s1" in page.locator("#curve .u-legend").inner_text()
        assert sid in page.locator("#live").inner_text() and "P02" in page.locator("#live").inner_text()
        people = page.locator("#participants").inner_text()
        assert "P01" in people and PID in people and "v2" in people
        assert f"/study/{STUDY}/join" in page.locator("#studies").inner_text()
        review = page.locator("#participants a.review").first  # P01's finished session opens for review
        href = review.get_attribute("href")
        assert href.startswith("/review/") and "token=" in href
        r = httpx.get(f"{base}{href}", timeout=30)
        assert r.status_code == 200 and "/review/" in r.text, r.text[:200]
        page.get_by_role("button", name="pause", exact=True).first.click()
        wait_for(lambda: status(base, sid)["state"] == "paused", what="the pause from the dashboard")
        page.wait_for_timeout(2500)  # the table's next refresh shows it
        page.screenshot(path=str(SHOTS / "dashboard.png"), full_page=True)
        page.get_by_role("button", name="stop", exact=True).first.click()
        wait_for(lambda: status(base, sid)["state"] == "stopped", what="the stop from the dashboard")
    finally:
        page.close()
