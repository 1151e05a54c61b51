"""The report's figures of what the learners decided, read from the recordings' `/learner/decisions`:
the cognitive map's transition potentials across rewards (002 Fig. 5), its recruited states in the
workspace and over time (002 Figs. 6, 7), and the control basis's decision boundary with the ball
positions it separates (001 Fig. 5, from the episodes' rows).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from studies.report.cognitive_map import bifurcation, final_potentials, read_map
from studies.report.data import StudyData
from studies.report.figures import save, subplots

GOAL_COLOURS = {"red": "C3", "green": "C2", None: "0.5"}


def _events(study: StudyData, name: str) -> list[tuple[float, dict[str, Any], dict[str, Any]]]:
    return [
        (t, d, e) for s in study.sessions for t, d in s.decisions for e in d.get("events", ()) if e.get("event") == name
    ]


def _phase_spans(study: StudyData) -> list[tuple[str, float, float]]:
    return [(e.phase, e.started_at_sim, e.ended_at_sim or e.started_at_sim) for s in study.sessions for e in s.episodes]


def _shade_phases(ax, spans: list[tuple[str, float, float]]) -> None:
    last = None
    for phase, start, _end in spans:
        if phase != last:
            ax.axvline(start, color="0.75", linewidth=0.7)
            ax.text(start, 1.0, " " + phase.replace("_", " "), transform=ax.get_xaxis_transform(), fontsize=6.5,
                    va="top", rotation=90, color="0.35")  # fmt: skip
            last = phase
        if "reversal" in phase:
            ax.axvspan(start, _end, color="C1", alpha=0.06, linewidth=0)


def map_potentials(study: StudyData, out: Path, fmt: str) -> Path | None:
    """002 Fig. 5: potentials of the transitions the robot chose, and at its main branch, across rewards."""
    selected = [(t, e) for t, _d, e in _events(study, "transition_selected") if e.get("potential") is not None]
    if not selected:
        return None
    goals = {t: d.get("goal") for s in study.sessions for t, d in s.decisions}
    rewards = [t for t, _d, _e in _events(study, "reward")]
    fig, (top, bottom) = subplots(2, 1, figsize=(10, 6.4), sharex=True)
    for goal in ("red", "green", None):
        pts = [(t, e["potential"]) for t, e in selected if goals.get(t) == goal]
        if pts:
            top.scatter(*zip(*pts, strict=True), s=7, color=GOAL_COLOURS[goal], label=f"goal {goal or 'none'}")
    top.set_ylabel("potential of the chosen transition")
    top.set_title(f"{study.study.protocol_name}: transition potentials across rewards (cf. 002 Fig. 5)", fontsize=10)
    rec = read_map(study)
    src, branch = bifurcation(rec)
    for k, (name, pts) in enumerate(branch.items()):
        target = rec.positions.get(int(name.split("->")[1]))
        origin = rec.positions.get(src)
        side = (
            ""
            if target is None or origin is None
            else (" (to +y, box 1)" if target[1] > origin[1] else " (to -y, box 2)")
        )
        bottom.step(*zip(*pts, strict=True), where="post", color=f"C{k % 10}", label=name + side, linewidth=1.3)
    bottom.set_ylabel(f"potentials out of state {src}\n(the bifurcation)" if src is not None else "no branching state")
    bottom.set_xlabel("session time [s]")
    for ax in (top, bottom):
        for t in rewards:
            ax.axvline(t, color="C2", linewidth=0.9, alpha=0.7)
        _shade_phases(ax, _phase_spans(study))
    top.plot([], [], color="C2", label=f"reward (white card), {len(rewards)}")
    top.legend(fontsize=7, loc="upper left")
    if branch:
        bottom.legend(fontsize=7, loc="upper left", title="transition", title_fontsize=7)
    return save(fig, out, "map_potentials", fmt)


def recruited_states(study: StudyData, out: Path, fmt: str) -> Path | None:
    """002 Figs. 6, 7: the recruited states where they put the gripper, the transitions between them
    (darker and thicker: higher last potential), and how the map grew over time."""
    rec = read_map(study)
    if not rec.recruited_at:
        return None
    fig, (left, right) = subplots(1, 2, figsize=(11.5, 4.8), gridspec_kw={"width_ratios": [1, 1.3]})
    potentials = final_potentials(rec)
    top = max(potentials.values(), default=0.0) or 1.0
    for (a, b), value in sorted(potentials.items(), key=lambda kv: kv[1]):
        if a in rec.positions and b in rec.positions:
            (x0, y0, _), (x1, y1, _) = rec.positions[a], rec.positions[b]
            w = value / top
            left.plot([x0, x1], [y0, y1], color=str(0.8 - 0.8 * w), linewidth=0.5 + 2.5 * w, zorder=1)
    states = sorted(rec.positions)
    if states:
        xy = np.array([rec.positions[k][:2] for k in states])
        when = [rec.recruited_at[k] for k in states]
        sc = left.scatter(xy[:, 0], xy[:, 1], c=when, cmap="viridis", marker="s", s=16, zorder=2)
        fig.colorbar(sc, ax=left, label="recruited at [s]")
    for name, pos in rec.landmarks.items():
        left.scatter([pos[0]], [pos[1]], marker="s", s=260, facecolors="none", edgecolors="k")
        left.annotate(name.replace("_", " "), (pos[0], pos[1]), textcoords="offset points", xytext=(9, 9), fontsize=8)
    left.scatter([0], [0], marker="^", color="k", s=40)
    left.set_aspect("equal", adjustable="datalim")
    left.set_xlabel("x [m] (world)")
    left.set_ylabel("y [m]")
    left.set_title(f"{len(rec.recruited_at)} states, {len(rec.transitions)} transitions (cf. 002 Fig. 6)", fontsize=9)
    growth = sorted(
        (t, d.get("n_states", 0), d.get("n_transitions", 0)) for s in study.sessions for t, d in s.decisions
    )
    t, n_states, n_transitions = (np.array(v, float) for v in zip(*growth, strict=True))
    right.step(t, n_states, where="post", label="states", color="C0")
    right.step(t, n_transitions, where="post", label="transitions", color="C1")
    _shade_phases(right, _phase_spans(study))
    right.set_xlabel("session time [s]")
    right.set_ylabel("size of the map")
    right.set_title("the map grows while people teach (cf. 002 Fig. 7)", fontsize=9)
    right.legend(fontsize=8, loc="lower right")
    return save(fig, out, "recruited_states", fmt)


def decision_boundary(study: StudyData, rows: list[dict[str, Any]], out: Path, fmt: str) -> Path | None:
    """001 Fig. 5: ball positions as the robot saw them, + grasped and o not, with its boundaries on x."""
    pts = [(r["object_x"], r["object_y"], bool(r["success"])) for r in rows if r["object_x"] is not None]
    boundaries = Counter()
    for s in study.sessions:
        for ep in s.episodes:
            for b in ep.data.get("boundaries") or []:
                if b.get("feature") == "obj_x":
                    boundaries[round(float(b["threshold"]), 4)] += 1
    if len(pts) < 2:
        return None
    xy = np.array([(x, y) for x, y, _ in pts], float)
    ok = np.array([g for _, _, g in pts], bool)
    fig, ax = subplots(figsize=(6.5, 5))
    ax.scatter(xy[ok, 0], xy[ok, 1], marker="+", s=60, color="C0", label=f"grasped ({ok.sum()})")
    ax.scatter(xy[~ok, 0], xy[~ok, 1], marker="o", s=30, facecolors="none", edgecolors="C3",
               label=f"not grasped ({(~ok).sum()})")  # fmt: skip
    for k, (threshold, n) in enumerate(sorted(boundaries.items())):
        ax.axvline(threshold, color=f"C{k + 4}", linestyle="--", label=f"boundary on x: {threshold} m ({n} episodes)")
    lo, hi = np.percentile(xy, 3, axis=0), np.percentile(xy, 97, axis=0)
    pad = np.maximum(0.25 * (hi - lo), 0.05)
    lo, hi = lo - pad, hi + pad  # the bulk of the table: a rare far-off triangulation would squash it
    outside = int((~((xy >= lo) & (xy <= hi)).all(axis=1)).sum())
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if outside:
        ax.text(0.01, 0.01, f"{outside} positions outside the view", transform=ax.transAxes, fontsize=7, color="0.4")
    ax.set_xlabel("ball x [m] (as the robot triangulated it)")
    ax.set_ylabel("ball y [m]")
    ax.set_title(f"{study.study.protocol_name}: where the ball was, and the learned boundary (cf. 001 Fig. 5)",
                 fontsize=9)  # fmt: skip
    ax.legend(fontsize=7, loc="best")
    return save(fig, out, "decision_boundary", fmt)
