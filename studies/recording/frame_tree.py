"""The recording's frame tree: body poses relative to their parent body, from and back to world poses.

/tf holds each body's transform in its parent body's frame (MuJoCo's body tree, the root bodies under
`world`), so Foxglove's 3D panel shows the tree; readers compose it back to world poses. Files of format
1 have `world` as every parent: composing them is the identity, their poses read exactly as written.

Quaternions are wxyz. Only elementwise numpy operations, no matmul or einsum: a pose composes to the
same bits whichever other frames are composed with it, so two readers of one file agree exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import repeat

import numpy as np

from studies.recording.channels import WORLD_FRAME
from studies.recording.errors import RecordingError

Frame = tuple[np.ndarray, np.ndarray]  # (pos (3,), quat wxyz (4,))


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of rows of wxyz quaternions a (N, 4) and b (N, 4)."""
    aw, ax, ay, az = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=1,
    )


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack(
        (
            u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
        ),
        axis=1,
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows of v (N, 3) rotated by the unit quaternions q (N, 4)."""
    w, u = q[:, :1], q[:, 1:]
    return v + 2.0 * _cross(u, _cross(u, v) + w * v)


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def relative_to_parents(
    pos: np.ndarray, quat: np.ndarray, parent_pos: np.ndarray, parent_quat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """T_parent_child = inv(T_world_parent) T_world_child, row by row: (pos (N, 3), quat (N, 4))."""
    inv = _conj(parent_quat)
    return _rotate(inv, pos - parent_pos), _qmul(inv, quat)


def compose(frames: Mapping[str, tuple[str, np.ndarray, np.ndarray]]) -> dict[str, Frame]:
    """World poses from {child: (parent, pos, quat)} in parent frames, parents before children.

    A frame whose chain of parents does not reach `world` (a parent never recorded, or a cycle) cannot be
    placed and is left out."""
    out: dict[str, Frame] = {}
    pending = dict(frames)
    # A frame hung from `world` is its own world pose: old files (every parent `world`) pass through as is.
    for child, (parent, pos, quat) in frames.items():
        if parent == WORLD_FRAME:
            out[child] = (np.asarray(pos, dtype=float), np.asarray(quat, dtype=float))
            del pending[child]
    while pending:  # one level of the tree at a time, each level in one batch
        level = [c for c, (parent, _, _) in pending.items() if parent in out]
        if not level:
            break
        ppos = np.array([out[pending[c][0]][0] for c in level])
        pquat = np.array([out[pending[c][0]][1] for c in level])
        pos = np.array([pending[c][1] for c in level], dtype=float)
        quat = np.array([pending[c][2] for c in level], dtype=float)
        wpos, wquat = ppos + _rotate(pquat, pos), _qmul(pquat, quat)
        for k, c in enumerate(level):
            out[c] = (wpos[k], wquat[k])
            del pending[c]
    return out


class ParentFrames:
    """The writer's side: world poses in, poses in parent frames out, given the body tree `parents`
    ({child: parent}; a frame not in it hangs from `world`). Parents' latest world poses are kept, so a
    message may leave out parents that do not move (the static bodies, written once with the scene).
    Where each frame's parent is found (in the message, kept from before, `world`) is worked out once a
    frame list."""

    def __init__(self) -> None:
        self._world: dict[str, tuple[np.ndarray, np.ndarray, int]] = {}  # name -> (pos, quat, row) last written
        self._plans: dict[tuple, tuple] = {}

    def parents_of(self, names: Sequence[str], parents: Mapping[str, str] | None) -> tuple[str, ...]:
        if not parents:
            return (WORLD_FRAME,) * len(names)
        return tuple(parents.get(n, WORLD_FRAME) for n in names)

    def _plan(self, names: tuple[str, ...], parents: tuple[str, ...]) -> tuple:
        here = {n: k for k, n in enumerate(names)}
        inside = [(k, here[p]) for k, p in enumerate(parents) if p != WORLD_FRAME and p in here]
        outside = [(k, n, p) for k, (n, p) in enumerate(zip(names, parents, strict=True))
                   if p != WORLD_FRAME and p not in here]  # fmt: skip
        rows = np.array([k for k, _ in inside], dtype=np.intp)
        sources = np.array([j for _, j in inside], dtype=np.intp)
        return all(p == WORLD_FRAME for p in parents), rows, sources, outside

    def relative(
        self, names: Sequence[str], pos: np.ndarray, quat: np.ndarray, parents: Sequence[str]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(pos (N, 3), quat (N, 4)) of each named frame in its parent's frame. `pos` and `quat` are kept
        (the parents of later messages): the caller hands over arrays it does not change."""
        names, parents = tuple(names), tuple(parents)
        key = (names, parents)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = self._plan(names, parents)
        all_world, rows, sources, outside = plan
        ppos, pquat = np.zeros_like(pos), np.zeros_like(quat)
        pquat[:, 0] = 1.0  # identity for children of `world`
        ppos[rows], pquat[rows] = pos[sources], quat[sources]
        for k, n, p in outside:
            kept = self._world.get(p)
            if kept is None:
                raise RecordingError(f"frame {n!r}: its parent {p!r} has no pose yet; write the parent first")
            P, Q, j = kept
            ppos[k], pquat[k] = P[j], Q[j]
        rows_of = zip(repeat(pos), repeat(quat), range(len(names)))
        self._world.update(zip(names, rows_of, strict=False))
        if all_world:
            return pos, quat
        return relative_to_parents(pos, quat, ppos, pquat)
