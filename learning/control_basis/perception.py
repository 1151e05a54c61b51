"""Dexter's senses for the control basis (001 §III-A): background subtraction per head configuration,
the ball found by its colour among the foreground, other (large) foreground regions with the robot's own
arms masked out, first and second moments, stereo triangulation, fingertip responses, and F.

The robot knows its own body: the links of both arms, placed by its kinematics at the joint angles of the
image's time, are projected into each view, and foreground pixels there are never "other" regions (so a
moving arm neither earns the new-region reward nor looks like a person). The ball is segmented by colour
inside the foreground, so a hand touching it does not merge the two.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.control_basis.body import body_mask_at, self_points
from learning.control_basis.images import (
    CAMERA_IN_BODY,
    BackgroundModel,
    PinholeCamera,
    Segment,
    camera_pose,
    dilate,
    downsample,
    erode,
    find_segments,
    foreground_mask,
    label_components,
    rotation_warp,
    triangulate,
    triangulate_consistent,
)

__all__ = [
    "BLOB",
    "CAMERA_IN_BODY",
    "FEATURE_NAMES",
    "TIPS",
    "BackgroundModel",
    "Percept",
    "Perception",
    "PerceptionConfig",
    "PinholeCamera",
    "Segment",
    "camera_pose",
    "find_segments",
    "foreground_mask",
    "label_components",
    "self_points",
    "triangulate",
]

TIPS = tuple(f"{s}_hand_f{i}" for s in ("left", "right") for i in (1, 2, 3))
# Per segment: its position in Dexter's frame [m], then its image moments (normalised units). Positions
# come first: Algorithm 1 breaks near-ties by order, and a stereo pair's image coordinates and areas are
# also depth cues (the left camera's u of a fixated ball is half its disparity), but in the head's frame.
BLOB = ("x", "y", "z", "u", "v", "area", "var1", "var2")
FEATURE_NAMES = (*(f"obj_{k}" for k in BLOB), *(f"other_{k}" for k in BLOB), "n_segments", *(f"tip_{t}" for t in TIPS))


def fingertip_responses(fingertip_force: dict[str, np.ndarray]) -> dict[str, float]:
    """|f| [N] of each 6-axis load cell (missing tips read 0). sqrt(f·f) is what np.linalg.norm computes
    for a vector, the same bits, without its per-call overhead (it ran 6 times a control step)."""
    out = {}
    for t in TIPS:
        f = fingertip_force.get(t)
        v = _NO_FORCE if f is None else np.asarray(f, float)[:3]
        out[t] = math.sqrt(float(v.dot(v)))
    return out


_NO_FORCE = np.zeros(3)


@dataclass(frozen=True)
class PerceptionConfig:
    cameras: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {"head_left": (0.081, 0.06, 0.0), "head_right": (0.081, -0.06, 0.0)}
    )
    fovy_deg: float = 60.0
    process_width: int = 160  # wider images are block-averaged to about this for segmentation [px]
    threshold: float = 30.0  # colour difference from the background [0..255]
    min_area: float = 2e-4  # smallest segment [fraction of the image]
    other_min_area: float = 0.01  # a large second region (a person) [fraction of the image]
    object_chromaticity: tuple[float, float, float] = (0.642, 0.304, 0.054)  # the ball: rgb / (r + g + b)
    chromaticity_tolerance: float = 0.12
    min_brightness: float = 60.0  # r + g + b below this has no reliable chromaticity
    still_speed: float = 0.05  # [rad/s]: images taken with the head slower than this are learned from
    learn_background: bool = True  # one view per head configuration per episode into the median
    background_offset: float = 0.2  # [rad] farthest stored head configuration a view may be warped from
    mask_self: bool = True  # the robot's own arms are never "other" regions (needs kinematics)
    contact_force: float = 1.5  # [N] on two tips, a tactile event starts (a finger swinging open reads ~0.7)...
    release_force: float = 0.5  # ... and can recur once the second largest tip force fell below this
    position_smoothing: float = 0.2  # weight of a new triangulation in the running estimate
    position_jump: float = 0.1  # [m] a triangulation this far from the estimate restarts it (moved)
    ray_gap: float = 0.01  # [m] two views' rays must pass this near their triangulated point
    silhouette: float = 0.85  # a view of the object with less of its largest area × depth² is partial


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
    """Frames in, percepts out. Keeps the background model across episodes and what was found per episode.

    F holds, per role (the object, the largest other region), the moments of its latest sighting in this
    episode (an area of 0 until it is seen: a region that is not there has no pixels) and its position.
    """

    def __init__(self, kinematics: Any = None, config: PerceptionConfig | None = None):
        self.kinematics, self.config = kinematics, config or PerceptionConfig()
        self.background = BackgroundModel(max_offset=self.config.background_offset)
        self._warps: dict[tuple[str, int, int], Any] = {}
        self._background_self = None  # the arms where they were in the background views (points, radii)
        self._self_cache, self._occluded = None, set()
        self.begin_episode()

    def begin_episode(self) -> None:
        self._found: set[str] = set()
        self._learned: set[tuple] = set()
        self._touching = {"left": False, "right": False}
        self._positions: dict[str, np.ndarray] = {}
        self._moments: dict[str, list[float]] = {}  # role -> latest (u, v, area, var1, var2) this episode
        self._silhouette: dict[str, float] = {}  # camera -> the object's largest area × depth² [px m²]
        self._last_image_time, self._visual, self._image_joints = None, ({}, {}, {}, None), None
        self._joint_log: deque[tuple[float, dict[str, np.ndarray]]] = deque(maxlen=30)
        self._sizes: dict[str, tuple[int, int]] = {}  # camera -> (W, H) of its last processed image
        self._cams: dict[tuple[str, str], PinholeCamera] = {}  # (role, camera) -> the segment's pixel grid

    def learn_background(self, frame: Any, trusted: bool = True, head=None) -> None:
        """Add the frame's images as background views at its head configuration; trusted: of the empty scene.
        Where the arms were in these views is remembered: once they move, what they hid is no new region."""
        if self.kinematics is not None and self.config.mask_self:
            arms = {g: np.asarray(q, float).copy() for g, q in frame.joint_pos.items() if g.endswith("_arm")}
            self._background_self = (arms, *self_points(self.kinematics, frame.joint_pos))
        for cam, img in frame.images.items():
            if cam in self.config.cameras:
                small = downsample(img, self.config.process_width)[0]
                self.background.add(cam, frame.joint_pos["head"] if head is None else head, small, trusted)

    def _warp(self, cam: str, W: int, H: int):
        if self.kinematics is None:
            return None
        key = (cam, W, H)
        if key not in self._warps:
            pinhole = PinholeCamera(W, H, self.config.fovy_deg)
            self._warps[key] = rotation_warp(self.kinematics, pinhole, self.config.cameras[cam])
        return self._warps[key]

    def _self_mask(self, cam: str, camera: PinholeCamera, head, joints, ys, xs) -> np.ndarray:
        """Which of the pixels (ys, xs) show the robot's own arms."""
        if self.kinematics is None or not self.config.mask_self or not len(ys):
            return np.zeros(len(ys), bool)
        if self._self_cache is None:
            points, radii = self_points(self.kinematics, joints)
            if self._background_self is not None:
                arms, bg_points, bg_radii = self._background_self
                moved = any(np.abs(np.asarray(joints.get(g, q), float) - q).max() > 1e-3 for g, q in arms.items())
                if moved:  # where the arms were in the background views shows something else now
                    points, radii = np.concatenate((points, bg_points)), np.concatenate((radii, bg_radii))
            self._self_cache = points, radii
        points, radii = self._self_cache
        R, p = camera_pose(self.kinematics, head, self.config.cameras[cam])
        return body_mask_at(points, radii, R, p, camera, ys, xs)

    def _segment(self, frame: Any, head: np.ndarray, joints) -> tuple[dict, dict, dict, np.ndarray | None]:
        cfg = self.config
        segs, obj, other, target = {}, {}, {}, []
        self._self_cache, self._occluded = None, set()
        for cam in cfg.cameras:
            full = frame.images.get(cam)
            if full is None:
                continue
            img, k = downsample(full, cfg.process_width)
            H, W = img.shape[:2]
            self._sizes[cam] = (W, H)
            camera = PinholeCamera(W, H, cfg.fovy_deg)
            bg = self.background.background(cam, head, camera.focal, self._warp(cam, W, H))
            if bg is None:
                segs[cam] = []
                continue
            raw = foreground_mask(img, *bg, cfg.threshold, opening=False)
            fg = dilate(erode(raw)) & raw
            orange = self._orange(img, dilate(fg, 2))  # only near the foreground: all that is read of it
            min_px = max(2, int(cfg.min_area * H * W))
            near_ball = dilate(fg & orange, 2)
            # The ball from every orange pixel near the orange foreground (the opening's cross nibbles a
            # small disc unevenly; a tenth of a pixel of disparity is a centimetre of depth).
            ball_mask = orange & near_ball
            balls = find_segments(ball_mask, img, min_px)
            if ball_mask[[0, -1]].any() or ball_mask[:, [0, -1]].any():
                self._occluded.add(cam)  # cut by the image's border: its centroid is not its centre
            # Other regions: the foreground opened twice over, so that the one- and two-pixel seams a
            # warped background leaves along near edges (the camera is not on the head's axes) go.
            rest = dilate(erode(raw, 2), 2) & raw & ~near_ball
            ys, xs = np.nonzero(rest)
            mine = self._self_mask(cam, camera, head, joints, ys, xs)
            rest[ys[mine], xs[mine]] = False
            if balls and mine.any():  # the robot's own hand (or arm) next to the ball hides part of it
                ring = dilate(near_ball, 1) & ~near_ball
                if ring[ys[mine], xs[mine]].any():
                    self._occluded.add(cam)
            others = find_segments(rest, img, min_px)
            segs[cam] = balls[:1] + others
            self._cams[("other", cam)] = camera
            if balls:
                ball, fine = self._refine(full, balls[0], k), PinholeCamera(W * k, H * k, cfg.fovy_deg)
                obj[cam], self._cams[("object", cam)] = ball, fine
                target.append(fine.normalised(ball.centroid))
            if others and others[0].area >= cfg.other_min_area * H * W:
                other[cam] = others[0]
        return segs, obj, other, (np.mean(target, axis=0) if target else None)

    def _orange(self, img: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
        """Pixels of the ball's colour; with `where`, tested there only (False elsewhere)."""
        cfg = self.config
        rgb = img.astype(float) if where is None else img[where].astype(float)
        total = rgb.sum(axis=-1)
        chroma = rgb / np.maximum(total, 1e-9)[..., None]
        close = np.linalg.norm(chroma - cfg.object_chromaticity, axis=-1) < cfg.chromaticity_tolerance
        if where is None:
            return close & (total > cfg.min_brightness)
        out = np.zeros(img.shape[:2], bool)
        out[where] = close & (total > cfg.min_brightness)
        return out

    def _refine(self, full: np.ndarray, seg: Segment, k: int) -> Segment:
        """The ball's segment at the camera's own resolution: the orange pixels in a window around the
        coarse segment (nothing else in the scene has the ball's colour)."""
        if k == 1:
            return seg
        H, W = full.shape[:2]
        half = int(np.ceil(k * (2.0 * np.sqrt(seg.area) + 2)))
        cu, cv = (seg.centroid * k).astype(int)
        u0, u1, v0, v1 = max(cu - half, 0), min(cu + half, W), max(cv - half, 0), min(cv + half, H)
        window = full[v0:v1, u0:u1]
        found = find_segments(self._orange(window), window, 2)
        if not found:
            return Segment(seg.area * k * k, seg.centroid * k, seg.covariance * k * k, seg.colour)
        best = found[0]
        return Segment(best.area, best.centroid + (u0, v0), best.covariance, best.colour)

    def _triangulate(self, role: str, head: np.ndarray, found: dict[str, Segment]) -> np.ndarray | None:
        if self.kinematics is None or len(found) < 2:
            return None
        origins, dirs = [], []
        for cam, seg in found.items():
            x, y = self._cams[(role, cam)].normalised(seg.centroid)
            R, p = camera_pose(self.kinematics, head, self.config.cameras[cam])
            origins.append(p)
            dirs.append(R @ np.array([x, y, 1.0]))
        return triangulate_consistent(origins, dirs, self.config.ray_gap)  # None: two things seen

    def _fuse(self, role: str, p: np.ndarray) -> None:
        """Average the triangulations of a still region (one pixel of disparity is centimetres of depth at
        the table's distances); a jump means the region moved and restarts the estimate."""
        old, w = self._positions.get(role), self.config.position_smoothing
        jump = old is None or np.linalg.norm(p - old) > self.config.position_jump
        self._positions[role] = p if jump else (1 - w) * old + w * p

    def _complete(self, head: np.ndarray, found: dict[str, Segment], p: np.ndarray) -> bool:
        """Whether the object shows its whole silhouette in every view: area × distance² × cos³ of its
        angle off the optical axis (constant for a ball) at least `silhouette` of the largest seen this
        episode. A partly hidden ball (behind the arm, under the hand) has a centroid off its centre,
        and is not fused into the estimate."""
        complete = True
        for cam, seg in found.items():
            R, o = camera_pose(self.kinematics, head, self.config.cameras[cam])
            d = p - o
            depth = float(d @ R[:, 2])
            size = seg.area * depth**2 * depth / max(float(np.linalg.norm(d)), 1e-9)
            best = self._silhouette.get(cam, 0.0)
            self._silhouette[cam] = max(best, size)
            complete &= size >= self.config.silhouette * best
        return complete

    def _remember(self, role: str, found: dict[str, Segment]) -> None:
        cam = next(iter(found), None)  # the left camera when it sees the region (001 Fig. 7)
        if cam is None:
            return
        camera, s = self._cams[(role, cam)], found[cam]
        f2 = camera.focal**2
        self._moments[role] = [*camera.normalised(s.centroid), s.area / f2, *(s.principal_variances / f2)]

    def perceive(self, frame: Any) -> Percept:
        cfg = self.config
        head = np.asarray(frame.joint_pos["head"], float)
        joints = {g: np.asarray(q, float).copy() for g, q in frame.joint_pos.items()}
        self._joint_log.append((float(frame.time), joints))
        if frame.image_time != self._last_image_time and frame.images:  # images read only when new
            # Images may be older than the joint readings (10 Hz against 100 Hz): use the joints of their time.
            t = frame.time if frame.image_time is None else frame.image_time
            self._image_joints = min(self._joint_log, key=lambda tj: abs(tj[0] - t))[1]
            image_head = self._image_joints["head"]
            self._last_image_time = frame.image_time
            self._visual = self._segment(frame, image_head, self._image_joints)
            for role, found in (("object", self._visual[1]), ("other", self._visual[2])):
                p = self._triangulate(role, image_head, found)
                checked = role == "object" and found and self.kinematics is not None
                if checked and (p is None or self._occluded or not self._complete(image_head, found, p)):
                    continue  # a partly hidden ball's centroid is not its centre, nor its moments its own
                self._remember(role, found)
                if p is not None:
                    self._fuse(role, p)
            key = self.background.key("", image_head)[1:]
            still = float(np.abs(frame.joint_vel["head"]).max()) < cfg.still_speed
            if still and cfg.learn_background and key not in self._learned:
                self._learned.add(key)
                self.learn_background(frame, trusted=False, head=image_head)
        segs, obj, other, target = self._visual
        if target is not None:  # where the feature is now, after the head moved since the image
            moved = head - self._image_joints["head"]
            target = target + np.array([moved[0], -moved[1]])
        new = 0
        for role, found in (("object", obj), ("other", other)):
            if found and role not in self._found:
                self._found.add(role)
                new += 1
        tips = fingertip_responses(frame.fingertip_force)
        tactile = 0
        for side in self._touching:
            # A touch is felt on two fingertips at once: one finger brushing the ball (or the table) is not.
            peak = sorted(tips[f"{side}_hand_f{i}"] for i in (1, 2, 3))[-2]
            if not self._touching[side] and peak > cfg.contact_force:
                self._touching[side], tactile = True, tactile + 1
            elif peak < cfg.release_force:
                self._touching[side] = False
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
            self._features(segs, tips),
        )

    def _features(self, segs, tips) -> np.ndarray:
        F = []
        for role in ("object", "other"):
            F += list(self._positions.get(role, np.full(3, np.nan)))
            F += self._moments.get(role, [np.nan, np.nan, 0.0, np.nan, np.nan])
        F.append(float(max((len(v) for v in segs.values()), default=0)))
        F += [tips[t] for t in TIPS]
        return np.array(F, float)
