"""Primitive geoms as instances of a few unit meshes, and their world poses from body poses (numpy).

Each MuJoCo primitive becomes scaled instances of a unit sphere, cylinder or cube: an ellipsoid is a
scaled sphere, a capsule a cylinder plus two sphere caps, a plane a thin box. One batch per unit mesh
and role lets the viewer send a whole moving robot as a handful of batched nodes (platform-notes: ~1 ms a
frame instead of ~5 ms for one node per geom).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sim.geometry import GeomSpec, Pose

UNIT_MESHES = ("sphere", "cylinder", "box")
PLANE_HALF_SIZE = 5.0  # [m] for an infinite MuJoCo plane (size 0)
PLANE_THICKNESS = 0.002  # [m]
WORLD = "world"  # the root frame: geoms on it (the floor) need no pose


@dataclass
class GeomBatch:
    """Instances of one unit mesh: which body each follows, its pose in that body, scale and colour."""

    mesh: str  # one of UNIT_MESHES
    bodies: list[str] = field(default_factory=list)
    local_pos: list[np.ndarray] = field(default_factory=list)
    local_quat: list[np.ndarray] = field(default_factory=list)
    scale: list[np.ndarray] = field(default_factory=list)
    rgba: list[np.ndarray] = field(default_factory=list)

    def add(self, body: str, pos, quat, scale, rgba) -> None:
        self.bodies.append(body)
        self.local_pos.append(np.asarray(pos, dtype=float))
        self.local_quat.append(np.asarray(quat, dtype=float))
        self.scale.append(np.asarray(scale, dtype=float))
        self.rgba.append(np.asarray(rgba, dtype=float))

    def __len__(self) -> int:
        return len(self.bodies)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (np.array(self.local_pos), np.array(self.local_quat), np.array(self.scale), np.array(self.rgba))

    def colours(self) -> np.ndarray:
        return np.clip(np.round(np.array(self.rgba)[:, :3] * 255), 0, 255).astype(np.uint8)


def batch_geoms(geoms: Iterable[GeomSpec]) -> dict[str, GeomBatch]:
    """Unit-mesh instances of the geoms, by mesh name (empty batches left out)."""
    batches = {mesh: GeomBatch(mesh) for mesh in UNIT_MESHES}
    for g in geoms:
        pos, quat, rgba = np.array(g.pos), np.array(g.quat), g.rgba
        if g.kind == "sphere":
            batches["sphere"].add(g.body, pos, quat, [g.size[0]] * 3, rgba)
        elif g.kind == "ellipsoid":
            batches["sphere"].add(g.body, pos, quat, g.size[:3], rgba)
        elif g.kind == "box":
            batches["box"].add(g.body, pos, quat, [2 * s for s in g.size[:3]], rgba)
        elif g.kind == "cylinder":
            r, h = g.size[:2]
            batches["cylinder"].add(g.body, pos, quat, [r, r, 2 * h], rgba)
        elif g.kind == "capsule":
            r, h = g.size[:2]
            batches["cylinder"].add(g.body, pos, quat, [r, r, 2 * h], rgba)
            axis = quat_rotate(quat, np.array([0.0, 0.0, 1.0]))
            for sign in (1.0, -1.0):
                batches["sphere"].add(g.body, pos + sign * h * axis, quat, [r] * 3, rgba)
        elif g.kind == "plane":
            hx, hy = (s if s > 0 else PLANE_HALF_SIZE for s in g.size[:2])
            down = quat_rotate(quat, np.array([0.0, 0.0, -PLANE_THICKNESS / 2]))
            batches["box"].add(g.body, pos + down, quat, [2 * hx, 2 * hy, PLANE_THICKNESS], rgba)
    return {name: b for name, b in batches.items() if len(b)}


class BatchPoser:
    """Turns body poses into the world poses of one batch's instances, vectorised."""

    def __init__(self, batch: GeomBatch, body_order: Sequence[str]):
        index = {name: i for i, name in enumerate(body_order)}
        missing = sorted({b for b in batch.bodies if b not in index})
        if missing:
            raise ValueError(f"bodies without poses: {missing}")
        self.body_index = np.array([index[b] for b in batch.bodies], dtype=int)
        self.local_pos, self.local_quat, self.scale, _ = batch.arrays()

    def poses(self, body_pos: np.ndarray, body_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N, 3), wxyz (N, 4)) of the instances, given (B, 3) and (B, 4) body poses."""
        p, q = body_pos[self.body_index], body_quat[self.body_index]
        return p + quat_rotate(q, self.local_pos), quat_multiply(q, self.local_quat)


@dataclass(frozen=True)
class PoseTolerance:
    """How far a body may move before the viewer's picture of it is sent again: `pos_m` [m] in any
    coordinate, `quat` in any wxyz component (1e-3 is ~0.1 degrees)."""

    pos_m: float = 1e-4
    quat: float = 1e-3

    def moved(self, sent: tuple[np.ndarray, np.ndarray], pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Per body, whether it moved more than this since `sent` ((B, 3) pos, (B, 4) wxyz as last sent)."""
        return (np.abs(pos - sent[0]).max(axis=1) > self.pos_m) | (np.abs(quat - sent[1]).max(axis=1) > self.quat)


def stack_poses(poses: Sequence[Pose]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, (B, 3) positions and (B, 4) wxyz of the poses, plus the world frame (identity) if absent."""
    names = [p.name for p in poses]
    pos = [p.pos for p in poses]
    quat = [p.quat for p in poses]
    if WORLD not in names:
        names.append(WORLD)
        pos.append(np.zeros(3))
        quat.append(np.array([1.0, 0.0, 0.0, 0.0]))
    return names, np.array(pos, dtype=float).reshape(-1, 3), np.array(quat, dtype=float).reshape(-1, 4)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions, broadcast over leading axes."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v by wxyz unit quaternions q (broadcast): v + 2w(u×v) + 2u×(u×v)."""
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis, broadcast (np.cross's checks cost more than the product for a few rows)."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
