"""report.html: one self-contained page (figures embedded as data URIs, each also linked as its file), from the
Jinja2 template report.html beside this module, autoescaped."""

from __future__ import annotations

import base64
import functools
from collections import Counter
from pathlib import Path
from typing import Any

import jinja2

from studies.report.answers import SUMMARY_COLUMNS, answer_rows, answer_summary
from studies.report.chance import Chance
from studies.report.data import StudyData
from studies.report.stats import rate_of
from studies.report.telemetry import TABLE as TELEMETRY_TABLE
from studies.report.telemetry import TelemetryThresholds
from studies.report.telemetry import table_rows as telemetry_rows

MIME = {".png": "image/png", ".svg": "image/svg+xml"}
EPISODE_TABLE = ("participant", "session", "episode", "phase", "phase_episode", "outcome", "success", "reward",
                 "duration_s", "human_inputs", "learner_decisions")  # fmt: skip
PHASE_TABLE = ("phase", "episodes", "outcomes", "mean_reward", "success", "success_rate", "wilson_95", "chance",
               "above_chance")  # fmt: skip


def cell(value: Any) -> str:
    """A table cell's text: blank for None, floats to 4 significant digits (Jinja2 escapes it)."""
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def numeric(value: Any) -> bool:
    """Right-aligned in a table: ints and floats, not bools."""
    return isinstance(value, int | float) and not isinstance(value, bool)


@functools.cache
def _template() -> jinja2.Template:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(Path(__file__).parent),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    env.filters["cell"], env.tests["numeric"] = cell, numeric
    return env.get_template("report.html")


def phase_rows(episodes: list[dict[str, Any]], chances: dict[str, Chance]) -> list[dict[str, Any]]:
    """Per phase: episodes, outcomes, mean reward, success rate with its Wilson interval, and the phase's
    chance level (from the protocol) with whether the interval lies above it."""
    out = []
    for phase in dict.fromkeys(r["phase"] for r in episodes):
        mine = [r for r in episodes if r["phase"] == phase]
        rate = rate_of(phase, [r["success"] for r in mine])
        level = chances[phase].level if phase in chances else None
        outcomes = Counter(r["outcome"] for r in mine)
        out.append(
            {
                "phase": phase,
                "episodes": len(mine),
                "outcomes": ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())),
                "mean_reward": sum(r["reward"] for r in mine) / len(mine),
                "success": f"{rate.successes}/{rate.n}" if rate.n else "not judged",
                "success_rate": rate.rate if rate.n else None,
                "wilson_95": f"{rate.low:.2f}-{rate.high:.2f}" if rate.n else "",
                "chance": f"{level:.3g}" if level is not None else ("none" if phase in chances else "unknown"),
                "above_chance": ("yes" if rate.low > level else "no") if rate.n and level is not None else "",
            }
        )
    return out


def chance_notes(episodes: list[dict[str, Any]], chances: dict[str, Chance]) -> list[str]:
    """Why each phase of the study has the chance level it has (one line a phase), or that none is known."""
    phases = dict.fromkeys(r["phase"] for r in episodes)
    if not chances:
        return ["Chance levels: unknown (the study's protocol file is not at hand with the same hash)."]
    return [f"{phase}: {chances[phase].describe()}" for phase in phases if phase in chances]


def figure(path: Path, caption: str, base: Path) -> dict[str, str]:
    """A figure for the page: embedded as a data URI, and linked as its file."""
    rel = path.relative_to(base).as_posix()
    data = base64.b64encode(path.read_bytes()).decode()
    return {"stem": path.stem, "caption": caption, "rel": rel, "mime": MIME[path.suffix], "data": data}


def readable(value: Any) -> Any:
    """A summary value as a reader wants it: numbers and text as they are, a list as its items joined by
    commas, a map as `key: value` pairs, nested the same way (no Python reprs)."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None or isinstance(value, int | float | str):
        return value
    if isinstance(value, dict):
        return "; ".join(f"{k}: {_part(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_part(v) for v in value)
    return str(value)


def _part(value: Any) -> str:
    if isinstance(value, dict | list | tuple):
        return f"({readable(value)})" if value else "none"
    return cell(readable(value))


def key_results(summary: dict[str, Any] | None) -> list[dict[str, Any]]:
    """summary.json's results, by key, readable (long lists and maps left to the file)."""
    if not summary:
        return []
    skip = {"phases", "episodes", "boundary_data", "summary_version"}
    return [
        {"key": k, "value": readable(v)}
        for k, v in sorted(summary.items())
        if k not in skip and not (isinstance(v, list | dict) and len(str(v)) > 300)
    ]


def render(
    study: StudyData,
    episodes: list[dict[str, Any]],
    sessions: list[dict[str, Any]],
    figures: list[tuple[Path, str]],
    base: Path,
    session_columns: tuple[str, ...],
    chances: dict[str, Chance],
    telemetry: TelemetryThresholds | None = None,
) -> str:
    s = study.study
    info = [
        {"": "study", "value": f"{s.name} (id {s.id})"},
        {"": "protocol", "value": s.protocol_name},
        {"": "protocol version", "value": s.protocol_version},
        {"": "protocol hash", "value": s.protocol_hash},
        {"": "learner", "value": study.learner or "(mixed or unknown)"},
        {"": "sessions", "value": len(study.sessions)},
        *([{"": "pilot sessions left out", "value": study.pilots_left_out}] if study.pilots_left_out else []),
        {"": "episodes", "value": len(episodes)},
        {"": "source", "value": str(study.source)},
    ]
    return _template().render(
        name=s.name, info=info, phases=phase_rows(episodes, chances), phase_columns=PHASE_TABLE,
        chance_notes=chance_notes(episodes, chances),
        key_results=key_results(study.summary), figures=[figure(path, caption, base) for path, caption in figures],
        sessions=sessions, session_columns=session_columns, episodes=episodes, episode_columns=EPISODE_TABLE,
        answers=answer_summary(answer_rows(s, study.answers)), answer_columns=SUMMARY_COLUMNS,
        telemetry=telemetry_rows(study.telemetry, telemetry), telemetry_columns=TELEMETRY_TABLE,
    )  # fmt: skip
