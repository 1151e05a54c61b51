"""Key results of the pick_and_place protocol (seed 002), from the episodes and the final map."""

from __future__ import annotations

from typing import Any

from studies.protocol import Protocol
from studies.session import EpisodeResult


def _accuracy(episodes: list[EpisodeResult]) -> float | None:
    judged = [e for e in episodes if e.success is not None]
    return round(sum(e.success for e in judged) / len(judged), 6) if judged else None


def key_results(protocol: Protocol, results: dict[str, list[EpisodeResult]], run: dict[str, Any]) -> dict[str, Any]:
    (code,) = results  # one teaching session
    eps = results[code]
    by = {}
    for e in eps:
        by.setdefault(e.phase, []).append(e)
    series = by.get("series_red", []) + by.get("series_green", [])
    post = by.get("post_red", []) + by.get("post_green", [])
    teacher = run.get("participants", {}).get(code)
    history = getattr(teacher, "history", [])
    reversal = [(e, h) for e, h in zip(eps, history, strict=False) if e.phase == "reversal_red"]
    out = {
        "reproduction_accuracy": _accuracy(series),
        "post_reversal_accuracy": _accuracy(post),
        "reversal_rewards_to_switch": _rewards_to_switch(reversal),
        "corrections": getattr(teacher, "corrections", None),
        "rewards": getattr(teacher, "rewards", None),
    }
    learner = run.get("learners", {}).get(code)
    world = run.get("world")
    if learner is not None and world is not None:
        out.update(_state_density(learner, world))
    return out


def _rewards_to_switch(reversal: list[tuple[EpisodeResult, dict]]) -> int | None:
    """Rewarded corrections before the robot first drops the can in the new box on its own.

    The robot's choice at the bifurcation is the highest-potential transition, so its first autonomous
    drop in the new box is when the two branch potentials have crossed (002 Fig. 5). An episode in which
    the teacher corrected the robot and rewarded the new drop counts as one rewarded correction.
    """
    corrections = 0
    for episode, teacher in reversal:
        if episode.success and not teacher["corrected"]:
            return corrections
        if teacher["corrected"] and teacher["rewarded"]:
            corrections += 1
    return None


def _state_density(learner, world) -> dict[str, Any]:
    """Recruited states by where their arm configuration puts the tool (002 Fig. 6), via the world's
    forward kinematics: near the pick-up place versus in the transit between the boxes."""
    import mujoco
    import numpy as np

    from sim.scenarios import BOX1_XY, BOX2_XY, PICKUP_XY

    m, d = world.model, mujoco.MjData(world.model)
    arm = world.index.groups["arm"]
    tcp = m.site("katana_tcp").id
    near_pickup = between = 0
    positions = []
    for state in learner.states():
        d.qpos[arm.qpos] = state["joints"]
        mujoco.mj_kinematics(m, d)
        p = d.site_xpos[tcp].copy()
        positions.append(p.round(4).tolist())
        to_pickup = np.linalg.norm(p[:2] - np.array(PICKUP_XY))
        to_box = min(np.linalg.norm(p[:2] - np.array(b)) for b in (BOX1_XY, BOX2_XY))
        if to_pickup < 0.12:
            near_pickup += 1
        elif to_box > 0.12:
            between += 1
    return {"states": len(positions), "states_near_pickup": near_pickup, "states_between_boxes": between}
