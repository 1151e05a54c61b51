"""000 Figs. 6, 7, 8 and 10 (and the arm-length boundary of §IV-B) from the summary.json of `dyad run gaze`
and `dyad run pointing` runs, one per seed:

    python -m studies.plots.gestures --gaze RUN_DIR [RUN_DIR ...] --pointing RUN_DIR [RUN_DIR ...] --out docs/figures

Writes gestures_fig6_gaze_curve.png, gestures_fig7_gaze_vs_baseline.png, gestures_fig8_profiles.png,
gestures_fig10_pointing_vs_gaze.png and gestures_boundary.png.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load(runs: list[Path]) -> list[dict]:
    return [json.loads((Path(r) / "summary.json").read_text()) for r in runs]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def fig6(gaze: list[dict], out: Path) -> Path:
    """Mean reward per state transition: training rounds 1-15 (mean over the training subjects), then test
    rounds 1-10 (mean over the test subjects), averaged over seeds (cf. 000 Fig. 6)."""
    plt = _plt()
    rows = [s["learning_curve"]["training"] + s["learning_curve"]["test"] for s in gaze]
    n = min(len(r) for r in rows)
    Y = np.array([r[:n] for r in rows], float)
    n_train = len(gaze[0]["learning_curve"]["training"])
    x = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.plot(x, Y.mean(axis=0), "-o", ms=3, label=f"mean over {len(gaze)} seed(s)")
    if len(Y) > 1:
        ax.fill_between(x, Y.min(axis=0), Y.max(axis=0), alpha=0.2, label="range over seeds")
    ax.axvline(n_train + 0.5, color="k", linestyle="--", linewidth=1)
    ax.text(n_train + 0.7, ax.get_ylim()[1] * 0.9, "test", fontsize=8)
    ax.set_xlabel("round (1-15 training: mean over the 5 training subjects; then test: mean over the 10 test subjects)")
    ax.set_ylabel("reward per state transition")
    ax.set_title("Gaze gesture learning curve (cf. 000 Fig. 6)", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, out / "gestures_fig6_gaze_curve.png")


def _bars(ax, labels, rates, cis, colours):
    x = np.arange(len(labels))
    lo = [r - c[0] for r, c in zip(rates, cis, strict=True)]
    hi = [c[1] - r for r, c in zip(rates, cis, strict=True)]
    ax.bar(x, rates, color=colours, yerr=[lo, hi], capsize=4)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylim(0, 1)


def fig7(gaze: list[dict], out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    labels = [f"seed {s['seed']}" for s in gaze]
    _bars(ax, labels, [s["test_success_rate"] for s in gaze], [s["test_success_ci95"] for s in gaze], "C0")
    ax.axhline(gaze[0]["baseline"], color="C3", linestyle="--", label="baseline: one of 4 objects at random (0.25)")
    ax.set_ylabel("test success rate (Wilson 95 % CI)")
    ax.set_title("Learned gaze gesture against the random baseline (cf. 000 Fig. 7)", fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, out / "gestures_fig7_gaze_vs_baseline.png")


def fig8(gaze: list[dict], out: Path) -> Path:
    plt = _plt()
    profiles = sorted({p for s in gaze for p in s["success_rate_by_profile"]})
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    width = 0.8 / max(1, len(gaze))
    for k, s in enumerate(gaze):
        rates = [s["success_rate_by_profile"].get(p, np.nan) for p in profiles]
        ax.bar(np.arange(len(profiles)) + k * width, rates, width, label=f"seed {s['seed']}")
    ax.set_xticks(np.arange(len(profiles)) + width * (len(gaze) - 1) / 2, profiles, fontsize=8)
    ax.axhline(0.25, color="C3", linestyle="--", linewidth=1)
    ax.set_ylim(0, 1)
    ax.set_ylabel("gaze test success rate")
    ax.set_title("Gaze success by participant profile (cf. 000 Fig. 8)", fontsize=10)
    ax.legend(fontsize=7)
    return _save(fig, out / "gestures_fig8_profiles.png")


def fig10(gaze: list[dict], pointing: list[dict], out: Path) -> Path:
    plt = _plt()
    by_seed = {s["seed"]: s for s in gaze}
    fig, ax = plt.subplots(figsize=(7, 3.8))
    width = 0.27
    for k, p in enumerate(pointing):
        g = by_seed.get(p["seed"])
        x = k
        if g is not None:
            ax.bar(x - width, g["test_success_rate"], width, color="C0", label="gaze (test)" if k == 0 else None)
        ax.bar(x, p["test_success_rate"], width, color="C2", label="pointing (test)" if k == 0 else None)
        rs = p.get("reused_skeleton_success_rate")
        if rs is not None:
            ax.bar(x + width, rs, width, color="C1", label="reused gaze skeleton, no training" if k == 0 else None)
    ax.set_xticks(range(len(pointing)), [f"seed {p['seed']}" for p in pointing], fontsize=8)
    ax.axhline(0.25, color="C3", linestyle="--", linewidth=1, label="baseline 0.25")
    ax.set_ylim(0, 1.22)  # room above rates of 1 for the legend
    ax.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    ax.set_ylabel("success rate")
    ax.set_title("Pointing against the gaze gesture (cf. 000 Fig. 10)", fontsize=10)
    ax.legend(fontsize=7, loc="upper center", ncol=4)
    return _save(fig, out / "gestures_fig10_pointing_vs_gaze.png")


def boundary_figure(summaries: list[dict], out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for k, s in enumerate(summaries):
        trials = [t for t in s["arm_length_trials"] if t["x"] is not None]
        x = np.array([t["x"] for t in trials], float)
        ok = np.array([bool(t["touched"]) for t in trials])
        ax.scatter(x[ok], np.full(ok.sum(), k), marker="+", color=f"C{k}", s=60)
        ax.scatter(x[~ok], np.full((~ok).sum(), k), marker="o", facecolors="none", edgecolors=f"C{k}", s=40)
        if s.get("boundary_x_m") is not None:
            ax.plot([s["boundary_x_m"]] * 2, [k - 0.3, k + 0.3], color=f"C{k}", linestyle="--")
    reach = summaries[0].get("reach_limit_m")
    if reach is not None:
        ax.axvline(reach, color="k", linewidth=1.5, label=f"reach limit (model) {reach:.3f} m")
    ax.set_yticks(range(len(summaries)), [f"{s['protocol']} seed {s['seed']}" for s in summaries], fontsize=7)
    ax.set_xlabel("object x [m] (as Dexter triangulated it)")
    ax.set_title("REACHGRAB trials: + touched, o failed with every arm; dashed: the tree's g (000 §IV-B)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, out / "gestures_boundary.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaze", nargs="+", type=Path, required=True, help="folders of `dyad run gaze` runs")
    parser.add_argument("--pointing", nargs="*", type=Path, default=[], help="folders of `dyad run pointing` runs")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    gaze, pointing = load(args.gaze), load(args.pointing)
    print(fig6(gaze, args.out))
    print(fig7(gaze, args.out))
    print(fig8(gaze, args.out))
    if pointing:
        print(fig10(gaze, pointing, args.out))
    print(boundary_figure(gaze + pointing, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
