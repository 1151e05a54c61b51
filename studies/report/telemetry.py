"""Data quality per participant from their live page's telemetry: a summary and the flags it raises.

`summarise` adds up a participant's `TelemetryReport` rows (every page load of every session of theirs):
round trip p50 / p95 over the ping samples, scene frames per second while the tab was visible, inputs
per minute, idle and hidden time, reloads (page loads beyond the first of each session). `flags` holds a
summary against the experimenter's `TelemetryThresholds` (the studio's Settings, `DYAD_TELEMETRY_*`).
The dashboard (`/api/studies/{id}/telemetry`) and the report's data-quality table both use these.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TelemetryThresholds:
    """Above (or below) these a participant is flagged; each None turns its flag off."""

    rtt_p95_ms: float | None = 300.0  # flag "slow connection": round trip p95 above this [ms]
    hidden_fraction: float | None = 0.2  # flag "tab hidden": more than this fraction of the time
    min_fps: float | None = 10.0  # flag "few frames": fewer scene frames per visible second
    idle_fraction: float | None = 0.5  # flag "idle": more than this fraction of the visible time idle
    min_inputs: int | None = 1  # flag "no input": fewer inputs than this in all


@dataclass(frozen=True)
class TelemetrySummary:
    reports: int
    page_loads: int
    reloads: int
    duration_s: float  # the page time the reports cover
    hidden_s: float
    hidden_fraction: float
    idle_s: float
    idle_fraction: float  # of the visible time
    inputs: int
    inputs_per_min: float
    frames_per_s: float | None  # per visible second; None without visible time
    rtt_p50_ms: float | None
    rtt_p95_ms: float | None
    rtt_samples: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarise(rows: Iterable[Any]) -> TelemetrySummary:
    """The summary of reports (objects with TelemetryReport's fields and `session_id`, `load_id`)."""
    rows = list(rows)
    duration = sum(r.interval_ms for r in rows) / 1e3
    hidden = min(duration, sum(r.hidden_ms for r in rows) / 1e3)
    visible = max(0.0, duration - hidden)
    idle = min(visible, sum(r.idle_ms for r in rows) / 1e3)
    inputs = sum(r.inputs for r in rows)
    loads = {(r.session_id, r.load_id) for r in rows}
    sessions = {r.session_id for r in rows}
    rtt = np.array([v for r in rows for v in r.rtt_ms], dtype=float)
    pct = (lambda q: round(float(np.percentile(rtt, q)), 1)) if rtt.size else (lambda q: None)
    return TelemetrySummary(
        reports=len(rows),
        page_loads=len(loads),
        reloads=len(loads) - len(sessions),
        duration_s=round(duration, 1),
        hidden_s=round(hidden, 1),
        hidden_fraction=round(hidden / duration, 3) if duration > 0 else 0.0,
        idle_s=round(idle, 1),
        idle_fraction=round(idle / visible, 3) if visible > 0 else 0.0,
        inputs=inputs,
        inputs_per_min=round(inputs / (duration / 60.0), 1) if duration > 0 else 0.0,
        frames_per_s=round(sum(r.frames for r in rows) / visible, 1) if visible > 0 else None,
        rtt_p50_ms=pct(50),
        rtt_p95_ms=pct(95),
        rtt_samples=int(rtt.size),
    )


def flags(summary: TelemetrySummary, thresholds: TelemetryThresholds) -> list[str]:
    """What the experimenter should look at, in words that name the threshold."""
    t, out = thresholds, []
    if t.rtt_p95_ms is not None and summary.rtt_p95_ms is not None and summary.rtt_p95_ms > t.rtt_p95_ms:
        out.append(f"slow connection: round trip p95 {summary.rtt_p95_ms:g} ms > {t.rtt_p95_ms:g} ms")
    if t.hidden_fraction is not None and summary.hidden_fraction > t.hidden_fraction:
        out.append(f"tab hidden {summary.hidden_fraction:.0%} of the time > {t.hidden_fraction:.0%}")
    if t.min_fps is not None and summary.frames_per_s is not None and summary.frames_per_s < t.min_fps:
        out.append(f"few frames: {summary.frames_per_s:g} per s < {t.min_fps:g}")
    if t.idle_fraction is not None and summary.idle_fraction > t.idle_fraction:
        out.append(f"idle {summary.idle_fraction:.0%} of the visible time > {t.idle_fraction:.0%}")
    if t.min_inputs is not None and summary.inputs < t.min_inputs:
        out.append("no input at all" if summary.inputs == 0 else f"{summary.inputs} inputs < {t.min_inputs}")
    return out


TABLE = ("participant", "reports", "page_loads", "reloads", "duration_s", "rtt_p50_ms", "rtt_p95_ms", "frames_per_s",
         "inputs_per_min", "idle_s", "hidden_s", "hidden_fraction", "flags")  # fmt: skip


def table_rows(reports: dict[str, list[Any]], thresholds: TelemetryThresholds | None = None) -> list[dict[str, Any]]:
    """report.html's data-quality table: one row per participant code with telemetry (columns TABLE)."""
    thresholds = thresholds or TelemetryThresholds()
    out = []
    for code, rows in sorted(reports.items()):
        summary = summarise(rows)
        out.append({"participant": code, **summary.to_dict(), "flags": "; ".join(flags(summary, thresholds)) or "none"})
    return out
