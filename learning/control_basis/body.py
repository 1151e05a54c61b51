"""The robot's own body as its cameras see it: points along both arms placed by the kinematics, with a
radius each, drawn as discs into a view. Foreground there is the robot itself, never an "other" region.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# The arm's links as a chain of body origins and the radius around each segment [m] (sim/models/wam.py's
# link radii, rounded up); the hand is a ball around the palm that holds the open fingers too.
ARM_CHAIN = tuple(f"wam_link{i}" for i in range(1, 8)) + ("hand_palm",)
ARM_RADII = (0.10, 0.08, 0.06, 0.055, 0.05, 0.055, 0.055)
HAND_CENTRE, HAND_RADIUS = (0.0, 0.0, 0.07), 0.19
BASE_POINTS = ((0.08, 0.0, -0.08), (0.08, 0.0, -0.26))  # the WAM base housing below each shoulder
BASE_RADIUS = 0.17


def self_points(kinematics: Any, joint_pos: dict[str, np.ndarray], spacing: float = 0.03):
    """Points along both arms (and their radii [m]) at these joint angles, world frame: the robot's body as
    its cameras may see it."""
    points, radii = [], []
    for side in ("left", "right"):
        arm = np.asarray(joint_pos.get(f"{side}_arm", np.zeros(7)), float)
        joints = {f"{side}_wam_j{i + 1}": float(q) for i, q in enumerate(arm)}
        chain = [kinematics.position(f"{side}_{b}", joints) for b in ARM_CHAIN]
        shoulder = chain[0]
        for off in BASE_POINTS:
            points.append(shoulder + off)
            radii.append(BASE_RADIUS)
        for a, b, r in zip(chain[:-1], chain[1:], ARM_RADII, strict=True):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
            for s in np.linspace(0.0, 1.0, n + 1):
                points.append(a + (b - a) * s)
                radii.append(r)
        points.append(kinematics.position(f"{side}_hand_palm", joints, HAND_CENTRE))
        radii.append(HAND_RADIUS)
    return np.array(points), np.array(radii)


def _discs(points: np.ndarray, radii: np.ndarray, R: np.ndarray, p: np.ndarray, camera: Any):
    """The image discs of `points`: centres (u, v) [px] and radii [px], of the points in front of the camera."""
    pc = (points - p) @ R
    ok = pc[:, 2] > 0.05
    uv = camera.focal * pc[ok, :2] / pc[ok, 2:3] + (camera.width / 2, camera.height / 2)
    return uv, camera.focal * radii[ok] / pc[ok, 2]


def body_mask_at(points, radii, R, p, camera: Any, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """`body_mask(...)[ys, xs]`, computed only at those pixels: each pixel centre tested against every disc
    (the same test, so the same answer), unless that is more work than drawing the discs."""
    uv, r = _discs(points, radii, R, p, camera)
    if len(ys) * len(r) > 200_000:
        return body_mask(points, radii, R, p, camera)[ys, xs]
    # Discs whose bounding box misses every pixel asked about cannot hold one of them.
    near = (uv[:, 0] + r >= xs.min()) & (uv[:, 0] - r <= xs.max() + 1) & (uv[:, 1] + r >= ys.min())
    near &= uv[:, 1] - r <= ys.max() + 1
    uv, r = uv[near], r[near]
    du = (xs + 0.5)[:, None] - uv[None, :, 0]
    dv = (ys + 0.5)[:, None] - uv[None, :, 1]
    return (dv**2 + du**2 <= (r * r)[None, :]).any(axis=1)


def body_mask(points: np.ndarray, radii: np.ndarray, R: np.ndarray, p: np.ndarray, camera: Any) -> np.ndarray:
    """(H, W) bool: the discs of `points` (world frame, `radii` [m]) seen by a pinhole `camera` at
    (R_world_cam, p_world_cam)."""
    uv, r = _discs(points, radii, R, p, camera)
    W, H = camera.width, camera.height
    mask = np.zeros((H, W), bool)
    for (u, v), rad in zip(uv, r, strict=True):  # one disc per point, drawn in its bounding box
        u0, u1 = max(int(u - rad), 0), min(int(u + rad) + 1, W)
        v0, v1 = max(int(v - rad), 0), min(int(v + rad) + 1, H)
        if u0 >= u1 or v0 >= v1:
            continue
        du = np.arange(u0, u1) + 0.5 - u
        dv = np.arange(v0, v1) + 0.5 - v
        mask[v0:v1, u0:u1] |= dv[:, None] ** 2 + du[None, :] ** 2 <= rad * rad
    return mask
