"""Small helpers for writing MJCF text: number formatting and rotations as wxyz quaternions."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def vec(values: Iterable[float]) -> str:
    """Format numbers for an MJCF attribute, exactly enough to round-trip doubles."""
    return " ".join(repr(float(v)) for v in values)


def quat_x(angle: float) -> np.ndarray:
    """Rotation about x by `angle` [rad], wxyz."""
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


def quat_z(angle: float) -> np.ndarray:
    """Rotation about z by `angle` [rad], wxyz."""
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of wxyz quaternions (rotate by b, then by a)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def rgba(r: float, g: float, b: float, a: float = 1.0) -> str:
    return vec((r, g, b, a))
