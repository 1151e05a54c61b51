"""A Prolific participant in a real headless Chromium, from the study link (PROLIFIC_PID, STUDY_ID,
SESSION_ID) through a questionnaire before the session (a reload keeps the answers given), one round of
the live 3D session, Godspeed and NASA-TLX after it, to the completion page, which sends them to the
protocol's completion URL with the study-wide code once everything is committed; the answers are then in
answers.csv and on the dashboard. Prolific's completion URL is served by the test itself (Playwright answers requests to
app.prolific.com: no internet is reached). Screenshots: docs/screenshots/study_questionnaire.png,
study_tlx.png, study_redirect.png, study_error.png, dashboard_answers.png.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import pytest
from browser_support import BROWSER_MARKS, launch_browser, serve_studio
from study_path_helpers import PID, PROTOCOLS, TOKEN, wait_for

SHOTS = Path(__file__).resolve().parent.parent / "docs" / "screenshots"
VIEWPORT = {"width": 1000, "height": 760}
STUDY = "study_prolific"
DONE = "https://app.prolific.com/submissions/complete?cc=C1DYAD42"

pytestmark = BROWSER_MARKS


@pytest.fixture(scope="module")
def studio():
    data = tempfile.mkdtemp()
    with serve_studio(experimenter_token=TOKEN, data_dir=data, viser_port_start=0, protocol_dir=PROTOCOLS) as s:
        yield (*s, Path(data))


@pytest.fixture(scope="module")
def browser():
    with launch_browser() as b:
        yield b


def answer_every_point_item(page, value: str) -> None:
    for fieldset in page.locator("fieldset.item").all():
        fieldset.locator(f'input[value="{value}"]').check()


def test_a_prolific_participant_goes_from_the_link_to_the_completion_redirect(studio, browser):
    base, app, data = studio
    context = browser.new_context(viewport=VIEWPORT)
    prolific = []
    context.route("https://app.prolific.com/**", lambda route: (prolific.append(route.request.url), route.fulfill(
        status=200, content_type="text/html", body="<h1>Prolific (served by the test)</h1>")))  # fmt: skip
    page = context.new_page()
    try:
        page.goto(f"{base}/study/{STUDY}/join?PROLIFIC_PID={PID}&STUDY_ID=st-7&SESSION_ID=se-7")
        assert page.locator("h1").inner_text() == "Working with a robot arm"
        page.locator("#agree").check()
        page.locator("#accept").click()
        page.wait_for_url(f"**/study/{STUDY}/questionnaire")
        assert page.locator("#heading").inner_text() == "About you"
        page.locator('input[name="age"]').fill("34")
        page.locator('#item-robots_before input[value="once or twice"]').check()
        page.locator('#item-devices input[value="touchpad"]').check()
        wait_for(lambda: page.locator("form").get_attribute("data-saved") == "3", what="the drafts saved")
        page.reload()  # the answers given so far come back
        assert page.locator('#item-robots_before input[value="once or twice"]').is_checked()
        assert page.locator('#item-devices input[value="touchpad"]').is_checked()
        assert page.locator('input[name="age"]').input_value() == "34"
        page.locator("#submit").click()  # one required item unanswered: the page says which
        page.locator("#error-expect").get_by_text("this question needs an answer").wait_for()
        assert page.locator("#item-expect").get_attribute("class") == "item invalid"
        page.locator('#item-expect input[value="4"]').check()
        page.locator('textarea[name="comments"]').fill("I use a trackball.")
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / "study_questionnaire.png"), full_page=True)
        page.locator("#submit").click()
        page.wait_for_url(f"**/study/{STUDY}/instructions")

        page.get_by_role("button", name="Start the session").click()
        page.wait_for_url("**/s/*", timeout=30_000)
        sid = page.url.split("/s/")[1].split("?")[0]
        live = app.state.registry.get(sid).live
        page.get_by_role("button", name="Start the round").wait_for(timeout=30_000)
        wait_for(lambda: live.status()["viewer_clients"] == 1, what="the viewer client")
        page.get_by_role("button", name="Start the round").click()
        page.get_by_role("link", name="Continue to the completion page").click(timeout=60_000)
        page.wait_for_url(f"**/study/{STUDY}/questionnaire", timeout=30_000)  # the blocks after the session
        assert page.locator("#heading").inner_text() == "Your impression of the robot"
        assert page.locator("fieldset.item").count() == 24
        answer_every_point_item(page, "4")
        page.locator("#submit").click()
        page.locator("#heading").get_by_text("How demanding was the task?").wait_for()
        assert page.locator("fieldset.item").count() == 6
        answer_every_point_item(page, "35")
        page.screenshot(path=str(SHOTS / "study_tlx.png"), full_page=True)
        page.locator("#submit").click()

        page.wait_for_url(f"**/study/{STUDY}/complete")
        page.locator("#completion-code").wait_for(state="visible", timeout=30_000)
        assert page.locator("#completion-code").inner_text() == "C1DYAD42"
        assert page.locator("#completion-link").get_attribute("href") == DONE  # the fallback link
        page.screenshot(path=str(SHOTS / "study_redirect.png"))
        page.wait_for_url(DONE, timeout=20_000)  # and the redirect itself
        assert prolific == [DONE] and "Prolific" in page.locator("h1").inner_text()

        db = app.state.registry.records.db
        (enrollment,) = db.enrollments_of(1)
        assert enrollment.state == "completed"  # the redirect came after the durable commit
        from studies.report.build import build_report

        build_report(data, data / "report-test", study=1)
        with open(data / "report-test" / "answers.csv") as f:
            rows = list(csv.DictReader(f))
        mine = {(r["questionnaire"], r["item"]): r["value"] for r in rows}
        assert mine[("about_you", "age")] == "34" and mine[("about_you", "devices")] == "touchpad"
        assert mine[("godspeed", "likeability_1")] == "4" and mine[("workload", "frustration")] == "35"
        assert len(rows) == 5 + 24 + 6 and {r["participant"] for r in rows} == {"P01"}

        board = context.new_page()  # the experimenter sees the answers and the blocks' scores
        board.goto(f"{base}/dashboard")
        board.locator("#token").fill(TOKEN)
        board.locator("#login button").click()
        board.locator("#studies tbody tr", has_text=STUDY).get_by_role("button", name="open").click()
        board.locator('#answers tr[data-questionnaire="workload"]').wait_for()
        assert board.locator("#answers tbody tr").count() == 3
        assert "likeability 4" in board.locator('#answers tr[data-questionnaire="godspeed"]').inner_text()
        assert "raw_tlx 35" in board.locator('#answers tr[data-questionnaire="workload"]').inner_text()
        assert "age: 34" in board.locator('#answers tr[data-questionnaire="about_you"]').inner_text()
        board.locator("#answers").screenshot(path=str(SHOTS / "dashboard_answers.png"))
    finally:
        context.close()


def test_a_bad_prolific_id_shows_a_page_in_the_studys_style(studio, browser):
    base, _, _ = studio
    page = browser.new_page(viewport={"width": 900, "height": 420})
    try:
        r = page.goto(f"{base}/study/{STUDY}/join?PROLIFIC_PID=not%20an%20id!&STUDY_ID=st-8&SESSION_ID=se-8")
        assert r.status == 422 and page.locator("h1").inner_text() == "This link is not valid"
        assert page.locator("#study-title").inner_text() == "Working with a robot arm"
        assert "PROLIFIC_PID" in page.locator("#message").inner_text() and "not an id" not in page.content()
        page.screenshot(path=str(SHOTS / "study_error.png"))
    finally:
        page.close()
