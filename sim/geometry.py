"""Plain descriptions of what a world looks like: body poses and primitive geoms, for viewers and logs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GEOM_KINDS = ("plane", "sphere", "capsule", "ellipsoid", "cylinder", "box")


@dataclass(slots=True)
class Pose:
    """A body's pose in the world frame: position [m] and orientation as a wxyz unit quaternion."""

    name: str
    pos: np.ndarray  # (3,)
    quat: np.ndarray  # (4,) wxyz


@dataclass(frozen=True)
class GeomSpec:
    """One primitive geom fixed to a body, in that body's frame.

    `size` follows MuJoCo's convention for the kind: sphere (r), capsule and cylinder (r, half-length),
    box (half-extents x, y, z), ellipsoid (semi-axes), plane (half-x, half-y, grid spacing).
    """

    body: str
    kind: str  # one of GEOM_KINDS
    size: tuple[float, ...]
    pos: tuple[float, float, float]  # in the body frame [m]
    quat: tuple[float, float, float, float]  # wxyz, in the body frame
    rgba: tuple[float, float, float, float]
    name: str = ""
