"""Key results of the pick_and_place protocol (seed 002), from the episodes, the teacher's log and the
learner's map (its goal weights at every episode's end), and the command that runs several seeds:

    python -m studies.results.pick_and_place --seeds 0 1 2 3 --out runs/pick_and_place

- `reproduction_accuracy`, `post_reversal_accuracy`: drops in the expected box in the test series before
  and after the reversal (no card, no correction);
- `reversal_rewards_to_switch`: rewarded corrections of the red can (taught to box 2) after which the
  potential of red's drop over box 2 exceeds that of its drop over box 1 (002 Fig. 5); null if never;
- `box_potentials`: per goal and episode, the highest potential of a drop transition (holding → not
  holding) whose target state puts the tool over each box, the goal driving alone (the Fig. 5 curves);
- `states_near_pickup` > `states_between_boxes` (002 Fig. 6), with every state's tool position in
  `state_positions` ([x, y, z, holding], Figs. 6-7).
"""

from __future__ import annotations

from typing import Any

from studies.protocols.protocol import Protocol
from studies.run.session import EpisodeResult

NEAR = 0.12  # [m] in the table plane: a state's tool position this close to a place counts as there


def _accuracy(episodes: list[EpisodeResult]) -> float | None:
    judged = [e for e in episodes if e.success is not None]
    return round(sum(e.success for e in judged) / len(judged), 6) if judged else None


def key_results(protocol: Protocol, results: dict[str, list[EpisodeResult]], run: dict[str, Any]) -> dict[str, Any]:
    (code,) = results  # one teaching session
    eps = results[code]
    by: dict[str, list[EpisodeResult]] = {}
    for e in eps:
        by.setdefault(e.phase, []).append(e)
    teacher = run.get("participants", {}).get(code)
    history = list(getattr(teacher, "history", [])) + [{}] * len(eps)
    out: dict[str, Any] = {
        "reproduction_accuracy": _accuracy(by.get("series_red", []) + by.get("series_green", [])),
        "post_reversal_accuracy": _accuracy(by.get("post_red", []) + by.get("post_green", [])),
        "corrections": getattr(teacher, "corrections", None),
        "rewards": getattr(teacher, "rewards", None),
        "teacher_helps": getattr(teacher, "helps", None),
        "episodes": [
            {
                "phase": e.phase,
                "index": e.index,
                "outcome": e.outcome,
                "success": e.success,
                "corrected": bool(h.get("corrected")),
                "rewarded": bool(h.get("rewarded")),
            }
            for e, h in zip(eps, history, strict=False)
        ],
        "reversal_rewards_to_switch": None,
    }
    learner = run.get("learners", {}).get(code)
    world = run.get("world")
    if learner is None or world is None:
        return out
    places = _state_places(learner, world)
    out.update(_state_density(places))
    out["box_potentials"] = _box_potentials(learner, places, len(eps))
    out["reversal_rewards_to_switch"] = rewards_to_switch(out["episodes"], out["box_potentials"]["red"])
    return out


def rewards_to_switch(episodes: list[dict], red: dict[str, list[float]]) -> int | None:
    """Rewarded corrections of reversal_red before red's box-2 drop potential exceeds its box-1 one."""
    corrections = 0
    for i, e in enumerate(episodes):
        if e["phase"] != "reversal_red":
            continue
        corrections += e["corrected"] and e["rewarded"]
        if red["box2"][i] > red["box1"][i]:
            return corrections
    return None


def _state_places(learner, world) -> list[dict[str, Any]]:
    """Each recruited state's tool position (the world's forward kinematics) and where that is."""
    import numpy as np

    from sim.scenarios import BOX1_XY, BOX2_XY, PICKUP_XY

    out = []
    for state in learner.states():
        p = world.site_position_at("katana_tcp", {"arm": state["joints"]})
        dist = {name: float(np.linalg.norm(p[:2] - np.array(xy))) for name, xy in
                (("pickup", PICKUP_XY), ("box1", BOX1_XY), ("box2", BOX2_XY))}  # fmt: skip
        place = min(dist, key=dist.get)
        out.append({"tcp": p.round(4).tolist(), "grip": state["grip"], "place": place if dist[place] < NEAR else None})
    return out


def _state_density(places: list[dict[str, Any]]) -> dict[str, Any]:
    """002 Fig. 6: states near the pick-up place against states in the transit between the boxes."""
    return {
        "states": len(places),
        "states_near_pickup": sum(p["place"] == "pickup" for p in places),
        "states_between_boxes": sum(p["place"] is None for p in places),
        "state_positions": [[*p["tcp"], int(p["grip"])] for p in places],
    }


def _box_potentials(learner, places: list[dict[str, Any]], n_episodes: int) -> dict[str, dict[str, list[float]]]:
    transitions = learner.map_.transitions_
    drops = {
        box: [
            f"{s}->{t}"
            for s, t in transitions
            if places[s]["grip"] and not places[t]["grip"] and places[t]["place"] == box
        ]
        for box in ("box1", "box2")
    }
    out: dict[str, dict[str, list[float]]] = {}
    for goal in learner.map_.goals:
        series: dict[str, list[float]] = {"box1": [], "box2": []}
        for i in range(min(n_episodes, len(learner.episode_weights_))):
            P = learner.potentials_after(i, goal)
            for box, names in drops.items():
                series[box].append(round(max((P[n] for n in names if n in P), default=0.0), 6))
        out[goal] = series
    return out


CHECKS = {
    "reproduction_accuracy ≥ 0.9": lambda r: (r["reproduction_accuracy"] or 0) >= 0.9,
    "post_reversal_accuracy ≥ 0.9": lambda r: (r["post_reversal_accuracy"] or 0) >= 0.9,
    "reversal_rewards_to_switch ≤ 3": lambda r: (
        r["reversal_rewards_to_switch"] is not None and r["reversal_rewards_to_switch"] <= 3
    ),
    "states_near_pickup > states_between_boxes": lambda r: r["states_near_pickup"] > r["states_between_boxes"],
}
CLAIM_VALUES = {  # the summary's values each check reads: why a claim failed, in a sweep's claim table
    "reproduction_accuracy ≥ 0.9": ("reproduction_accuracy",),
    "post_reversal_accuracy ≥ 0.9": ("post_reversal_accuracy",),
    "reversal_rewards_to_switch ≤ 3": ("reversal_rewards_to_switch",),
    "states_near_pickup > states_between_boxes": ("states_near_pickup", "states_between_boxes"),
}


def check(summary: dict[str, Any]) -> dict[str, bool]:
    """002's targets, each true or false for one run's summary."""
    return {name: bool(test(summary)) for name, test in CHECKS.items()}


def main(argv: list[str] | None = None) -> int:
    """Run the study for several seeds (`dyad run pick_and_place`, `--jobs` at a time), print the key
    results against the issue's targets and draw the figures."""
    import argparse
    import json
    from pathlib import Path

    from studies.plots.pick_and_place import main as plots
    from studies.run.seed_runs import run_seeds

    parser = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--out", type=Path, default=Path("runs/pick_and_place"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--no-run", action="store_true", help="only check and plot runs already there")
    args = parser.parse_args(argv)
    dirs = [args.out / f"seed{s}" for s in args.seeds]
    if not args.no_run:
        walls = run_seeds((("pick_and_place", s, d) for s, d in zip(args.seeds, dirs, strict=True)), args.jobs)
        if len(walls) < len(dirs):
            return 1
    ok = True
    for s, d in zip(args.seeds, dirs, strict=True):
        r = json.loads((d / "summary.json").read_text())
        passed = all(check(r).values())
        ok &= passed
        keys = ("reproduction_accuracy", "reversal_rewards_to_switch", "post_reversal_accuracy", "states_near_pickup",
                "states_between_boxes", "states", "corrections", "rewards", "teacher_helps")  # fmt: skip
        print(f"seed {s}: " + ", ".join(f"{k}={r[k]}" for k in keys) + ("" if passed else "  <- misses a target"))
    plots([*map(str, dirs), "--out", str(args.figures)])
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
