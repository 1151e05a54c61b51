"""Key results of the `gaze` and `pointing` protocols (seed 000) for summary.json (docs/gestures.md).

gaze: `greedy_policy` (000 Fig. 5), `test_success_rate` against `baseline` 0.25 with `test_success_ci95`
(Wilson score interval, `test_success_ci95_method`) (Fig. 7), `success_rate_by_profile` (Fig. 8),
`learning_curve` (Fig. 6). pointing: `training_episodes_to_policy`, `test_success_rate` (Fig. 10),
`reused_skeleton_success_rate`, `greedy_policy` (Fig. 9). Both: `boundary_x_m`, the decision tree's
boundary on the object's x, and the arm-length trials behind it.

The claims: `gaze_claims` and `pointing_claims` (what one summary decides, counted by a sweep), `check`
(one seed's gaze and pointing together), `why` (the values a failed claim was judged on) and `tables`
(the per-claim tables of a gaze and a pointing sweep: python -m studies.results.gestures --tables G P).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from studies.protocols.protocol import Protocol
from studies.report.stats import wilson_interval
from studies.run.session import EpisodeResult

BASELINE = 0.25  # one of four objects picked at random
GAZE, POINTING = ("ST(human)", "ST(obj)"), ("ST(human)", "RG(obj)")


def wilson(successes: int, n: int) -> list[float] | None:
    """The 95 % Wilson score interval of a binomial proportion, rounded for summary.json; None for no trial."""
    return [round(b, 6) for b in wilson_interval(successes, n)] if n else None


def alternates(policy: list[str], pair: tuple[str, str]) -> bool:
    """The policy uses exactly the two actions of `pair`, never the same twice in a row."""
    return (
        len(policy) >= 2 and set(policy) == set(pair) and all(a != b for a, b in zip(policy, policy[1:], strict=False))
    )


def _rate(eps: list[EpisodeResult]) -> float | None:
    judged = [r.success for r in eps if r.success is not None]
    return round(sum(judged) / len(judged), 6) if judged else None


def episodes_to_policy(train: list[EpisodeResult], stage: str, pair: tuple[str, str]) -> int | None:
    """Training episodes until the greedy policy alternates `pair` and keeps doing so to the end."""
    ok = [alternates(r.data.get("greedy_policy", {}).get(stage, []), pair) for r in train]
    if not ok or not ok[-1]:
        return None
    k = len(ok)
    while k > 0 and ok[k - 1]:
        k -= 1
    return k + 1


def person_side(protocol: Protocol, results: dict[str, list[EpisodeResult]], run: dict[str, Any], phase: str):
    """The test rounds of `phase` seen from the people's side, a check on the robot's own verdict (its
    object monitor): from each simulated person's log of the rounds they were at the table, the share in
    which they chose the robot's object of interest, and how many rounds the robot counted a success
    although the person had chosen another object or none. None without the people's logs."""
    present = {ph.name: ph.person_present for ph in protocol.phases}
    chose, false_successes = [], 0
    for code, episodes in results.items():
        log = getattr(run.get("participants", {}).get(code), "log", None)
        at_table = [r for r in episodes if present.get(r.phase)]
        if log is None or len(log) != len(at_table):
            return None
        for r, entry in zip(at_table, log, strict=True):
            if r.phase != phase:
                continue
            right = entry.get("handed") is not None and entry.get("handed") == r.data.get("object_of_interest")
            chose.append(right)
            false_successes += int(bool(r.success) and not right)
    if not chose:
        return None
    return {
        "test_person_chose_target_rate": round(sum(chose) / len(chose), 6),
        "test_successes_person_contradicts": false_successes,
    }


def _by_phase(results: dict[str, list[EpisodeResult]]) -> dict[str, list[tuple[str, EpisodeResult]]]:
    out: dict[str, list[tuple[str, EpisodeResult]]] = defaultdict(list)
    for code, eps in results.items():
        for r in eps:
            out[r.phase].append((code, r))
    return out


def _curve(pairs: list[tuple[str, EpisodeResult]], per_subject: bool) -> list[float]:
    """Mean reward per state transition (action) per episode index: over the phase's episodes in order,
    or averaged over subjects by their episode index (000 Fig. 6)."""
    rows: dict[int, list[float]] = defaultdict(list)
    for k, (_, r) in enumerate(pairs):
        n = max(1, len(r.data.get("actions", [])))
        rows[r.index if per_subject else k].append(r.reward / n)
    return [round(sum(v) / len(v), 6) for _, v in sorted(rows.items())]


def key_results(protocol: Protocol, results: dict[str, list[EpisodeResult]], run: dict[str, Any]) -> dict[str, Any]:
    phases = _by_phase(results)
    learners = list(run.get("learners", {}).values())
    learner = learners[-1] if learners else None
    boundary = None if learner is None else learner.boundary
    arm = [r for _, r in phases.get("arm_length", []) if r.outcome in ("touched", "failed")]
    from sim.reach import reach_limit  # the world's own reach, measured on its model (ground truth)

    out: dict[str, Any] = {
        "baseline": BASELINE,
        "reach_limit_m": round(reach_limit(), 4),
        "boundary_x_m": None if boundary is None or boundary.feature != "obj_x" else round(boundary.threshold, 4),
        "boundary": None if boundary is None else boundary.to_dict(),
        "arm_length_trials": [
            {
                "x": (r.data.get("entry_features") or {}).get("obj_x"),  # where it was seen before the reach
                "touched": r.success,
                "options": r.data.get("reparameterisation"),
            }
            for r in arm
        ],
    }
    profiles = {code: getattr(p, "profile", None) for code, p in run.get("participants", {}).items()}
    if protocol.name == "gaze":
        test = [r for _, r in phases.get("gaze_test", [])]
        wins = sum(bool(r.success) for r in test)
        by_profile: dict[str, list[bool]] = defaultdict(list)
        for code, r in phases.get("gaze_test", []):
            by_profile[profiles.get(code) or "unknown"].append(bool(r.success))
        test_subjects = {code for code, _ in phases.get("gaze_test", [])}
        gaze_train = [r for _, r in phases.get("gaze_train", [])]
        out.update(
            {
                "greedy_policy": None if learner is None else learner.greedy_policy("gaze"),
                "test_success_rate": _rate(test),
                "test_episodes": len(test),
                "test_success_ci95": wilson(wins, len(test)),
                "test_success_ci95_method": "Wilson score interval, 95 %",
                "success_rate_by_profile": {k: round(sum(v) / len(v), 6) for k, v in sorted(by_profile.items())},
                "subjects_by_profile": {
                    k: sum(1 for c in test_subjects if profiles.get(c) == k) for k in sorted(by_profile)
                },
                "learning_curve": {
                    "training": _curve(phases.get("gaze_train", []), per_subject=True),
                    "test": _curve(phases.get("gaze_test", []), per_subject=True),
                },
                "training_episodes_to_policy": episodes_to_policy(gaze_train, "gaze", GAZE),
            }
        )  # fmt: skip
        out.update(person_side(protocol, results, run, "gaze_test") or {})
    elif protocol.name == "pointing":
        test = [r for _, r in phases.get("pointing_test", [])]
        wins = sum(bool(r.success) for r in test)
        train = [r for _, r in phases.get("pointing_train", [])]
        out.update(
            {
                "greedy_policy": None if learner is None else learner.greedy_policy("pointing"),
                "gaze_greedy_policy": None if learner is None else learner.greedy_policy("gaze"),
                "training_episodes_to_policy": episodes_to_policy(train, "pointing", POINTING),
                "training_episodes": len(train),
                "test_success_rate": _rate(test),
                "test_episodes": len(test),
                "test_success_ci95": wilson(wins, len(test)),
                "test_success_ci95_method": "Wilson score interval, 95 %",
                "reused_skeleton_success_rate": _rate([r for _, r in phases.get("skeleton_test", [])]),
                "gaze_training_success_rate": _rate([r for _, r in phases.get("gaze_train", [])]),
                "learning_curve": {"training": _curve(phases.get("pointing_train", []), per_subject=False)},
            }
        )
        out.update(person_side(protocol, results, run, "pointing_test") or {})
    return out


GAZE_POLICY = "gaze greedy policy alternates ST(human) and ST(obj)"
GAZE_ABOVE = "gaze test success above the baseline 0.25, with its Wilson 95 % interval"
POINTING_POLICY = "pointing policy within 30 training episodes"
SKELETON = "reused skeleton measured"
POINTING_ABOVE = "pointing test success above gaze's"
BOUNDARIES = "boundaries within 0.15 m beyond the reach limit"
BOUNDARY = "{} boundary within 0.15 m beyond the reach limit"  # one protocol's, decided by its summary alone
BOUNDARY_BEYOND_M = 0.15  # g separates touches from failures: fingertips reach past sim/reach.py's grasp point


def boundary_beyond_reach(summary: dict[str, Any], reach: float | None = None) -> bool:
    """The learned boundary lies beyond the world's reach limit (`reach`, default the summary's own), by
    less than BOUNDARY_BEYOND_M."""
    b = summary.get("boundary_x_m")
    if reach is None:
        reach = summary.get("reach_limit_m") or 0.0
    return b is not None and 0.0 < b - reach < BOUNDARY_BEYOND_M


def gaze_claims(gaze: dict[str, Any]) -> dict[str, bool]:
    """The claims of 000 that a gaze summary decides alone (a sweep of gaze counts these)."""
    ci = gaze.get("test_success_ci95") or [0.0, 0.0]
    return {
        GAZE_POLICY: alternates(gaze.get("greedy_policy") or [], GAZE),
        GAZE_ABOVE: (gaze.get("test_success_rate") or 0) > BASELINE and ci[0] > BASELINE,
    }


def pointing_claims(pointing: dict[str, Any]) -> dict[str, bool]:
    """The claims of 000 that a pointing summary decides alone (a sweep of pointing counts these)."""
    steps = pointing.get("training_episodes_to_policy")
    return {
        POINTING_POLICY: steps is not None and steps <= 30,
        SKELETON: pointing.get("reused_skeleton_success_rate") is not None,
    }


def pointing_above_gaze(gaze: dict[str, Any], pointing: dict[str, Any]) -> bool:
    return (pointing.get("test_success_rate") or 0) > (gaze.get("test_success_rate") or 1)


def check(gaze: dict[str, Any], pointing: dict[str, Any]) -> dict[str, bool]:
    """The claims of 000 the issue asks to show, for one seed's gaze and pointing summaries."""
    g, p = gaze_claims(gaze), pointing_claims(pointing)
    reach = gaze.get("reach_limit_m") or 0.0
    return {
        GAZE_POLICY: g[GAZE_POLICY],
        GAZE_ABOVE: g[GAZE_ABOVE],
        POINTING_POLICY: p[POINTING_POLICY],
        POINTING_ABOVE: pointing_above_gaze(gaze, pointing),
        SKELETON: p[SKELETON],
        BOUNDARIES: all(boundary_beyond_reach(s, reach) for s in (gaze, pointing)),
    }


def why(claim: str, summary: dict[str, Any]) -> str:
    """The values a failed claim was judged on, for a sweep's claim table (studies.results.claim_table)."""
    if claim == GAZE_POLICY:
        return f"greedy policy {' → '.join(summary.get('greedy_policy') or []) or 'none'}"
    if claim == GAZE_ABOVE:
        return f"test success {summary.get('test_success_rate')}, interval {summary.get('test_success_ci95')}"
    if claim == POINTING_POLICY:
        policy = " → ".join(summary.get("greedy_policy") or []) or "none"
        return f"to policy {summary.get('training_episodes_to_policy')}, greedy policy {policy}"
    if claim == SKELETON:
        return f"reused_skeleton_success_rate {summary.get('reused_skeleton_success_rate')}"
    if claim in (BOUNDARY.format("gaze"), BOUNDARY.format("pointing")):
        return f"boundary_x_m {summary.get('boundary_x_m')}, reach limit {summary.get('reach_limit_m')}"
    return ""


def boundary_row(protocol: str, summaries: list[tuple[int, dict | None]]) -> tuple[str, int, int, str]:
    """`check`'s boundary claim for one protocol's sweep (each summary alone), as claim_table's row."""
    name, fails = BOUNDARY.format(protocol), []
    for seed, summary in summaries:
        if summary is None:
            fails.append(f"{seed} (no summary: the run failed)")
        elif not boundary_beyond_reach(summary):
            fails.append(f"{seed} ({why(name, summary)})")
    return name, len(summaries) - len(fails), len(summaries), "; ".join(fails) or "none"


def paired_rows(gaze: list[tuple[int, dict | None]], pointing: list[tuple[int, dict | None]]) -> list[tuple]:
    """The claim two sweeps decide together (on the seeds both ran), as claim_table's rows."""
    g, p = dict(gaze), dict(pointing)
    seeds = [s for s in g if s in p]
    fails = []
    for s in seeds:
        if g[s] is None or p[s] is None:
            fails.append(f"{s} (no summary: the run failed)")
        elif not pointing_above_gaze(g[s], p[s]):
            fails.append(f"{s} (pointing {p[s].get('test_success_rate')}, gaze {g[s].get('test_success_rate')})")
    return [(POINTING_ABOVE, len(seeds) - len(fails), len(seeds), "; ".join(fails) or "none")]


def within_reach_touches(summaries: list[tuple[int, dict | None]]) -> tuple[int, int, int, int]:
    """Of the arm-length REACHGRABs (each trial's arms, re-parameterised) at objects seen within the world's
    reach limit: (touched, trials); and beyond it: (touched, trials), over the sweep's seeds."""
    counts = [0, 0, 0, 0]
    for _, summary in summaries:
        if summary is None:
            continue
        reach = summary.get("reach_limit_m") or 0.0
        for trial in summary.get("arm_length_trials") or []:
            if trial.get("x") is None:
                continue
            k = 0 if trial["x"] < reach else 2
            counts[k] += bool(trial.get("touched"))
            counts[k + 1] += 1
    return tuple(counts)


def tables(gaze_folder: Path, pointing_folder: Path) -> str:
    """The per-claim tables (markdown) of a gaze sweep and a pointing sweep of the same seeds: each
    protocol's claims (its sweep-counted ones and its boundary), then the claim they decide together."""
    from studies.results.claim_table import claim_rows, markdown, sweep_summaries

    out, summaries = [], {}
    for folder in (gaze_folder, pointing_folder):
        sweep, runs = sweep_summaries(folder)
        protocol = sweep["protocol"]
        summaries[protocol] = runs
        rows = [*claim_rows(protocol, runs), boundary_row(protocol, runs)]
        out += [f"{protocol}, seeds {', '.join(str(s) for s, _ in runs)}:", "", markdown(rows), ""]
        t_in, n_in, t_out, n_out = within_reach_touches(runs)
        out += [f"Arm-length trials at objects within reach: touched {t_in} of {n_in}; beyond: {t_out} of {n_out}.", ""]
    out += ["gaze and pointing, seed by seed:", "", markdown(paired_rows(summaries["gaze"], summaries["pointing"]))]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run gaze and pointing for several seeds (`--jobs` runs at a time), check 000's claims, draw the
    figures: python -m studies.results.gestures --seeds 0 1 2 --out runs/gestures"""
    import argparse
    import json

    from studies.plots.gestures import main as plots
    from studies.run.seed_runs import run_seeds

    parser = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/gestures"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--no-run", action="store_true", help="only check and plot runs already there")
    parser.add_argument(
        "--tables",
        type=Path,
        nargs=2,
        metavar=("GAZE", "POINTING"),
        help="print the per-claim tables of two sweeps' folders (dyad run --seeds --out), nothing else",
    )
    args = parser.parse_args(argv)
    if args.tables:
        print(tables(*args.tables))
        return 0
    runs = [(p, s, args.out / f"{p}_s{s}") for s in args.seeds for p in ("gaze", "pointing")]
    walls = {} if args.no_run else run_seeds(runs, args.jobs)
    ok = True
    for s in args.seeds:
        g, p = (json.loads((args.out / f"{k}_s{s}" / "summary.json").read_text()) for k in ("gaze", "pointing"))
        wall = ", ".join(
            f"{k} {walls[args.out / f'{k}_s{s}']:.0f} s"
            for k in ("gaze", "pointing")
            if args.out / f"{k}_s{s}" in walls
        )
        print(f"seed {s} ({wall or 'not run now'}): gaze {g['greedy_policy']} {g['test_success_rate']} "
              f"{g['test_success_ci95']} {g['success_rate_by_profile']} boundary {g['boundary_x_m']}; pointing "
              f"{p['greedy_policy']} to policy {p['training_episodes_to_policy']} test {p['test_success_rate']} "
              f"skeleton {p['reused_skeleton_success_rate']} boundary {p['boundary_x_m']}")  # fmt: skip
        for name, passed in check(g, p).items():
            ok &= passed
            print(f"    {'ok  ' if passed else 'FAIL'} {name}")
    gaze_dirs = [str(args.out / f"gaze_s{s}") for s in args.seeds]
    pointing_dirs = [str(args.out / f"pointing_s{s}") for s in args.seeds]
    plots(["--gaze", *gaze_dirs, "--pointing", *pointing_dirs, "--out", str(args.figures)])
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
