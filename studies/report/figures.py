"""The report's figures from the episode table: reward per episode (001 Figs. 3, 4, 6), success against
each phase's chance level with Wilson intervals (000 Fig. 7) and groups against each other (000 Figs. 8, 10).

Each function takes the tidy episode rows (studies.report.tables), draws one figure with matplotlib's
Agg backend, saves it as `<out>/<name>.<fmt>` (png or svg) and returns the path, or None when the data
hold nothing to draw (no judged episode, a single group).
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from studies.report.chance import Chance
from studies.report.stats import Rate, rates_by

FORMATS = ("png", "svg")


def subplots(*grid: int, **kwargs):
    """A figure and its axes, without pyplot: no global figure state, so reports may be built from
    several threads of the studio at once (matplotlib's Agg canvas draws it)."""
    from matplotlib.figure import Figure

    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **kwargs)


def save(fig, out: Path, name: str, fmt: str) -> Path:
    import matplotlib

    path = out / f"{name}.{fmt}"
    fig.tight_layout()
    if fmt == "svg":  # same data, same bytes: no date, fixed element ids
        with matplotlib.rc_context({"svg.hashsalt": "dyad-report"}):
            fig.savefig(path, dpi=110, metadata={"Date": None})
    else:
        fig.savefig(path, dpi=110)
    return path


def phase_marks(rows: list[dict[str, Any]]) -> list[tuple[str, int]]:
    """(phase, index of its first row) at each change of phase along the rows."""
    marks = []
    for i, r in enumerate(rows):
        if not marks or marks[-1][0] != r["phase"]:
            marks.append((r["phase"], i))
    return marks


LABEL_GAP = 0.022  # a rotated 7 pt label needs this fraction of a 9-inch axis to its neighbour


def phase_labels(starts: list[tuple[str, float]], span: float) -> tuple[list[tuple[float, str]], str]:
    """Labels for the phases starting at `starts` along an axis `span` long, none overlapping: the phases'
    names where each has room to its neighbours; else numbers, with the key (number: phase) to print."""
    names = [(x, " " + phase.replace("_", " ")) for phase, x in starts]
    gaps = np.diff([x for x, _ in names])
    if not len(gaps) or gaps.min() >= LABEL_GAP * span:
        return names, ""
    number = {phase: k for k, phase in enumerate(dict.fromkeys(p for p, _ in starts), 1)}
    labels, last = [], None
    for phase, x in starts:
        if last is None or x - last >= 0.012 * span:  # a number is narrower; very short phases share one
            labels.append((x, f" {number[phase]}"))
            last = x
    key = [f"{k}: {phase.replace('_', ' ')}" for phase, k in number.items()]
    return labels, "phases: " + ", ".join(key)


def _mark_phases(ax, marks: list[tuple[str, Any]], top: float, n: int) -> str:
    """Phase lines and labels along the episode axis; returns the key when the labels are numbers."""
    for k, (_phase, x) in enumerate(marks):
        if k:
            ax.axvline(x - 0.5, color="0.7", linewidth=0.8)
    labels, key = phase_labels([(p, float(x)) for p, x in marks], float(n))
    for x, text in labels:
        ax.text(x, top, text, fontsize=7, va="top", rotation=90 if not key else 0, color="0.35")
    return key


def reward_per_episode(rows: list[dict[str, Any]], out: Path, fmt: str) -> Path | None:
    """Accumulated reward of every episode in study order, with a running mean and the phases."""
    if not rows:
        return None
    fig, ax = subplots(figsize=(9, 4.6))
    x = np.arange(len(rows))
    reward = np.array([r["reward"] for r in rows], float)
    ax.plot(x, reward, "o-", color="C0", markersize=3, linewidth=1, label="accumulated reward (database)")
    if len(rows) >= 5:
        k = 5
        mean = np.convolve(reward, np.ones(k) / k, mode="valid")
        ax.plot(x[k - 1 :], mean, color="C0", linewidth=2.2, alpha=0.6, label=f"running mean of {k}")
    task = [r["task_reward"] for r in rows]
    if any(t is not None for t in task):
        ax.plot(x, [np.nan if t is None else t for t in task], "s--", color="C3", markersize=2.5, linewidth=1,
                label="task reward (touch, grasp, action costs)")  # fmt: skip
    cards = np.array([r["learner_rewards"] or 0 for r in rows], float)
    if cards.any():  # the cognitive map's reward: the white card it saw (002), episode by episode
        ax2 = ax.twinx()
        ax2.bar(x, cards, color="C2", alpha=0.35, width=0.8, label="rewards the learner saw (white card)")
        ax2.step(x, np.cumsum(cards), where="mid", color="C2", linewidth=1.8, label="accumulated over the study")
        ax2.set_ylabel("white-card rewards the learner saw")
        ax2.set_ylim(0, cards.sum() * 1.15 + 0.5)
        extra = ax2.get_legend_handles_labels()
    else:
        extra = ([], [])
    participants = list(dict.fromkeys(r["participant"] for r in rows))
    if len(participants) > 1:
        for p in participants[1:]:
            first = next(i for i, r in enumerate(rows) if r["participant"] == p)
            ax.axvline(first - 0.5, color="k", linewidth=0.6, linestyle=":")
    shown = np.concatenate([reward, [np.nan if t is None else t for t in task]])
    ax.set_ylim(min(0.0, float(np.nanmin(shown))) - 0.1, max(1.0, float(np.nanmax(shown))) + 0.4)
    key = _mark_phases(ax, phase_marks(rows), ax.get_ylim()[1], len(rows))
    xlabel = "episode (study order" + ("; dotted lines: next participant)" if len(participants) > 1 else ")")
    ax.set_xlabel(xlabel + ("\n" + textwrap.fill(key, 140) if key else ""), fontsize=8 if key else None)
    ax.set_ylabel("accumulated reward per episode")
    ax.set_title(f"{rows[0]['protocol']}: reward per episode (cf. 001 Figs. 3, 4, 6)")
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles + extra[0], labels + extra[1], loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3,
              fontsize=8, frameon=False)  # fmt: skip
    return save(fig, out, "reward_per_episode", fmt)


def _rate_bars(ax, rates: list[Rate], title: str, chance: list[float | None]) -> None:
    """Success rates with their intervals; each bar's chance level, where it has one, as a dashed line
    across it."""
    x = np.arange(len(rates))
    values = np.array([r.rate for r in rates])
    low = values - np.array([r.low for r in rates])
    high = np.array([r.high for r in rates]) - values
    ax.bar(x, values, color="C0", alpha=0.55, width=0.6)
    ax.errorbar(x, values, yerr=[low, high], fmt="none", ecolor="k", capsize=4, linewidth=1)
    labelled = False
    for xi, level in zip(x, chance, strict=True):
        if level is None:
            ax.text(xi, 0.02, "no chance\nlevel", ha="center", va="bottom", fontsize=6, color="0.4")
            continue
        ax.hlines(level, xi - 0.42, xi + 0.42, colors="C3", linestyles="--", linewidth=1.4,
                  label=None if labelled else "chance (from the protocol)")  # fmt: skip
        labelled = True
    for xi, r in zip(x, rates, strict=True):
        ax.text(xi, 1.02, f"{r.successes}/{r.n}", ha="center", fontsize=7)
    ax.set_xticks(x, [r.label.replace("_", " ") for r in rates], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_title(title, fontsize=10)
    if labelled:
        ax.legend(loc="lower right", fontsize=8)


def success_vs_baseline(rows: list[dict[str, Any]], out: Path, fmt: str, chances: dict[str, Chance]) -> Path | None:
    """Success rate per phase against that phase's chance level (000 Fig. 7); phases that judge only."""
    judged = [r for r in rows if r["success"] is not None]
    if not judged:
        return None
    rates = rates_by([r["phase"] for r in judged], [r["success"] for r in judged])
    fig, ax = subplots(figsize=(max(5.0, 0.7 * len(rates) + 2.5), 4.2))
    levels = [chances[r.label].level if r.label in chances else None for r in rates]
    against = "against chance" if any(v is not None for v in levels) else "(no phase has a chance level)"
    _rate_bars(ax, rates, f"{rows[0]['protocol']}: success per phase {against} (cf. 000 Fig. 7)", levels)
    return save(fig, out, "success_vs_baseline", fmt)


def comparison_key(rows: list[dict[str, Any]]) -> str | None:
    """What to compare: groups if the study has several, else profiles, else roles (training/test)."""
    for key in ("group", "profile", "role"):
        if len({r[key] for r in rows if r[key]}) > 1:
            return key
    return None


def group_comparison(rows: list[dict[str, Any]], out: Path, fmt: str, chances: dict[str, Chance]) -> Path | None:
    """Success rate and mean reward per group, profile or role (000 Figs. 8, 10)."""
    key = comparison_key(rows)
    if key is None:
        return None
    tested = [r for r in rows if r["role"] == "test"]
    who = "all participants"
    if key != "role" and len({r[key] for r in tested if r[key]}) > 1:  # 000 Fig. 8 compares test subjects
        rows, who = tested, "test participants"
    labels = [r[key] for r in rows]
    order = list(dict.fromkeys(labels))
    fig, (left, right) = subplots(1, 2, figsize=(9, 4))
    judged = [r for r in rows if r["success"] is not None]
    if judged:
        rates = rates_by([r[key] for r in judged], [r["success"] for r in judged])
        levels = {chances[r["phase"]].level if r["phase"] in chances else None for r in judged}
        level = levels.pop() if len(levels) == 1 else None  # one level for every bar, or none drawn
        _rate_bars(left, rates, f"success by {key}", [level] * len(rates))
    else:
        left.text(0.5, 0.5, "no episode judged success", ha="center", transform=left.transAxes)
        left.set_axis_off()
    for i, lab in enumerate(order):
        values = np.array([r["reward"] for r in rows if r[key] == lab], float)
        right.scatter(np.full(len(values), i) + np.linspace(-0.12, 0.12, len(values)), values, s=12, color="0.4")
        right.errorbar(i, values.mean(), yerr=values.std(ddof=1) if len(values) > 1 else 0, fmt="o",
                       color="C1", capsize=5, markersize=7)  # fmt: skip
    right.set_xticks(range(len(order)), order, fontsize=8)
    right.set_ylabel("accumulated reward per episode (mean ± sd)")
    right.set_title(f"reward by {key}", fontsize=10)
    fig.suptitle(f"{rows[0]['protocol']}: {key}s compared, {who} (cf. 000 Figs. 8, 10)", fontsize=11)
    return save(fig, out, "group_comparison", fmt)
