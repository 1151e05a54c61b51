"""`export_bids`: sessions as a BIDS-style behavioural dataset.

    dataset_description.json
    participants.tsv, participants.json           pseudonymised codes, groups (conditions), roles, profiles
    sub-<code>/beh/sub-<code>_task-<task>[_run-<n>]_events.tsv + .json   onset, duration, trial_type, ...
    sub-<code>/beh/sub-<code>_task-<task>[_run-<n>]_beh.tsv + .json      one row per episode

BIDS labels are alphanumeric: the task label is the protocol's name without its other characters
(`pick_and_place` -> `pickandplace`; TaskName in the sidecars keeps the name); a participant's label is
the study's code (P01), prefixed by the study's id (`st2P01`) when a sweep holds several studies; `run-`
appears when a participant has several sessions.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from studies.export.bids_events import EVENT_COLUMNS, GESTURES, session_events
from studies.export.source import ExportSource, SessionSource

BIDS_VERSION = "1.10.0"
PARTICIPANT_COLUMNS = ("participant_id", "group", "condition", "role", "profile", "sessions")
BEH_COLUMNS = ("episode", "phase", "phase_episode", "onset", "duration", "outcome", "success", "reward", "session")

PARTICIPANTS_JSON = {
    "participant_id": {"Description": "Pseudonymised code of the participant within the study (no personal data)."},
    "group": {"Description": "The protocol's group the participant was assigned to (counterbalancing); n/a if none."},
    "condition": {"Description": "The session's condition as recorded (the group, or n/a)."},
    "role": {"Description": "training, test or pilot (the experimenter's own session)."},
    "profile": {"Description": "The simulated participant's profile; n/a for a real person."},
    "sessions": {"Description": "Sessions of this participant in the export."},
}
BEH_JSON = {
    "episode": {"Description": "Episode (round) within the session, from 0."},
    "phase": {"Description": "The protocol's phase the episode belongs to."},
    "phase_episode": {"Description": "Episode within its phase, from 0."},
    "onset": {"Description": "Start on the session's timeline.", "Units": "s"},
    "duration": {"Description": "Simulated duration of the episode.", "Units": "s"},
    "outcome": {"Description": "How the episode ended (the learner's or the judge's word, or timeout)."},
    "success": {"Description": "Whether the outcome is a success; n/a where not judged."},
    "reward": {"Description": "The episode's accumulated reward (the learner's)."},
    "session": {"Description": "The studio's session key <study id>-<session id>."},
}


def _label(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "", text) or "x"


def _tsv_value(v: Any) -> str:
    if v is None or v == "":
        return "n/a"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v).replace("\t", " ").replace("\n", " ")


def _write_tsv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["\t".join(columns)] + ["\t".join(_tsv_value(r.get(c)) for c in columns) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


def _labels(source: ExportSource) -> dict[tuple[int, str], str]:
    studies = {s.study.id for s in source.sessions}
    return {
        (s.study.id, s.participant.code): _label(
            s.participant.code if len(studies) == 1 else f"st{s.study.id}{s.participant.code}"
        )
        for s in source.sessions
    }


def export_bids(source: ExportSource, out: Path) -> dict[str, Any]:
    """Write the dataset into `out`; returns dataset_description.json's content."""
    name, digest = source.protocol_name, source.protocol_hash
    task = _label(name)
    labels = _labels(source)
    by_person: dict[str, list[SessionSource]] = {}
    for s in source.sessions:
        by_person.setdefault(labels[(s.study.id, s.participant.code)], []).append(s)
    description = {
        "Name": f"Dyad Studio: {name}",
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "GeneratedBy": [{"Name": "Dyad Studio", "Description": "dyad export --format bids"}],
        "ProtocolName": name,
        "ProtocolHash": digest,
        "Studies": sorted({s.study.name for s in source.sessions}),
    }
    _write_json(out / "dataset_description.json", description)
    people = []
    for label, sessions in by_person.items():
        p = sessions[0].participant
        people.append({"participant_id": f"sub-{label}", "group": p.group, "condition": p.group, "role": p.role,
                       "profile": p.profile, "sessions": len(sessions)})  # fmt: skip
        for run, s in enumerate(sessions, start=1):
            run_part = f"_run-{run}" if len(sessions) > 1 else ""
            stem = out / f"sub-{label}" / "beh" / f"sub-{label}_task-{task}{run_part}"
            _write_tsv(stem.with_name(stem.name + "_events.tsv"), EVENT_COLUMNS, session_events(s))
            _write_json(stem.with_name(stem.name + "_events.json"), _events_json(name, digest))
            _write_tsv(stem.with_name(stem.name + "_beh.tsv"), BEH_COLUMNS, _episode_rows(s))
            _write_json(stem.with_name(stem.name + "_beh.json"), {"TaskName": name, **BEH_JSON})
    _write_tsv(out / "participants.tsv", PARTICIPANT_COLUMNS, people)
    _write_json(out / "participants.json", PARTICIPANTS_JSON)
    return description


def _episode_rows(s: SessionSource) -> list[dict[str, Any]]:
    return [
        {"episode": e.index, "phase": e.phase, "phase_episode": (e.data or {}).get("phase_episode"),
         "onset": e.started_at_sim, "duration": (e.ended_at_sim or e.started_at_sim) - e.started_at_sim,
         "outcome": e.outcome, "success": e.success, "reward": float(e.reward), "session": s.key}
        for e in s.episodes
    ]  # fmt: skip


def _events_json(name: str, digest: str) -> dict[str, Any]:
    return {
        "TaskName": name,
        "ProtocolHash": digest,
        "onset": {"Description": "Time on the session's timeline (its recording's clock).", "Units": "s"},
        "duration": {"Description": "To the event's end (a release, a hidden card, an episode's end); 0 if instant.",
                     "Units": "s"},
        "trial_type": {"Description": "What happened.", "Levels": {
            "episode": "A round of the protocol, from its start to its end; value: its outcome.",
            "outcome": "A round's end; value: its outcome.",
            "grab": "The person holds a body (value) until the release; intervention: the body is the robot's "
                    "(kinesthetic teaching).",
            "card": "The person shows the card (value: its colour) until it is hidden: the human reward.",
            "press": "The person presses a button (value), e.g. the gripper's.",
            "presence": "The person steps up to the table or away (value).",
            "gesture": "The robot's gesture (value): " + "; ".join(f"{k}: {v}" for k, v in GESTURES.items()) + ".",
        }},
        "value": {"Description": "The event's object: an outcome, a body, a colour, a button, a gesture."},
        "phase": {"Description": "The protocol's phase the event happened in."},
        "episode": {"Description": "The episode (round) within the session, from 0."},
        "intervention": {"Description": "For grabs: whether the person held the robot (true) or an object."},
        "by": {"Description": "Who gave the event: participant, session (letting go at a round's end) or robot."},
    }  # fmt: skip
