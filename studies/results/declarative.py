"""Key results of the `declarative` protocol (seed 001) for summary.json, from the episodes' outcomes,
the learner's own records (its greedy policy and boundaries after each episode, Algorithm 1's data sets)
and the teacher's log; the reach limit is measured from the world's model (sim.reach).

Per stage, 001's claims: stage 1 learns SEARCH-TRACK → REACH → GRASP within ~10 trials; stage 2 finds
a boundary on x near the arms' reach and, with p5 in the state, earns more than before it; stage 3, with
the person's help, earns more than stage 2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from studies.protocols.protocol import Protocol
from studies.run.session import EpisodeResult

NAMES = {"search_track": "SEARCH-TRACK", "reach": "REACH", "grasp": "GRASP"}
TARGET = ["SEARCH-TRACK", "REACH", "GRASP"]
STAGE_PHASES = {
    1: ("stage1_train", "stage1_test"),
    2: ("stage2_before_p5", "stage2_train", "stage2_test"),
    3: ("stage3_explore", "stage3_train", "stage3_test"),
}


def _policy(episode: EpisodeResult) -> list[str]:
    return [NAMES.get(a, a.upper()) for a in episode.data.get("greedy_policy", [])]


def episodes_to_policy(train: list[EpisodeResult], target=TARGET) -> int | None:
    """Training episodes until the greedy policy is `target` and stays so to the end of the phase."""
    k = None
    for i, ep in enumerate(train):
        held = _policy(ep) == target
        k = (k or i + 1) if held else None
    return k


def _mean(episodes: list[EpisodeResult], key: str = "reward") -> float | None:
    vals = [ep.reward if key == "reward" else ep.data.get(key, 0.0) for ep in episodes]
    return round(float(np.mean(vals)), 4) if vals else None


def _boundary(episode: EpisodeResult | None, feature: str) -> dict | None:
    if episode is None:
        return None
    return next((b for b in episode.data.get("boundaries", []) if b["feature"] == feature), None)


def _adopted_after(episodes: list[EpisodeResult], feature: str) -> int | None:
    """The index (in the whole run) of the episode after which a boundary on `feature` first appears."""
    return next((i for i, ep in enumerate(episodes) if _boundary(ep, feature) is not None), None)


def key_results(protocol: Protocol, results: dict[str, list[EpisodeResult]], run: dict) -> dict[str, Any]:
    from sim.reach import reach_limit

    episodes = [ep for code in results for ep in results[code]]
    by_phase: dict[str, list[EpisodeResult]] = {}
    for ep in episodes:
        by_phase.setdefault(ep.phase, []).append(ep)

    def last(*phases: str) -> EpisodeResult | None:
        found = [ep for ph in phases for ep in by_phase.get(ph, [])]
        return found[-1] if found else None

    end1 = last(*STAGE_PHASES[1])
    end2 = last(*STAGE_PHASES[2])
    p5 = _boundary(end2, "obj_x")
    p6 = next(
        (
            b
            for b in (last(*STAGE_PHASES[3]) or EpisodeResult("", 0, "", 0, None, 0, 0)).data.get("boundaries", [])
            if b["feature"] != "obj_x"
        ),
        None,
    )
    out: dict[str, Any] = {
        "stage1_greedy_policy": None if end1 is None else _policy(end1),
        "stage1_episodes_to_policy": episodes_to_policy(by_phase.get("stage1_train", [])),
        "reach_limit_m": round(reach_limit("left"), 4),
        "stage2_boundary_x_m": None if p5 is None else round(float(p5["threshold"]), 4),
        "stage2_boundary_feature": None if p5 is None else p5["feature"],
        "stage2_p5_adopted_after_episode": _adopted_after(episodes, "obj_x"),
        "stage2_mean_reward_before_p5": _mean(by_phase.get("stage2_before_p5", [])),
        "stage2_mean_reward_after_p5": _mean(by_phase.get("stage2_test", [])),
        "stage3_mean_reward": _mean(by_phase.get("stage3_test", [])),
        "stage3_p6": p6,
        "stage3_p6_adopted_after_episode": None if p6 is None else _adopted_after(episodes, p6["feature"]),
        "mean_task_reward": {ph: _mean(eps, "task_reward") for ph, eps in by_phase.items()},
        "goal_rate": {ph: round(float(np.mean([bool(ep.success) for ep in eps])), 4) for ph, eps in by_phase.items()},
    }
    teacher_log = [rec for p in run.get("participants", {}).values() for rec in getattr(p, "log", [])]
    stage3 = [(rec, ep) for rec, ep in zip(teacher_log, episodes, strict=False) if ep.phase.startswith("stage3")]
    if stage3:
        out["stage3_helped"] = sum(rec["helped"] for rec, _ in stage3)
        out["stage3_helped_and_grasped"] = sum(rec["helped"] and bool(ep.success) for rec, ep in stage3)
        test = [(rec, ep) for rec, ep in stage3 if ep.phase == "stage3_test"]
        out["stage3_test_mean_reward_present"] = _mean([ep for rec, ep in test if rec["present"]])
        out["stage3_test_mean_reward_absent"] = _mean([ep for rec, ep in test if not rec["present"]])
    out["episodes"] = [
        {
            "phase": ep.phase,
            "index": ep.index,
            "reward": round(ep.reward, 4),
            "task_reward": ep.data.get("task_reward"),
            "success": ep.success,
            "actions": ep.data.get("actions"),
            "object_position": ep.data.get("object_position"),
            "present": rec.get("present") if rec else None,
            "helped": rec.get("helped") if rec else None,
            "ball_at_start": rec.get("ball") if rec else None,
        }
        for ep, rec in zip(episodes, teacher_log + [None] * (len(episodes) - len(teacher_log)), strict=True)
    ]
    learner = next(iter(run.get("learners", {}).values()), None)
    if learner is not None:
        out["discoveries"] = [
            {"boundary": a["boundary"], "trigger": a["trigger"], "samples": len(a["samples"])}
            for a in learner.discovery.adopted
        ]
        out["boundary_data"] = _boundary_data(learner)
    return out


def _boundary_data(learner) -> list[dict[str, Any]]:
    """001 Fig. 5: the (x, y) of the ball in the data set of each boundary on obj_x, with its labels."""
    names = list(learner.discovery.feature_names)
    ix, iy = names.index("obj_x"), names.index("obj_y")
    out = []
    for a in learner.discovery.adopted:
        if a["boundary"]["feature"] != "obj_x":
            continue
        pts = [[f[ix], f[iy], lab] for f, lab in a["samples"] if f[ix] is not None and f[iy] is not None]
        out.append({"threshold": a["boundary"]["threshold"], "points": pts})
    return out


CHECKS = {
    "stage1_greedy_policy is SEARCH-TRACK → REACH → GRASP": lambda s: s["stage1_greedy_policy"] == TARGET,
    "stage1_episodes_to_policy ≤ 15": lambda s: (s["stage1_episodes_to_policy"] or 99) <= 15,
    "stage2_boundary_x_m within 0.05 of reach_limit_m": lambda s: (  # no "|": the name goes in Markdown tables
        s["stage2_boundary_x_m"] is not None and abs(s["stage2_boundary_x_m"] - s["reach_limit_m"]) < 0.05
    ),
    "stage2 before p5 < after p5": lambda s: s["stage2_mean_reward_before_p5"] < s["stage2_mean_reward_after_p5"],
    "stage3 > stage2 after p5": lambda s: s["stage3_mean_reward"] > s["stage2_mean_reward_after_p5"],
}


def reach_touches(summary: dict[str, Any]) -> tuple[int, int]:
    """(trials that found a ball within reach, reached and grasped, those whose fingertips touched it):
    the reach controller's hit rate. Within reach: where the ball lay at the start, short of the measured
    reach limit, and not carried by the person. Touched: the trial's task return holds the touch's +1
    (task_reward = touch − 0.2 per action taken)."""
    attempts = touched = 0
    for ep in summary["episodes"]:
        acts, ball = ep["actions"] or [], ep["ball_at_start"]
        if ball is None or ep["helped"] or ball[0] > summary["reach_limit_m"] or "reach" not in acts:
            continue
        first = acts.index("reach")
        if "search_track" not in acts[:first] or "grasp" not in acts[first:]:
            continue  # reached before the ball was seen, or then stopped: no attempt at the ball
        attempts += 1
        touched += (ep["task_reward"] or 0.0) + 0.2 * sum(a != "stop" for a in acts) > 0.5
    return attempts, touched


def boundary_gap(protocol: Protocol, seed: int) -> tuple[float, float]:
    """The placements alone (no physics): x [m] of the nearest ball within reach and of the nearest beyond
    (the teacher's gap at 1.12 m) in stage 2's first ten trials, the ones Algorithm 1's data set D starts
    from; a max-margin split of D's x lies about midway."""
    from studies.protocols.schedule import compile_schedule

    (person,) = compile_schedule(protocol, seed).participants
    xs = np.array([ep.placements[0].x for ep in person.episodes if ep.phase == "stage2_before_p5"])
    return float(xs[xs < 1.12].max()), float(xs[xs > 1.12].min())


def _print_gaps(protocol: Protocol, seeds: list[int]) -> None:
    from sim.reach import reach_limit

    reach = round(reach_limit("left"), 3)
    gaps = np.array([boundary_gap(protocol, s) for s in seeds])
    columns = {"nearest within": gaps[:, 0], "nearest beyond": gaps[:, 1], "midpoint": gaps.mean(axis=1)}
    print(f"{protocol.source}, seeds {seeds[0]}-{seeds[-1]}: min / 5 % / median / 95 % / max [m]")
    for name, v in columns.items():
        print(f"  {name:15s} " + " / ".join(f"{q:.3f}" for q in np.percentile(v, [0, 5, 50, 95, 100])))
    far = [s for s, m in zip(seeds, columns["midpoint"], strict=True) if abs(m - reach) >= 0.05]
    print(f"  midpoint 0.05 m or more from the reach limit ({reach} m) on seeds {far or 'none'}")


def why(claim: str, summary: dict[str, Any]) -> str:
    """The values behind a failed claim, in words (studies.results.claim_table's hook)."""
    if claim.startswith("stage1"):
        policy = " → ".join(summary["stage1_greedy_policy"] or []) or "none"
        return f"greedy policy {policy}, held from trial {summary['stage1_episodes_to_policy']}"
    x = summary["stage2_boundary_x_m"]
    if claim.startswith("stage2_boundary"):
        return "p5 never found" if x is None else f"p5 at x = {x:.3f} m (reach {summary['reach_limit_m']:.3f} m)"
    after = summary["stage2_mean_reward_after_p5"]
    p5 = "" if x is not None else ", p5 never found"
    if claim.startswith("stage2"):
        return f"before p5 {summary['stage2_mean_reward_before_p5']:.2f}, after {after:.2f}{p5}"
    helped = f"helped {summary.get('stage3_helped')} (grasped {summary.get('stage3_helped_and_grasped')})"
    return f"stage 3 {summary['stage3_mean_reward']:.2f}, stage 2 after p5 {after:.2f}, {helped}{p5}"


def check(summary: dict[str, Any]) -> dict[str, bool]:
    """001's claims, each true or false for one run's summary."""
    return {name: bool(test(summary)) for name, test in CHECKS.items()}


def main(argv: list[str] | None = None) -> int:
    """Run the study for several seeds (`dyad run declarative`, `--jobs` at a time), check the key
    results, and draw the figures: python -m studies.results.declarative --seeds 1 2 3 4 --out runs/declarative"""
    import argparse
    import json
    from pathlib import Path

    from studies.plots.declarative import main as plots
    from studies.run.seed_runs import run_seeds

    parser = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    parser.add_argument("--out", type=Path, default=Path("runs/declarative"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--no-run", action="store_true", help="only check and plot runs already there")
    parser.add_argument("--gaps", metavar="A-B", help="no run: stage 2's first placements' gap on these seeds")
    parser.add_argument("--protocol", type=Path, help="with --gaps: this protocol file (default: declarative)")
    args = parser.parse_args(argv)
    if args.gaps:
        from studies.protocols.protocol import load_named, load_protocol
        from studies.run.sweep import parse_seeds

        protocol = load_protocol(args.protocol) if args.protocol else load_named("declarative")
        _print_gaps(protocol, parse_seeds(args.gaps))
        return 0
    dirs = {s: args.out / f"seed{s}" for s in args.seeds}
    walls: dict[int, float] = {}
    if not args.no_run:
        by_dir = run_seeds((("declarative", s, d) for s, d in dirs.items()), args.jobs)
        walls = {s: by_dir[d] for s, d in dirs.items() if d in by_dir}
    ok = True
    for s, d in dirs.items():
        summary = json.loads((d / "summary.json").read_text())
        results = check(summary)
        ok &= all(results.values())
        keys = ("stage1_episodes_to_policy", "reach_limit_m", "stage2_boundary_x_m", "stage2_mean_reward_before_p5",
                "stage2_mean_reward_after_p5", "stage3_mean_reward")  # fmt: skip
        wall = f", {walls[s]:.0f} s" if s in walls else ""
        print(f"seed {s}{wall}: " + ", ".join(f"{k}={summary[k]}" for k in keys))
        for name, passed in results.items():
            print(f"    {'ok  ' if passed else 'FAIL'} {name}")
    plots([str(d) for d in dirs.values()] + ["--out", str(args.figures)])
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
