"""The report's tables: one tidy row per episode (written as episodes.csv) and one row per session.

Columns are documented in docs/report.md; the counts of inputs and decisions are the messages of the
session's recording that fall within the episode's span on the session's timeline, (start, end].
"""

from __future__ import annotations

import bisect
import csv
from pathlib import Path
from typing import Any

from studies.report.data import SessionData, StudyData

EPISODE_COLUMNS = (
    "study_id", "study", "protocol", "protocol_version", "protocol_hash",
    "participant", "role", "group", "profile",
    "session", "session_status", "seed",
    "episode", "phase", "phase_episode", "exploration",
    "outcome", "success", "reward", "started_at_s", "ended_at_s", "duration_s",
    "human_inputs", "learner_decisions", "learner_rewards", "task_reward", "object_x", "object_y",
)  # fmt: skip

SESSION_COLUMNS = (
    "session", "participant", "role", "group", "profile", "status", "episodes",
    "successes", "judged", "total_reward", "duration_s", "human_inputs", "learner_decisions", "recording",
)  # fmt: skip


EPS = 1e-6  # [s]: far below a control step, far above the recording's nanosecond rounding


def _count(times: list[float], start: float, end: float) -> int:
    """Messages in (start, end]: a step's messages carry the time after it, so one at an episode's start
    time belongs to the episode before (a continuing episode starts where the last one ended)."""
    return bisect.bisect_right(times, end + EPS) - bisect.bisect_right(times, start + EPS)


def _episode_starts(session: SessionData) -> dict[tuple[str, int], dict[str, Any]]:
    """(phase, phase episode) -> the details of its episode_start event (exploration on or off)."""
    out = {}
    for _t, event in session.events:
        if event.get("event") == "episode_start":
            out[(event.get("phase", ""), int(event.get("trial", -1)))] = event.get("details") or {}
    return out


def episode_rows(study: StudyData) -> list[dict[str, Any]]:
    """One row per episode in the database, in session then episode order."""
    rows = []
    s = study.study
    for session in study.sessions:
        p, srow = session.participant, session.session
        decision_times = [t for t, _ in session.decisions]
        reward_times = [
            t for t, d in session.decisions for e in d.get("events", ()) if e.get("event") == "reward"
        ]  # fmt: skip
        starts = _episode_starts(session)
        for ep in session.episodes:
            end = ep.ended_at_sim if ep.ended_at_sim is not None else ep.started_at_sim
            phase_episode = ep.data.get("phase_episode")
            start_event = starts.get((ep.phase, phase_episode if phase_episode is not None else -1), {})
            position = ep.data.get("object_position") or [None, None]
            recorded = session.recorded
            rows.append(
                {
                    "study_id": s.id,
                    "study": s.name,
                    "protocol": s.protocol_name,
                    "protocol_version": s.protocol_version,
                    "protocol_hash": s.protocol_hash,
                    "participant": p.code,
                    "role": p.role,
                    "group": p.group or "",
                    "profile": p.profile or "",
                    "session": srow.id,
                    "session_status": srow.status,
                    "seed": srow.seed,
                    "episode": ep.index,
                    "phase": ep.phase,
                    "phase_episode": phase_episode,
                    "exploration": ep.data.get("exploration", start_event.get("exploration")),
                    "outcome": ep.outcome,
                    "success": ep.success,
                    "reward": ep.reward,
                    "started_at_s": ep.started_at_sim,
                    "ended_at_s": ep.ended_at_sim,
                    "duration_s": end - ep.started_at_sim,
                    "human_inputs": _count(session.input_times, ep.started_at_sim, end) if recorded else None,
                    "learner_decisions": _count(decision_times, ep.started_at_sim, end) if recorded else None,
                    "learner_rewards": _count(reward_times, ep.started_at_sim, end) if recorded else None,
                    "task_reward": ep.data.get("task_reward"),
                    "object_x": position[0],
                    "object_y": position[1],
                }
            )
    return rows


def session_rows(study: StudyData, episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for session in study.sessions:
        mine = [r for r in episodes if r["session"] == session.session.id]
        judged = [r for r in mine if r["success"] is not None]
        p = session.participant
        rows.append(
            {
                "session": session.session.id,
                "participant": p.code,
                "role": p.role,
                "group": p.group or "",
                "profile": p.profile or "",
                "status": session.session.status,
                "episodes": len(mine),
                "successes": sum(bool(r["success"]) for r in judged),
                "judged": len(judged),
                "total_reward": sum(r["reward"] for r in mine),
                "duration_s": sum(r["duration_s"] for r in mine),
                "human_inputs": len(session.input_times) if session.recorded else None,
                "learner_decisions": len(session.decisions) if session.recorded else None,
                "recording": session.mcap.name if session.recorded and session.mcap else session.recording_note,
            }
        )
    return rows


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return value


def write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: _cell(row[c]) for c in columns})
    return path
