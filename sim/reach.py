"""Measure how far Dexter's arms reach over the table: ground truth the learners must discover.

Damped least squares on the MuJoCo model moves the hand's grasp point to a target at the ball's height,
within joint limits; the reach limit is the largest x (at the shoulder's y) where it gets within
`tolerance`. Seed 001 found x ≈ 1.09 m on the real Dexter.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.scenarios import BALL_RADIUS, DEXTER_TABLE_TOP
from sim.world import World


def solve_reach(world: World, side: str, target: np.ndarray, iterations: int = 300) -> float:
    """Move `side`'s arm (joint values only, no physics) towards `target`; the remaining distance [m]."""
    m, d = world.model, world.data
    group = world.index.groups[f"{side}_arm"]
    site = m.site(f"{side}_hand_grasp").id
    q = d.qpos.copy()
    # Start from a forward-reaching posture rather than straight up, away from the zero-pose singularity.
    q[group.qpos] = [0.0, 1.2, 0.0, 1.2, 0.0, 0.6, 0.0]
    jac = np.zeros((3, m.nv))
    err = np.inf
    for _ in range(iterations):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        e = target - d.site_xpos[site]
        err = float(np.linalg.norm(e))
        if err < 1e-4:
            break
        mujoco.mj_jacSite(m, d, jac, None, site)
        J = jac[:, group.qvel]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(3), e)
        q[group.qpos] = np.clip(q[group.qpos] + dq, group.low, group.high)
    return err


def reach_limit(side: str = "left", tolerance: float = 0.01, seed: int = 0) -> float:
    """The largest x [m] at the shoulder's y where `side`'s grasp point reaches the ball's centre."""
    world = World()
    world.reset("dexter_table", seed)
    y = float(world.data.xpos[world.model.body(f"{side}_wam_link1").id][1])
    z = DEXTER_TABLE_TOP + BALL_RADIUS
    lo, hi = 0.5, 1.6
    assert solve_reach(world, side, np.array([lo, y, z])) < tolerance
    while hi - lo > 1e-3:
        mid = (lo + hi) / 2
        if solve_reach(world, side, np.array([mid, y, z])) < tolerance:
            lo = mid
        else:
            hi = mid
    world.close()
    return lo
