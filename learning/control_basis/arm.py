"""The arm's procedural details for REACH (001 §III-A: "prior learned" σ and τ): the hand's orientation as
an objective below the reach, and where the hand approaches the ball from.

The hand approaches along the line from the shoulder to the ball (at full stretch the arm points along it
anyway), with the hand's x axis as near vertical as that allows, so that the BarrettHand's fingers (F1
and F2 on one side, F3 on the other, closing in the hand's y-z plane) close horizontally around the ball
and never sweep the table.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from learning.control_basis.controllers import DEXTER_GROUPS, Controller, QuiescenceDetector

UP = np.array([0.0, 0.0, 1.0])


def approach_frame(shoulder: np.ndarray, target: np.ndarray, current_x: np.ndarray | None = None) -> np.ndarray:
    """R_world_hand wanted at `target`: z from the shoulder to the target, x the vertical's component
    across it (the sign nearer the current x, so the wrist never turns half a revolution)."""
    z = np.asarray(target, float) - shoulder
    z /= max(np.linalg.norm(z), 1e-9)
    x = UP - (UP @ z) * z
    x /= max(np.linalg.norm(x), 1e-9)
    if current_x is not None and x @ current_x < 0:
        x = -x
    y = np.array((z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]))  # z × x
    return np.column_stack((x, y, z))


def orientation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """½ Σ r_i × r_d,i over the three axes: the rotation vector from R to R_d for small angles [rad]."""
    # np.cross's own products and differences, for the three columns at once (its per-call overhead was
    # most of the reach's orientation error)
    a, b = R, R_d
    c = np.stack((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))
    return 0.5 * (c[:, 0] + c[:, 1] + c[:, 2])


class HandOrientationController(Controller):
    """The palm's frame to `desired(ctx)` (R_world_hand, or None: no stimulus), resolved rate with the
    palm's angular Jacobian (by finite differences of the kinematics' rotations)."""

    def __init__(
        self,
        kinematics: Any,
        side: str,
        desired: Callable[[Any], np.ndarray | None],
        detector: QuiescenceDetector,
        gain: float = 1.5,
        max_speed: float = 1.0,
    ):
        super().__init__("orient", f"{side}_arm", detector, gain, max_speed)
        self.kinematics, self.desired, self.damping = kinematics, desired, 0.05
        self.body, self.chain = f"{side}_hand_palm", DEXTER_GROUPS[f"{side}_arm"]

    def _joints(self, q) -> dict[str, float]:
        return dict(zip(self.chain, map(float, q), strict=True))

    def rotation(self, ctx) -> np.ndarray:
        return self.kinematics.rotation(self.body, self._joints(ctx.frame.joint_pos[self.effector]))

    def error(self, ctx):
        R_d = self.desired(ctx)
        return None if R_d is None else orientation_error(self.rotation(ctx), R_d)

    def jacobian(self, ctx, h: float = 1e-6) -> np.ndarray:
        q = np.asarray(ctx.frame.joint_pos[self.effector], float)
        R = self.kinematics.rotation(self.body, self._joints(q))
        J = np.empty((3, len(q)))
        for i in range(len(q)):
            dq = q.copy()
            dq[i] += h
            W = (self.kinematics.rotation(self.body, self._joints(dq)) - R) @ R.T / h  # skew(ω)
            J[:, i] = (W[2, 1], W[0, 2], W[1, 0])
        return J
