"""002 Figs. 5-7 from the summary.json of several `dyad run pick_and_place` runs (one per seed): the
potentials of the drops over box 1 and box 2 for each goal across the session and the reversal
(Fig. 5), the recruited states' tool positions in the workspace (Fig. 6) and how many lie near the
pick-up place, near the boxes and in between (Fig. 7).

    python -m studies.plots.pick_and_place RUN_DIR [RUN_DIR ...] --out docs/figures
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

PHASE_SHADE = {"reversal_red": ("#fde0dd", "red → box 2"), "reversal_green": ("#e5f5e0", "green → box 1")}
BOXES = {"box1": ((0.18, 0.34), "tab:blue"), "box2": ((0.18, -0.34), "tab:purple")}
PICKUP = (0.40, 0.0)


def load(runs: list[Path]) -> list[dict]:
    return [json.loads((Path(r) / "summary.json").read_text()) for r in runs]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade_phases(ax, episodes: list[dict]) -> None:
    for k, (phase, (colour, label)) in enumerate(PHASE_SHADE.items()):
        idx = [i + 1 for i, e in enumerate(episodes) if e["phase"] == phase]
        if idx:
            ax.axvspan(min(idx) - 0.5, max(idx) + 0.5, color=colour, zorder=0)
            ax.text((min(idx) + max(idx)) / 2, 1.01 + 0.05 * k, label, ha="center", fontsize=7,
                    transform=ax.get_xaxis_transform())  # fmt: skip


def potentials_figure(summaries: list[dict], out: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, goal in zip(axes, ("red", "green"), strict=True):
        _shade_phases(ax, summaries[0]["episodes"])
        for k, s in enumerate(summaries):
            series = s["box_potentials"][goal]
            x = np.arange(1, len(series["box1"]) + 1)
            for box, (_, colour) in BOXES.items():
                label = f"drop over {box}" if k == 0 else None
                ax.plot(x, series[box], color=colour, alpha=0.8, lw=1.4, marker=".", label=label)
        ax.set_title(f"{goal} goal", color="darkred" if goal == "red" else "darkgreen", pad=22)
        ax.set_xlabel("episode (at its end)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("transition potential")
    axes[0].legend(loc="center left", fontsize=8)
    seeds = ", ".join(str(s["seed"]) for s in summaries)
    switch = ", ".join(str(s["reversal_rewards_to_switch"]) for s in summaries)
    fig.suptitle(f"Potentials of the drop transitions across rewards and the reversal (cf. 002 Fig. 5); seeds "
                 f"{seeds}: red switches after {switch} rewarded corrections", fontsize=10)  # fmt: skip
    fig.tight_layout()
    path = out / "pick_and_place_fig5_potentials.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def states_figure(summary: dict, out: Path) -> Path:
    plt = _plt()
    pts = np.array(summary["state_positions"], float).reshape(-1, 4)
    fig, ax = plt.subplots(figsize=(5.6, 6))
    # plotted as (y, x): the robot's left (+y) on the left, out from the robot (+x) up
    ax.add_patch(plt.Circle((PICKUP[1], PICKUP[0]), 0.05, color="0.8", zorder=0))
    ax.add_patch(plt.Circle((PICKUP[1], PICKUP[0]), 0.12, fill=False, ls="--", color="0.5"))
    ax.text(PICKUP[1] + 0.1, PICKUP[0] + 0.13, "pick-up place (12 cm)", fontsize=8)
    for name, ((bx, by), colour) in BOXES.items():
        ax.add_patch(plt.Rectangle((by - 0.07, bx - 0.07), 0.14, 0.14, fill=False, color=colour, lw=2))
        ax.add_patch(plt.Circle((by, bx), 0.12, fill=False, ls=":", color=colour))
        ax.text(by + 0.06, bx - 0.15, name, color=colour, fontsize=8)
    for held, marker, label in ((0, "o", "open / empty gripper"), (1, "^", "holding the can")):
        sel = pts[:, 3] == held
        ax.scatter(pts[sel, 1], pts[sel, 0], s=14, marker=marker, label=label, alpha=0.8)
    ax.set_xlim(0.55, -0.55)
    ax.set_ylim(-0.1, 0.65)
    ax.set_xlabel("y [m] (robot's left →←right)")
    ax.set_ylabel("x [m] (out from the robot)")
    ax.scatter([0], [0], marker="s", color="k", s=40)
    ax.text(0.02, 0.02, "Katana", fontsize=8)
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Recruited states' tool positions, seed {summary['seed']} (cf. 002 Fig. 6)\n"
                 f"{summary['states_near_pickup']} near the pick-up place, {summary['states_between_boxes']} "
                 f"between the boxes, {summary['states']} in all", fontsize=9)  # fmt: skip
    fig.tight_layout()
    path = out / "pick_and_place_fig6_states.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def density_figure(summaries: list[dict], out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    width = 0.8 / 3
    x = np.arange(len(summaries))
    near = [s["states_near_pickup"] for s in summaries]
    between = [s["states_between_boxes"] for s in summaries]
    boxes = [s["states"] - a - b for s, a, b in zip(summaries, near, between, strict=True)]
    for k, (vals, label, colour) in enumerate(((near, "near the pick-up place", "tab:orange"),
                                               (between, "between the boxes", "tab:gray"),
                                               (boxes, "near a box", "tab:blue"))):  # fmt: skip
        ax.bar(x + (k - 1) * width, vals, width, label=label, color=colour)
    ax.set_xticks(x, [f"seed {s['seed']}" for s in summaries])
    ax.set_ylabel("recruited states")
    ax.legend(fontsize=8, ncol=3, loc="upper center")
    ax.set_ylim(0, 1.25 * max(max(near), max(between), max(boxes)))
    ax.set_title("Where the map's states are, by the tool's position (002 Fig. 6: more near the pick-up place)",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    path = out / "pick_and_place_fig7_density.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="folders of `dyad run pick_and_place` runs")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    summaries = load(args.runs)
    print(potentials_figure(summaries, args.out))
    print(states_figure(summaries[0], args.out))
    print(density_figure(summaries, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
