"""A session's events as BIDS rows (onset, duration, trial_type, ...), from its episodes and recording.

trial_type: `episode` (a round, start to end), `outcome` (its end), `grab` (a hold of a body, from the
grab to its release; `intervention` when the body is the robot's: kinesthetic teaching), `card` (the
white card shown, to when it is hidden), `press` (a button), `presence` (the person steps in or out),
`gesture` (the robot's gaze at the person or the object, or its reach towards the object: seed 000).
Drags, many a second while a hand moves, are not events: the Parquet export has them tick by tick.
"""

from __future__ import annotations

from typing import Any

from studies.export.frames import free_objects
from studies.export.source import SessionSource
from studies.recording import channels as ch
from studies.recording.reader import SessionReader

EVENT_COLUMNS = ("onset", "duration", "trial_type", "value", "phase", "episode", "intervention", "by")
GESTURES = {"st_human": "gaze at the person", "st_obj": "gaze at the object", "rg_obj": "reach for the object"}


def _row(onset: float, duration: float, trial_type: str, value: Any = "n/a", **more: Any) -> dict[str, Any]:
    row = {"onset": onset, "duration": duration, "trial_type": trial_type, "value": value, "phase": "n/a",
           "episode": "n/a", "intervention": "n/a", "by": "participant"}  # fmt: skip
    row.update(more)
    return row


def session_events(s: SessionSource) -> list[dict[str, Any]]:
    """Every event of one session in onset order (ties in the order they happened). Only discrete events
    are held: a session has a few per second at most, whatever its length."""
    rows = []
    for e in s.episodes:
        end = e.ended_at_sim if e.ended_at_sim is not None else e.started_at_sim
        rows.append(
            _row(e.started_at_sim, end - e.started_at_sim, "episode", e.outcome, phase=e.phase, episode=e.index)
        )
        rows.append(_row(end, 0.0, "outcome", e.outcome, phase=e.phase, episode=e.index))
    with SessionReader(s.mcap) as reader:
        objects = free_objects(reader.metadata().get("scenario", ""))
        open_grab: dict[str, Any] | None = None
        open_card: dict[str, Any] | None = None
        for msg in reader.messages([ch.TOPIC_HUMAN_INPUTS, ch.TOPIC_LEARNER_DECISIONS]):
            d = msg.data
            if msg.topic == ch.TOPIC_LEARNER_DECISIONS:
                action = (d.get("details") or {}).get("action")
                if action in GESTURES:
                    rows.append(_row(msg.t, 0.0, "gesture", action, by="robot"))
                continue
            kind, by = d.get("kind"), d.get("by", "participant")
            if kind == "grab":
                body = d.get("body", "")
                open_grab = _row(msg.t, 0.0, "grab", body, intervention=body not in objects, by=by)
                rows.append(open_grab)
            elif kind == "release" and open_grab is not None:
                open_grab["duration"] = msg.t - open_grab["onset"]
                open_grab = None
            elif kind == "show_card":
                open_card = _row(msg.t, 0.0, "card", d.get("colour", "white"), by=by)
                rows.append(open_card)
            elif kind == "hide_card" and open_card is not None:
                open_card["duration"] = msg.t - open_card["onset"]
                open_card = None
            elif kind == "press":
                rows.append(_row(msg.t, 0.0, "press", d.get("button", ""), by=by))
            elif kind == "presence":
                rows.append(_row(msg.t, 0.0, "presence", "present" if d.get("present") else "absent", by=by))
    _place(rows, [(e.started_at_sim, e) for e in s.episodes])
    return sorted(rows, key=lambda r: r["onset"])  # stable: ties keep the order they happened in


def _place(rows: list[dict[str, Any]], starts: list[tuple[float, Any]]) -> None:
    """Each input and gesture gets the phase and episode it happened in."""
    from studies.export.frames import episode_of

    times = [t for t, _ in starts]
    for r in rows:
        if r["trial_type"] in ("episode", "outcome") or not starts:
            continue
        e = starts[episode_of(times, r["onset"], 0)][1]
        r["phase"], r["episode"] = e.phase, e.index
