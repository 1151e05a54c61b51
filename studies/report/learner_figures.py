"""The report's figures of what the learners decided, read from the recordings' `/learner/decisions`:
the cognitive map's transition potentials across rewards (002 Fig. 5), its recruited states in the
workspace and over time (002 Figs. 6, 7), and a learner's decision boundary with the object positions it
separates (001 Fig. 5, from the episodes' rows: the control basis's grasps, the gestures' reaches).
"""

from __future__ import annotations

import textwrap
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from studies.report.cognitive_map import bifurcation, final_potentials, read_map
from studies.report.data import StudyData
from studies.report.figures import phase_labels, save, subplots

GOAL_COLOURS = {"red": "C3", "green": "C2", None: "0.5"}


def _events(study: StudyData, name: str) -> list[tuple[float, dict[str, Any], dict[str, Any]]]:
    return [
        (t, d, e) for s in study.sessions for t, d in s.decisions for e in d.get("events", ()) if e.get("event") == name
    ]


def _phase_spans(study: StudyData) -> list[tuple[str, float, float]]:
    return [(e.phase, e.started_at_sim, e.ended_at_sim or e.started_at_sim) for s in study.sessions for e in s.episodes]


def _shade_phases(ax, spans: list[tuple[str, float, float]]) -> str:
    """Phase lines and labels along the time axis (the reversal shaded); returns the key when the labels
    are numbers (studies.report.figures.phase_labels)."""
    starts, last = [], None
    for phase, start, end in spans:
        if phase != last:
            ax.axvline(start, color="0.75", linewidth=0.7)
            starts.append((phase, start))
            last = phase
        if "reversal" in phase:
            ax.axvspan(start, end, color="C1", alpha=0.06, linewidth=0)
    if not starts:
        return ""
    span = max(e for _p, _s, e in spans) - starts[0][1] or 1.0
    labels, key = phase_labels(starts, span)
    for x, text in labels:
        ax.text(x, 1.0, text, transform=ax.get_xaxis_transform(), fontsize=6.5, va="top",
                rotation=0 if key else 90, color="0.35")  # fmt: skip
    return key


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
        key = _shade_phases(ax, _phase_spans(study))
    if key:
        bottom.set_xlabel("session time [s]\n" + textwrap.fill(key, 150), fontsize=8)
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
    key = _shade_phases(right, _phase_spans(study))
    right.set_xlabel("session time [s]" + ("\n" + textwrap.fill(key, 80) if key else ""), fontsize=8 if key else None)
    right.set_ylabel("size of the map")
    right.set_title("the map grows while people teach (cf. 002 Fig. 7)", fontsize=9)
    right.legend(fontsize=8, loc="lower right")
    return save(fig, out, "recruited_states", fmt)


# What the boundary figure shows, per learner: the trials its boundary is learned from, what succeeding is
# called and what the robot reached for (001 Fig. 5: a ball grasped or not; 000/001's gestures: an object
# touched by the reach or not, in the arm-length stage).
BOUNDARY_TERMS = {
    "control_basis": {"thing": "ball", "yes": "grasped", "no": "not grasped", "outcomes": None},
    "prospective": {"thing": "object", "yes": "touched", "no": "not touched", "outcomes": ("touched", "failed")},
}


def _learned_boundaries(study: StudyData) -> Counter:
    """(feature, threshold) -> episodes that ended with it learned: the control basis's list, the
    gestures learner's one boundary."""
    found = Counter()
    for s in study.sessions:
        for ep in s.episodes:
            data = ep.data or {}
            for b in [*(data.get("boundaries") or []), *([data["boundary"]] if data.get("boundary") else [])]:
                if b.get("feature") in ("obj_x", "obj_y") and b.get("threshold") is not None:
                    found[(b["feature"], round(float(b["threshold"]), 4))] += 1
    return found


@dataclass(frozen=True)
class BoundaryView:
    """What the boundary figure draws: the learner's terms, its trials and the boundaries it learned."""

    terms: dict[str, Any]
    points: list[tuple[float, float, bool]]  # (x, y, reached) of each trial the boundary learns from
    boundaries: Counter  # (feature, threshold) -> episodes that ended with it learned

    @property
    def title(self) -> str:
        learned = "and the learned boundary" if self.boundaries else "no boundary learned"
        return f"where the {self.terms['thing']} was, {learned}"


def boundary_view(study: StudyData, rows: list[dict[str, Any]]) -> BoundaryView:
    terms = BOUNDARY_TERMS.get(study.learner, BOUNDARY_TERMS["control_basis"])
    trials = [r for r in rows if terms["outcomes"] is None or r["outcome"] in terms["outcomes"]]
    pts = [(r["object_x"], r["object_y"], bool(r["success"])) for r in trials if r["object_x"] is not None]
    return BoundaryView(terms, pts, _learned_boundaries(study))


def decision_boundary(study: StudyData, rows: list[dict[str, Any]], out: Path, fmt: str) -> Path | None:
    """001 Fig. 5: where the object was as the robot saw it, + reached (grasped, touched) and o not, with
    the boundaries the learner drew on x or y."""
    view = boundary_view(study, rows)
    terms, pts, boundaries = view.terms, view.points, view.boundaries
    if len(pts) < 2:
        return None
    xy = np.array([(x, y) for x, y, _ in pts], float)
    ok = np.array([g for _, _, g in pts], bool)
    fig, ax = subplots(figsize=(6.5, 5))
    ax.scatter(xy[ok, 0], xy[ok, 1], marker="+", s=60, color="C0", label=f"{terms['yes']} ({ok.sum()})")
    ax.scatter(xy[~ok, 0], xy[~ok, 1], marker="o", s=30, facecolors="none", edgecolors="C3",
               label=f"{terms['no']} ({(~ok).sum()})")  # fmt: skip
    for k, ((feature, threshold), n) in enumerate(sorted(boundaries.items())):
        line = ax.axvline if feature == "obj_x" else ax.axhline
        line(threshold, color=f"C{k + 4}", linestyle="--",
             label=f"boundary on {feature[-1]}: {threshold:.3f} m ({n} episodes)")  # fmt: skip
    lo, hi = np.percentile(xy, 3, axis=0), np.percentile(xy, 97, axis=0)
    pad = np.maximum(0.25 * (hi - lo), 0.05)
    lo, hi = lo - pad, hi + pad  # the bulk of the table: a rare far-off triangulation would squash it
    for (feature, threshold), _n in boundaries.items():  # a boundary is always in view
        axis = 0 if feature == "obj_x" else 1
        lo[axis], hi[axis] = min(lo[axis], threshold - 0.05), max(hi[axis], threshold + 0.05)
    outside = int((~((xy >= lo) & (xy <= hi)).all(axis=1)).sum())
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if outside:
        ax.text(0.01, 0.01, f"{outside} positions outside the view", transform=ax.transAxes, fontsize=7, color="0.4")
    ax.set_xlabel(f"{terms['thing']} x [m] (as the robot triangulated it)")
    ax.set_ylabel(f"{terms['thing']} y [m]")
    ax.set_title(f"{study.study.protocol_name}: {view.title} (cf. 001 Fig. 5)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return save(fig, out, "decision_boundary", fmt)
