"""Dexter's senses for the control basis (001 §III-A): background subtraction per head configuration,
foreground segments with first and second moments, stereo triangulation, fingertip responses, and F.

Image conventions: pixel (u, v) = (column, row), pixel centres at integer + 0.5, v down; normalised
coordinates (x, y) = ((u − W/2)/f, (v − H/2)/f) with f = (H/2)/tan(fovy/2). Camera frame: x right, y down,
z along the optical axis, which is the tilt body's +x (sim: xyaxes "0 -1 0 0 0 1").
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CAMERA_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: camera x, y, z
TIPS = tuple(f"{s}_hand_f{i}" for s in ("left", "right") for i in (1, 2, 3))
BLOB = ("u", "v", "area", "var1", "var2", "x", "y", "z")  # per segment: moments (normalised units), 3D [m]
FEATURE_NAMES = (*(f"obj_{k}" for k in BLOB), *(f"other_{k}" for k in BLOB), "n_segments", *(f"tip_{t}" for t in TIPS))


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


def foreground_mask(image, background, valid=None, threshold: float = 30.0, opening: bool = True) -> np.ndarray:
    """Pixels whose colour differs from the background by more than `threshold` in some channel; the
    opening (erode, then dilate, with a 3×3 cross) drops one-pixel lines along edges, which a background
    shifted by a fraction of a pixel leaves."""
    diff = np.abs(image.astype(float) - background.astype(float)).max(axis=2) > threshold
    if valid is not None:
        diff &= valid
    return _cross(_cross(diff, True), False) & diff if opening else diff


def label_components(mask: np.ndarray) -> np.ndarray:
    """4-connected labels (the smallest flat index in each component; H·W for background), by min
    propagation with pointer jumping: a few dozen vectorised rounds, no Python loop over pixels."""
    H, W = mask.shape
    none = H * W
    lab = np.where(mask, np.arange(H * W).reshape(H, W), none)
    while True:
        m = lab.copy()
        m[1:] = np.minimum(m[1:], lab[:-1])
        m[:-1] = np.minimum(m[:-1], lab[1:])
        m[:, 1:] = np.minimum(m[:, 1:], lab[:, :-1])
        m[:, :-1] = np.minimum(m[:, :-1], lab[:, 1:])
        flat = np.where(mask, m, none).ravel()
        fg = flat < none
        flat[fg] = flat[flat[fg]]  # jump to the label's own label: still inside the component, smaller
        m = flat.reshape(H, W)
        if np.array_equal(m, lab):
            return lab
        lab = m


def find_segments(mask: np.ndarray, image: np.ndarray, min_area: int = 4) -> list[Segment]:
    """The connected regions of `mask` of at least `min_area` pixels, largest first."""
    lab = label_components(mask)
    v, u = np.nonzero(mask)
    if not len(v):
        return []
    ids, inv, counts = np.unique(lab[v, u], return_inverse=True, return_counts=True)
    uc, vc, rgb = u + 0.5, v + 0.5, image[v, u].astype(float)
    out = []
    for k in np.flatnonzero(counts >= min_area):
        sel = inv == k
        pts = np.stack((uc[sel], vc[sel]))
        cov = np.cov(pts, bias=True) if sel.sum() > 1 else np.zeros((2, 2))
        out.append(Segment(int(counts[k]), pts.mean(axis=1), cov, rgb[sel].mean(axis=0)))
    return sorted(out, key=lambda s: -s.area)


class BackgroundModel:
    """Per camera and head configuration (binned to `resolution` [rad]): the per-pixel median of the views
    taken there. A configuration serves once it has `min_views` views (so that an object lying still in
    one of them is voted out by views from other episodes) or a trusted view (of the empty scene). A
    query uses the nearest such configuration within `max_offset` [rad], shifted by the image translation
    the pan/tilt difference causes (rotation about the optical centre: a few hundredths of a radian are
    clean; beyond, near parts such as the arms show parallax and leave spurious regions)."""

    def __init__(self, resolution=0.02, max_views: int = 5, min_views: int = 3, max_offset: float = 0.2):
        self.resolution, self.max_views, self.max_offset = resolution, max_views, max_offset
        self.min_views = min_views
        self.trusted: set[tuple[str, int, int]] = set()
        self.views: dict[tuple[str, int, int], list[np.ndarray]] = {}
        self.heads: dict[tuple[str, int, int], np.ndarray] = {}  # the head (pan, tilt) of the first view
        self._median: dict[tuple[str, int, int], np.ndarray] = {}

    def key(self, camera: str, head) -> tuple[str, int, int]:
        return (camera, *(int(round(float(q) / self.resolution)) for q in head[:2]))

    def add(self, camera: str, head, image: np.ndarray, trusted: bool = False) -> None:
        k = self.key(camera, head)
        if trusted:
            self.trusted.add(k)
        elif k in self.trusted:  # views of the empty scene are not to be outvoted by views with the ball
            return
        self.heads.setdefault(k, np.asarray(head[:2], float).copy())
        self.views.setdefault(k, []).append(np.asarray(image, np.uint8).copy())
        del self.views[k][: -self.max_views]
        self._median.pop(k, None)

    def background(self, camera: str, head, focal: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(background image, valid mask) for `camera` at head (pan, tilt), or None where nothing is stored."""
        keys = [k for k in self.views if k[0] == camera and (k in self.trusted or len(self.views[k]) >= self.min_views)]
        if not keys:
            return None
        stored = np.array([self.heads[k] for k in keys])
        delta = np.asarray(head[:2], float) - stored
        i = int(np.argmin(np.abs(delta).max(axis=1)))
        if np.abs(delta[i]).max() > self.max_offset:
            return None
        k = keys[i]
        if k not in self._median:
            self._median[k] = np.median(np.stack(self.views[k]), axis=0).astype(np.uint8)
        img = self._median[k]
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


def camera_pose(kinematics: Any, head, offset, body: str = "head_tilt") -> tuple[np.ndarray, np.ndarray]:
    """(R_world_cam, p_world_cam [m]) of a camera at `offset` in the tilt body, head = (pan, tilt)."""
    joints = {"head_pan": float(head[0]), "head_tilt": float(head[1])}
    return kinematics.rotation(body, joints) @ CAMERA_IN_BODY, kinematics.position(body, joints, offset)


def triangulate(origins, directions) -> np.ndarray:
    """The point closest (least squares) to rays o + t·d: the midpoint of the common normal for two."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for o, d in zip(origins, directions, strict=True):
        d = np.asarray(d, float) / np.linalg.norm(d)
        P = np.eye(3) - np.outer(d, d)
        A, b = A + P, b + P @ np.asarray(o, float)
    return np.linalg.solve(A, b)


def fingertip_responses(fingertip_force: dict[str, np.ndarray]) -> dict[str, float]:
    """|f| [N] of each 6-axis load cell (missing tips read 0)."""
    return {t: float(np.linalg.norm(np.asarray(fingertip_force.get(t, np.zeros(3)))[:3])) for t in TIPS}


@dataclass(frozen=True)
class PerceptionConfig:
    cameras: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {"head_left": (0.081, 0.06, 0.0), "head_right": (0.081, -0.06, 0.0)}
    )
    fovy_deg: float = 60.0
    threshold: float = 30.0  # colour difference from the background [0..255]
    min_area: float = 2e-4  # smallest segment [fraction of the image]
    other_min_area: float = 0.01  # a large second region (a person) [fraction of the image]
    object_chromaticity: tuple[float, float, float] = (0.642, 0.304, 0.054)  # the ball: rgb / (r + g + b)
    chromaticity_tolerance: float = 0.12
    still_speed: float = 0.05  # [rad/s]: images taken with the head slower than this are learned from
    learn_background: bool = True  # one view per head configuration per episode into the median
    contact_force: float = 0.5  # [N] a tactile event starts above this...
    release_force: float = 0.2  # ... and can recur once the hand's largest tip force fell below this
    position_smoothing: float = 0.2  # weight of a new triangulation in the running estimate
    position_jump: float = 0.1  # [m] a triangulation this far from the estimate restarts it (moved)


@dataclass
class Percept:
    segments: dict[str, list[Segment]]
    object: dict[str, Segment]  # camera -> the object's segment this step
    other: dict[str, Segment]  # camera -> the largest other region this step
    object_position: np.ndarray | None  # latest triangulation this episode [m], world frame
    other_position: np.ndarray | None
    target_image: np.ndarray | None  # the object's normalised image position, mean over cameras, now
    tip_force: dict[str, float]
    new_regions: int  # regions (object, other) first seen this episode, this step
    tactile_events: int
    features: np.ndarray  # F, see FEATURE_NAMES (NaN where undefined)


class Perception:
    """Frames in, percepts out. Keeps the background model across episodes and what was found per episode."""

    def __init__(self, kinematics: Any = None, config: PerceptionConfig | None = None):
        self.kinematics, self.config = kinematics, config or PerceptionConfig()
        self.background = BackgroundModel()
        self.begin_episode()

    def begin_episode(self) -> None:
        self._found: set[str] = set()
        self._learned: set[tuple] = set()
        self._touching = {"left": False, "right": False}
        self._positions: dict[str, np.ndarray] = {}
        self._last_image_time, self._visual, self._image_head = None, ({}, {}, {}, None), None
        self._head_log: deque[tuple[float, np.ndarray]] = deque(maxlen=100)
        self._sizes: dict[str, tuple[int, int]] = {}  # camera -> (W, H) of its last image

    def learn_background(self, frame: Any, trusted: bool = True, head=None) -> None:
        """Add the frame's images as background views at its head configuration; trusted: of the empty scene."""
        for cam, img in frame.images.items():
            if cam in self.config.cameras:
                self.background.add(cam, frame.joint_pos["head"] if head is None else head, img, trusted)

    def _segment(self, frame: Any, head: np.ndarray) -> tuple[dict, dict, dict, np.ndarray | None]:
        cfg = self.config
        segs, obj, other, target = {}, {}, {}, []
        for cam in cfg.cameras:
            img = frame.images.get(cam)
            if img is None:
                continue
            H, W = img.shape[:2]
            self._sizes[cam] = (W, H)
            camera = PinholeCamera(W, H, cfg.fovy_deg)
            bg = self.background.background(cam, head, camera.focal)
            segs[cam] = (
                []
                if bg is None
                else find_segments(foreground_mask(img, *bg, cfg.threshold), img, max(2, int(cfg.min_area * H * W)))
            )
            chroma = [np.linalg.norm(s.colour / max(s.colour.sum(), 1e-9) - cfg.object_chromaticity) for s in segs[cam]]
            if chroma and min(chroma) < cfg.chromaticity_tolerance:
                obj[cam] = segs[cam][int(np.argmin(chroma))]
                target.append(camera.normalised(obj[cam].centroid))
            rest = [s for s in segs[cam] if s is not obj.get(cam) and s.area >= cfg.other_min_area * H * W]
            if rest:
                other[cam] = rest[0]
        return segs, obj, other, (np.mean(target, axis=0) if target else None)

    def _triangulate(self, frame: Any, head: np.ndarray, found: dict[str, Segment]) -> np.ndarray | None:
        if self.kinematics is None or len(found) < 2:
            return None
        origins, dirs = [], []
        for cam, seg in found.items():
            x, y = PinholeCamera(*self._sizes[cam], self.config.fovy_deg).normalised(seg.centroid)
            R, p = camera_pose(self.kinematics, head, self.config.cameras[cam])
            origins.append(p)
            dirs.append(R @ np.array([x, y, 1.0]))
        return triangulate(origins, dirs)

    def _fuse(self, role: str, p: np.ndarray) -> None:
        """Average the triangulations of a still region (one pixel of disparity is centimetres of depth at
        the table's distances); a jump means the region moved and restarts the estimate."""
        old, w = self._positions.get(role), self.config.position_smoothing
        jump = old is None or np.linalg.norm(p - old) > self.config.position_jump
        self._positions[role] = p if jump else (1 - w) * old + w * p

    def perceive(self, frame: Any) -> Percept:
        cfg = self.config
        head = np.asarray(frame.joint_pos["head"], float)
        self._head_log.append((float(frame.time), head.copy()))
        if frame.images and frame.image_time != self._last_image_time:
            # Images may be older than the joint readings (10 Hz against 100 Hz): use the head of their time.
            t = frame.time if frame.image_time is None else frame.image_time
            self._image_head = min(self._head_log, key=lambda th: abs(th[0] - t))[1]
            self._last_image_time = frame.image_time
            self._visual = self._segment(frame, self._image_head)
            for role, found in (("object", self._visual[1]), ("other", self._visual[2])):
                p = self._triangulate(frame, self._image_head, found)
                if p is not None:
                    self._fuse(role, p)
            key = self.background.key("", self._image_head)[1:]
            still = float(np.abs(frame.joint_vel["head"]).max()) < cfg.still_speed
            if still and cfg.learn_background and key not in self._learned:
                self._learned.add(key)
                self.learn_background(frame, trusted=False, head=self._image_head)
        segs, obj, other, target = self._visual
        if target is not None:  # where the feature is now, after the head moved since the image
            moved = head - self._image_head
            target = target + np.array([moved[0], -moved[1]])
        new = 0
        for role, found in (("object", obj), ("other", other)):
            if found and role not in self._found:
                self._found.add(role)
                new += 1
        tips = fingertip_responses(frame.fingertip_force)
        tactile = 0
        for side in self._touching:
            peak = max(tips[f"{side}_hand_f{i}"] for i in (1, 2, 3))
            if not self._touching[side] and peak > cfg.contact_force:
                self._touching[side], tactile = True, tactile + 1
            elif peak < cfg.release_force:
                self._touching[side] = False
        features = self._features(segs, obj, other, tips)
        return Percept(
            segs,
            obj,
            other,
            self._positions.get("object"),
            self._positions.get("other"),
            target,
            tips,
            new,
            tactile,
            features,
        )

    def _features(self, segs, obj, other, tips) -> np.ndarray:
        F = []
        for role, found in (("object", obj), ("other", other)):
            cam = next(iter(found), None)  # the left camera when it sees the region (001 Fig. 7)
            if cam is None:
                F += [np.nan] * 5
            else:
                camera, s = PinholeCamera(*self._sizes[cam], self.config.fovy_deg), found[cam]
                f2 = camera.focal**2
                F += [*camera.normalised(s.centroid), s.area / f2, *(s.principal_variances / f2)]
            F += list(self._positions.get(role, np.full(3, np.nan)))
        F.append(float(max((len(v) for v in segs.values()), default=0)))
        F += [tips[t] for t in TIPS]
        return np.array(F, float)
