"""001 Figs. 3-6 from the summary.json of several `dyad run declarative` runs (one per seed): accumulated
reward per trial averaged over the runs with their spread (Figs. 3, 4, 6) and the decision boundary with
the ball positions it separates (Fig. 5).

    python -m studies.plots.declarative RUN_DIR [RUN_DIR ...] --out docs/figures
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

STAGES = {
    "fig3_stage1": ("stage1_train", "stage1_test"),
    "fig4_stages1_2": ("stage1_train", "stage1_test", "stage2_before_p5", "stage2_train", "stage2_test"),
    "fig6_stages1_3": (
        "stage1_train",
        "stage1_test",
        "stage2_before_p5",
        "stage2_train",
        "stage2_test",
        "stage3_explore",
        "stage3_train",
        "stage3_test",
    ),
}
TITLES = {
    "fig3_stage1": "Stage 1: search, reach, grasp (cf. 001 Fig. 3)",
    "fig4_stages1_2": "Stages 1-2: the ball beyond reach half the time (cf. 001 Fig. 4)",
    "fig6_stages1_3": "Stages 1-3: a person across the table (cf. 001 Fig. 6)",
}


def load(runs: list[Path]) -> list[dict]:
    return [json.loads((Path(r) / "summary.json").read_text()) for r in runs]


def _series(summary: dict, phases: tuple[str, ...], key: str) -> tuple[np.ndarray, list[tuple[str, int]]]:
    eps = [e for e in summary["episodes"] if e["phase"] in phases]
    eps.sort(key=lambda e: (phases.index(e["phase"]), e["index"]))
    marks, start = [], 0
    for ph in phases:
        n = sum(e["phase"] == ph for e in eps)
        marks.append((ph, start))
        start += n
    return np.array([e[key] if e[key] is not None else np.nan for e in eps], float), marks


def reward_figure(summaries: list[dict], name: str, out: Path, smooth: int = 3) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phases = STAGES[name]
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for key, style, label in (("reward", "--", "total return"), ("task_reward", "-", "task return (touch + cost)")):
        rows = [_series(s, phases, key)[0] for s in summaries]
        n = min(len(r) for r in rows)
        R = np.array([r[:n] for r in rows])
        kernel = np.ones(smooth) / smooth
        mean = np.convolve(np.nanmean(R, axis=0), kernel, mode="same")
        lo = np.convolve(np.nanmin(R, axis=0), kernel, mode="same")
        hi = np.convolve(np.nanmax(R, axis=0), kernel, mode="same")
        x = np.arange(n)
        ax.plot(x, mean, style, color="C0" if key == "reward" else "C3", label=f"{label}, mean of {len(R)} runs")
        ax.fill_between(x, lo, hi, color="C0" if key == "reward" else "C3", alpha=0.15, linewidth=0)
    _, marks = _series(summaries[0], phases, "reward")
    for _, start in marks[1:]:
        ax.axvline(start - 0.5, color="0.6", linewidth=0.8)
    for ph, start in marks:
        ax.text(start, ax.get_ylim()[1], ph.replace("_", " "), fontsize=7, va="top", rotation=90, color="0.35")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"accumulated reward (running mean of {smooth})")
    ax.set_title(TITLES[name] + "; band: min-max over runs")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = out / f"declarative_{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def boundary_figure(summaries: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 5))
    for k, s in enumerate(summaries):
        data = s.get("boundary_data") or []
        if not data:
            continue
        d = data[-1]
        pts = np.array([p[:2] for p in d["points"]], float)
        lab = np.array([p[2] for p in d["points"]], bool)
        ax.scatter(pts[lab, 0], pts[lab, 1], marker="+", color=f"C{k}", s=50, label=f"seed {s['seed']}: +")
        ax.scatter(pts[~lab, 0], pts[~lab, 1], marker="o", facecolors="none", edgecolors=f"C{k}", s=30)
        ax.axvline(d["threshold"], color=f"C{k}", linestyle="--", linewidth=1)
    reach = summaries[0]["reach_limit_m"]
    ax.axvline(reach, color="k", linewidth=1.5, label=f"reach limit (model) {reach:.3f} m")
    ax.set_xlabel("ball x [m] (as Dexter triangulated it)")
    ax.set_ylabel("ball y [m]")
    ax.set_title("p5's data set: + grasped, o not; dashed: the SVM boundary (cf. 001 Fig. 5)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = out / "declarative_fig5_boundary.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="folders of `dyad run declarative` runs")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    summaries = load(args.runs)
    for name in STAGES:
        print(reward_figure(summaries, name, args.out))
    print(boundary_figure(summaries, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
