"""report.html: one self-contained page (figures embedded as data URIs, each also linked as its file)."""

from __future__ import annotations

import base64
import html
from collections import Counter
from pathlib import Path
from typing import Any

from studies.report.data import StudyData
from studies.report.stats import RANDOM_BASELINE, rate_of

MIME = {".png": "image/png", ".svg": "image/svg+xml"}
EPISODE_TABLE = ("participant", "session", "episode", "phase", "phase_episode", "outcome", "success", "reward",
                 "duration_s", "human_inputs", "learner_decisions")  # fmt: skip
CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222}
table{border-collapse:collapse;font-size:13px;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 7px}
th{background:#f3f3f3}td.n{text-align:right}figure{margin:1em 0 2em}img{max-width:100%}
figcaption{font-size:13px;color:#555}code{font-size:12px}"""


def _e(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value))


def table(rows: list[dict[str, Any]], columns: tuple[str, ...] | list[str], css_id: str) -> str:
    head = "".join(f"<th>{_e(c)}</th>" for c in columns)
    body = []
    for r in rows:
        cells = "".join(
            f'<td class="n">{_e(r[c])}</td>' if isinstance(r[c], int | float) and not isinstance(r[c], bool)
            else f"<td>{_e(r[c])}</td>"
            for c in columns
        )  # fmt: skip
        body.append(f"<tr>{cells}</tr>")
    return f'<table id="{css_id}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def phase_rows(episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per phase: episodes, outcomes, mean reward, success rate with its Wilson interval."""
    out = []
    for phase in dict.fromkeys(r["phase"] for r in episodes):
        mine = [r for r in episodes if r["phase"] == phase]
        rate = rate_of(phase, [r["success"] for r in mine])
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
                "above_chance": ("yes" if rate.low > RANDOM_BASELINE else "no") if rate.n else "",
            }
        )
    return out


def figure_html(path: Path, caption: str, base: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    rel = path.relative_to(base).as_posix()
    return (
        f'<figure id="fig-{path.stem}"><img alt="{_e(caption)}" data-figure="{rel}" '
        f'src="data:{MIME[path.suffix]};base64,{data}"><figcaption>{_e(caption)} '
        f'(<a href="{rel}">{rel}</a>)</figcaption></figure>'
    )


def _key_results(summary: dict[str, Any] | None) -> str:
    if not summary:
        return ""
    skip = {"phases", "episodes", "boundary_data", "summary_version"}
    rows = [
        {"key": k, "value": v if isinstance(v, int | float | str | bool) or v is None else str(v)}
        for k, v in sorted(summary.items())
        if k not in skip and not (isinstance(v, list | dict) and len(str(v)) > 300)
    ]
    return "<h2>Key results (summary.json)</h2>" + table(rows, ("key", "value"), "key-results")


def render(
    study: StudyData,
    episodes: list[dict[str, Any]],
    sessions: list[dict[str, Any]],
    figures: list[tuple[Path, str]],
    base: Path,
    session_columns: tuple[str, ...],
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
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>Report: {_e(s.name)}</title><style>{CSS}</style></head><body>",
        f"<h1>Study report: {_e(s.name)}</h1>",
        table(info, ("", "value"), "study"),
        "<h2>Phases</h2>",
        table(
            phase_rows(episodes),
            ("phase", "episodes", "outcomes", "mean_reward", "success", "success_rate", "wilson_95", "above_chance"),
            "phases",
        ),  # fmt: skip
        f"<p>Chance: {RANDOM_BASELINE} (one object of four, 000 Fig. 7). Every episode, one row each: "
        '<a href="episodes.csv">episodes.csv</a> (columns in docs/report.md).</p>',
        _key_results(study.summary),
        "<h2>Figures</h2>",
        *(figure_html(path, caption, base) for path, caption in figures),
        "<h2>Sessions</h2>",
        table(sessions, session_columns, "sessions"),
        f"<details><summary><h2 style='display:inline'>Episodes ({len(episodes)})</h2></summary>",
        table(episodes, EPISODE_TABLE, "episodes"),
        "</details>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"
