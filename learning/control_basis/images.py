"""Image pieces of Dexter's perception: foreground masks, connected segments and their moments, the
background model per head configuration, the pinhole cameras of the stereo head and triangulation.

Image conventions: pixel (u, v) = (column, row), pixel centres at integer + 0.5, v down; normalised
coordinates (x, y) = ((u − W/2)/f, (v − H/2)/f) with f = (H/2)/tan(fovy/2). Camera frame: x right, y down,
z along the optical axis, which is the tilt body's +x (sim: xyaxes "0 -1 0 0 0 1").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

CAMERA_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: camera x, y, z
# (stored head, current head) -> (rows, cols) [px, float]: where each current pixel lies in the stored view
Warp = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Segment:
    """A connected foreground region: area [px], centroid (u, v) [px], covariance [px²], mean RGB."""

    area: int
    centroid: np.ndarray
    covariance: np.ndarray
    colour: np.ndarray

    @property
    def principal_variances(self) -> np.ndarray:
        """The variances along the principal axes, largest first (001 Fig. 7)."""
        return np.linalg.eigvalsh(self.covariance)[::-1]


def _cross(mask: np.ndarray, erode: bool) -> np.ndarray:
    out = mask.copy()
    op = np.logical_and if erode else np.logical_or
    for a, b in (((slice(1, None),), (slice(None, -1),)), ((slice(None, -1),), (slice(1, None),))):
        out[a] = op(out[a], mask[b])
        out[:, a[0]] = op(out[:, a[0]], mask[:, b[0]])
    if erode:  # the image border counts as background
        out[[0, -1]] = out[:, [0, -1]] = False
    return out


def dilate(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    for _ in range(steps):
        mask = _cross(mask, False)
    return mask


def downsample(img: np.ndarray, width: int) -> tuple[np.ndarray, int]:
    """`img` block-averaged by the integer factor k that brings its width nearest `width`, and k."""
    H, W = img.shape[:2]
    k = max(1, int(round(W / width)))
    if k == 1:
        return img, 1
    h, w = H // k, W // k
    acc = np.zeros((h, w, img.shape[2]), np.uint16 if k <= 16 else np.uint32)  # k² x 255 fits
    for i in range(k):
        for j in range(k):
            acc += img[i : h * k : k, j : w * k : k]
    return ((acc + k * k // 2) // (k * k)).astype(np.uint8), k


def erode(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    for _ in range(steps):
        mask = _cross(mask, True)
    return mask


def foreground_mask(image, background, valid=None, threshold: float = 30.0, opening: bool = True) -> np.ndarray:
    """Pixels whose colour differs from the background by more than `threshold` in some channel; the
    opening (erode, then dilate, with a 3×3 cross) drops one-pixel lines along edges, which a background
    shifted by a fraction of a pixel leaves."""
    over = np.abs(np.subtract(image, background, dtype=np.float64)) > threshold  # no float copies first
    diff = over[..., 0]
    for c in range(1, over.shape[2]):
        diff = diff | over[..., c]
    if valid is not None:
        diff &= valid
    return _cross(_cross(diff, True), False) & diff if opening else diff


def label_components(mask: np.ndarray) -> np.ndarray:
    """4-connected labels, 1, 2, ... in the raster order of each component's first pixel (0 for
    background): scipy.ndimage's labelling."""
    return ndimage.label(mask)[0]


def find_segments(mask: np.ndarray, image: np.ndarray, min_area: int = 4) -> list[Segment]:
    """The connected regions of `mask` of at least `min_area` pixels, largest first."""
    v, u = np.nonzero(mask)
    if not len(v):
        return []
    lab = label_components(mask)
    ids, inv, counts = np.unique(lab[v, u], return_inverse=True, return_counts=True)
    uc, vc, rgb = u + 0.5, v + 0.5, image[v, u].astype(float)
    out = []
    for k in np.flatnonzero(counts >= min_area):
        sel = inv == k
        pts = np.stack((uc[sel], vc[sel]))
        cov = np.cov(pts, bias=True) if sel.sum() > 1 else np.zeros((2, 2))
        out.append(Segment(int(counts[k]), pts.mean(axis=1), cov, rgb[sel].mean(axis=0)))
    return sorted(out, key=lambda s: -s.area)


def _bilinear(img: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`img` sampled at fractional pixel indices (rows, cols); valid where all four neighbours exist."""
    H, W = img.shape[:2]
    r0, c0 = np.floor(rows).astype(int), np.floor(cols).astype(int)
    valid = (r0 >= 0) & (r0 < H - 1) & (c0 >= 0) & (c0 < W - 1)
    r0, c0 = np.clip(r0, 0, H - 2), np.clip(c0, 0, W - 2)
    fr, fc = (rows - r0)[..., None], (cols - c0)[..., None]
    f, i = img.astype(np.float32).reshape(H * W, -1), r0 * W + c0

    def at(flat: np.ndarray) -> np.ndarray:  # np.take along rows: the same values as f[r, c], ~8x faster
        return np.take(f, flat, axis=0)

    left = at(i) * (1 - fr) + at(i + W) * fr
    right = at(i + 1) * (1 - fr) + at(i + W + 1) * fr
    out = left * (1 - fc) + right * fc
    return out, valid


class BackgroundModel:
    """Per camera and head configuration (binned to `resolution` [rad]): the per-pixel median of the views
    taken there. A configuration serves once it has `min_views` views (so that an object lying still in
    one of them is voted out by views from other episodes) or a trusted view (of the empty scene). A
    query uses the nearest such configuration within `max_offset` [rad], re-projected into the current
    view: by `warp` (the rotation between the two camera poses, a homography) when given, else by the
    image translation the pan/tilt difference causes (clean for a few hundredths of a radian)."""

    def __init__(self, resolution=0.02, max_views: int = 5, min_views: int = 3, max_offset: float = 0.2):
        self.resolution, self.max_views, self.max_offset = resolution, max_views, max_offset
        self.min_views = min_views
        self.trusted: set[tuple[str, int, int]] = set()
        self.views: dict[tuple[str, int, int], list[np.ndarray]] = {}
        self.heads: dict[tuple[str, int, int], np.ndarray] = {}  # the head (pan, tilt) of the first view
        self._median: dict[tuple[str, int, int], np.ndarray] = {}
        self._warped: dict[str, tuple] = {}  # camera -> (key and head, the warped view): the last query

    def key(self, camera: str, head) -> tuple[str, int, int]:
        return (camera, *(int(round(float(q) / self.resolution)) for q in head[:2]))

    def add(self, camera: str, head, image: np.ndarray, trusted: bool = False) -> None:
        k = self.key(camera, head)
        if trusted and k not in self.trusted:
            self.trusted.add(k)
            self.views.pop(k, None)
            self.heads.pop(k, None)
        elif not trusted and k in self.trusted:  # views of the empty scene are not outvoted by the ball
            return
        self.heads.setdefault(k, np.asarray(head[:2], float).copy())
        self.views.setdefault(k, []).append(np.asarray(image, np.uint8).copy())
        del self.views[k][: -self.max_views]
        self._median.pop(k, None)
        self._warped.clear()

    def background(
        self, camera: str, head, focal: float, warp: Warp | None = None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(background image, valid mask) for `camera` at head (pan, tilt), or None where nothing is stored."""
        keys = [k for k in self.views if k[0] == camera and (k in self.trusted or len(self.views[k]) >= self.min_views)]
        if not keys:
            return None
        stored = np.array([self.heads[k] for k in keys])
        head = np.asarray(head[:2], float)
        delta = head - stored
        i = int(np.argmin(np.abs(delta).max(axis=1)))
        if np.abs(delta[i]).max() > self.max_offset:
            return None
        k = keys[i]
        if k not in self._median:
            self._median[k] = np.median(np.stack(self.views[k]), axis=0).astype(np.uint8)
        img = self._median[k]
        if warp is not None:
            # A still head asks for the same view again and again (tracking converged): warp it once.
            memo = (k, *np.round(head, 5))
            if self._warped.get(camera, (None,))[0] != memo:
                self._warped[camera] = (memo, _bilinear(img, *warp(stored[i], head)))
            return self._warped[camera][1]
        H, W = img.shape[:2]
        du, dv = int(round(focal * delta[i][0])), int(round(-focal * delta[i][1]))
        uu, vv = np.arange(W) - du, np.arange(H) - dv  # current (v, u) shows stored (v − dv, u − du)
        valid = ((vv >= 0) & (vv < H))[:, None] & ((uu >= 0) & (uu < W))[None, :]
        return img[np.clip(vv, 0, H - 1)][:, np.clip(uu, 0, W - 1)], valid


@dataclass(frozen=True)
class PinholeCamera:
    width: int
    height: int
    fovy_deg: float = 60.0

    @property
    def focal(self) -> float:
        return (self.height / 2) / np.tan(np.radians(self.fovy_deg) / 2)

    def normalised(self, uv) -> np.ndarray:
        return (np.asarray(uv, float) - (self.width / 2, self.height / 2)) / self.focal

    def project(self, p_cam) -> np.ndarray:
        """(u, v) [px] of a point in the camera frame."""
        p = np.asarray(p_cam, float)
        return self.focal * p[:2] / p[2] + (self.width / 2, self.height / 2)

    def rays(self) -> np.ndarray:
        """(H, W, 3) directions [x, y, 1] through every pixel centre, camera frame."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        x, y = (u - self.width / 2) / self.focal, (v - self.height / 2) / self.focal
        return np.stack((x, y, np.ones_like(x)), axis=-1)


def camera_pose(kinematics: Any, head, offset, body: str = "head_tilt") -> tuple[np.ndarray, np.ndarray]:
    """(R_world_cam, p_world_cam [m]) of a camera at `offset` in the tilt body, head = (pan, tilt)."""
    joints = {"head_pan": float(head[0]), "head_tilt": float(head[1])}
    return kinematics.rotation(body, joints) @ CAMERA_IN_BODY, kinematics.position(body, joints, offset)


def rotation_warp(kinematics: Any, camera: PinholeCamera, offset) -> Warp:
    """The warp of a camera on the pan/tilt head: a current pixel's ray, rotated into the stored camera's
    frame and projected (the camera's small translation, a few millimetres, is neglected)."""
    rays = camera.rays().reshape(-1, 3)
    cx, cy, f = camera.width / 2, camera.height / 2, camera.focal

    def warp(stored_head, head):
        R0, _ = camera_pose(kinematics, stored_head, offset)
        R1, _ = camera_pose(kinematics, head, offset)
        d = rays @ (R0.T @ R1).T
        z = np.where(d[:, 2] > 1e-6, d[:, 2], np.nan)
        cols = (f * d[:, 0] / z + cx - 0.5).reshape(camera.height, camera.width)
        rows = (f * d[:, 1] / z + cy - 0.5).reshape(camera.height, camera.width)
        return np.nan_to_num(rows, nan=-10.0), np.nan_to_num(cols, nan=-10.0)

    return warp


def triangulate(origins, directions) -> np.ndarray:
    """The point closest (least squares) to rays o + t·d: the midpoint of the common normal for two."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for o, d in zip(origins, directions, strict=True):
        d = np.asarray(d, float) / np.linalg.norm(d)
        P = np.eye(3) - np.outer(d, d)
        A, b = A + P, b + P @ np.asarray(o, float)
    return np.linalg.solve(A, b)


def triangulate_consistent(origins, directions, ray_gap: float, min_range: float = 0.2) -> np.ndarray | None:
    """`triangulate`, or None when the rays saw two things: a ray passes farther than `ray_gap` [m] from
    the point, or meets it behind or closer than `min_range` [m] to its camera."""
    point = triangulate(origins, directions)
    for o, d in zip(origins, directions, strict=True):
        d = np.asarray(d, float) / np.linalg.norm(d)
        along = float((point - o) @ d)
        if along < min_range or np.linalg.norm(point - o - along * d) > ray_gap:
            return None
    return point
