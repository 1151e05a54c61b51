"""Assignment of study-link participants to the schedule's slots: cells stay balanced within ±1 with
simulated dropouts, abandoned slots are reclaimed after the timeout, and every decision is logged."""

from __future__ import annotations

import datetime as dt
from collections import Counter

import numpy as np
import pytest
from study_path_helpers import EXP, PROTOCOLS, consent_fields, join_and_consent, play_round, studio, wait_for

from studies.enrollment.assignment import SlotUse, cell_of, choose_slot
from studies.protocols.protocol import load_protocol
from studies.protocols.schedule import compile_schedule

T0 = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
TIMEOUT = 600.0  # [s]


def slots(name: str = "study_groups"):
    return compile_schedule(load_protocol(PROTOCOLS / f"{name}.toml")).participants


def simulate(seed: int, sequential: bool, dropout: float = 0.3):
    """Arrivals every ~minute; each newcomer completes (after 2-6 min) or drops out (is last seen part-way)."""
    rng = np.random.default_rng(seed)
    plan, now, people, history = slots(), T0, [], []
    while True:
        now += dt.timedelta(seconds=float(rng.exponential(60)))
        for p in people:
            if p["state"] == "running" and p["completes"] and p["end"] <= now:
                p["state"] = "completed"
        view = [
            SlotUse(p["id"], p["slot"], p["state"], min(now, p["seen"]), live=p["state"] == "running" and p["end"] > now
                    and p["completes"])
            for p in people
        ]  # fmt: skip
        decision = choose_slot(plan, view, now, TIMEOUT, sequential)
        for p in people:
            if p["id"] in decision.reclaimed:
                assert p["state"] == "running" and not p["completes"] and (now - p["seen"]).total_seconds() >= TIMEOUT
                p["state"] = "abandoned"
        if decision.reason == "full":
            return plan, people, history
        if decision.slot is None:
            continue
        holding = {p["slot"] for p in people if p["state"] in ("running", "completed")}
        assert decision.slot not in holding  # never two people on one slot
        duration = float(rng.uniform(120, 360))
        completes = bool(rng.random() > dropout)
        seen = now + dt.timedelta(seconds=duration if completes else float(rng.uniform(0, duration)))
        people.append(dict(id=len(people) + 1, slot=decision.slot, state="running", completes=completes,
                           end=now + dt.timedelta(seconds=duration), seen=seen))  # fmt: skip
        history.append((decision, Counter(cell_of(plan[p["slot"]]) for p in people if p["state"] == "completed")))


@pytest.mark.parametrize("seed", range(6))
def test_cells_fill_evenly_with_dropouts_and_every_dropout_is_replaced(seed):
    plan, people, history = simulate(seed, sequential=False)
    dropped = [p for p in people if not p["completes"]]
    assert dropped and all(p["state"] == "abandoned" for p in dropped)  # every dropout's slot was reclaimed
    completed = Counter(cell_of(plan[p["slot"]]) for p in people if p["state"] == "completed")
    assert completed == Counter(cell_of(s) for s in plan)  # the schedule's cells exactly, despite the dropouts
    for decision, _ in history:  # each newcomer went to a least-filled cell of the role being filled
        cells = {k: v for k, v in decision.cells.items() if k.startswith(decision.role)}
        open_cells = [c["completed"] + c["held"] for c in cells.values() if c["free"]]
        chosen = cells[f"{decision.role}/{decision.group}"]
        assert chosen["completed"] + chosen["held"] == min(open_cells)
    training_done = [i for i, (d, _) in enumerate(history) if d.role == "test"]
    assert all(history[i][0].role == "training" for i in range(training_done[0]))  # training slots first


@pytest.mark.parametrize("seed", range(4))
def test_one_at_a_time_completed_cells_stay_within_one(seed):
    plan, people, history = simulate(seed, sequential=True)
    for _, completed in history:
        counts = [completed.get(cell_of(s), 0) for s in plan if s.role == "training"]
        assert max(counts) - min(counts) <= 1
    assert [p["slot"] for p in people if p["state"] == "completed"] == list(range(len(plan)))  # in order


def test_a_full_or_busy_study_takes_nobody():
    plan = slots()
    done = [SlotUse(i + 1, s.index, "completed", T0) for i, s in enumerate(plan)]
    assert choose_slot(plan, done, T0, TIMEOUT).reason == "full"
    held = [SlotUse(i + 1, s.index, "running", T0, live=True) for i, s in enumerate(plan)]
    assert choose_slot(plan, held, T0 + dt.timedelta(hours=5), TIMEOUT).reason == "busy"  # live: never reclaimed


def test_over_http_abandoned_slots_are_reclaimed_and_every_decision_is_logged(tmp_path):
    with studio(tmp_path, 8910, slot_timeout_s=30.0) as client:
        service = client.app.state.study_participants
        now = [T0]
        service.clock = lambda: now[0]
        cookies = []
        for k in range(3):
            join_and_consent(client, "study_groups", pid=f"{k:024x}")
            cookies.append(client.cookies.get("dyad_study"))
            client.cookies.clear()
        now[0] = T0 + dt.timedelta(seconds=20)
        assert client.get("/study/study_groups/status", params={"token": cookies[1]}).status_code == 200  # seen
        now[0] = T0 + dt.timedelta(seconds=45)  # the first and the third were last seen 45 s ago: abandoned
        join_and_consent(client, "study_groups", pid=f"{9:024x}")
        db = service.records.db
        groups = {p.id: (p.code, p.group) for p in db.list_participants(1)}
        log = [(a.decision["kind"], a.decision.get("slot"), a.participant_id) for a in db.assignments_of(1)]
        assert [g for _, g in groups.values()] == ["novice", "experienced", "robotics", "novice"]
        assert [c for c, _ in groups.values()] == ["P01", "P02", "P03", "P01.2"]  # the first one's slot again
        assert log[:3] == [("assign", 0, 1), ("assign", 1, 2), ("assign", 2, 3)]
        assert sorted(log[3:5]) == [("reclaim", 0, 1), ("reclaim", 2, 3)] and log[5] == ("assign", 0, 4)
        r = client.get("/study/study_groups/instructions", params={"token": cookies[0]})
        assert r.status_code == 410 and "expired" in r.text
        assert client.get("/study/study_groups/instructions", params={"token": cookies[1]}).status_code == 200


def test_one_at_a_time_a_newcomer_waits_until_an_unwatched_session_is_abandoned(tmp_path):
    """study_path carries its learner across participants: one at a time. A live session nobody watches
    holds its slot only until the timeout; then the slot is reclaimed and that session stopped."""
    with studio(tmp_path, 8915, slot_timeout_s=30.0) as client:
        service = client.app.state.study_participants
        now = [T0]
        service.clock = lambda: now[0]
        join_and_consent(client, "study_path", pid=f"{1:024x}")
        viewer = client.post("/study/study_path/session").json()["viewer"]
        sid = viewer.split("/")[2].split("?")[0]
        live = client.app.state.registry.get(sid).live
        first = client.cookies.get("dyad_study")
        client.cookies.clear()
        page = client.get("/study/study_path/join")
        body = {"accept": True, **consent_fields(page.text)}
        r = client.post("/study/study_path/consent", json=body)
        assert r.status_code == 503 and r.headers["retry-after"] == "60" and "try again" in r.json()["detail"]
        now[0] = T0 + dt.timedelta(seconds=31)  # the first participant's viewer never connected, 31 s ago
        r = client.post("/study/study_path/consent", json=body)
        assert r.status_code == 201, r.text
        assert wait_for(lambda: not live.alive, what="the abandoned session to stop")
        db = service.records.db
        log = [(a.decision["kind"], a.decision.get("reason"), a.decision.get("slot")) for a in db.assignments_of(1)]
        assert log == [("assign", "assigned", 0), ("assign", "busy", None), ("reclaim", None, 0),
                       ("assign", "assigned", 0)]  # fmt: skip
        assert [p.code for p in db.list_participants(1)] == ["P01", "P01.2"]
        viewer = client.post("/study/study_path/session").json()["viewer"]
        second = client.app.state.registry.get(viewer.split("/")[2].split("?")[0])
        assert second.participant == "P01.2" and second.live.status()["study"]["participant"] == "P01.2"
        assert second.live.record.mcap_path.name.endswith("_P01.2_s2.mcap")
        client.post(f"/api/sessions/{second.id}/stop", headers=EXP)
        assert client.get("/study/study_path/session", params={"token": first}).status_code == 410


def test_a_full_study_says_so_at_its_link(tmp_path):
    with studio(tmp_path, 8925) as client:
        join_and_consent(client, "study_single")
        viewer = client.post("/study/study_single/session").json()["viewer"]
        sid, token = viewer.split("/")[2].split("?")[0], viewer.split("token=")[1]
        play_round(client, sid, token)
        assert wait_for(lambda: client.get("/study/study_single/status").json()["completion_code"], what="the code")
        r = client.get("/study/study_single/join", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].endswith("/complete")  # the one who took part
        client.cookies.clear()
        page = client.get("/study/study_single/join", headers={"Accept": "text/html"})
        assert page.status_code == 409 and "all the participants it needs" in page.text  # a newcomer
        consent = load_protocol(PROTOCOLS / "study_single.toml").consent
        body = {"accept": True, "version": consent.version, "text_hash": consent.text_hash}
        r = client.post("/study/study_single/consent", json=body)
        assert r.status_code == 409 and "all the participants it needs" in r.json()["detail"]
        log = [a.decision["reason"] for a in client.app.state.study_participants.records.db.assignments_of(1)]
        assert log == ["assigned", "full"]
