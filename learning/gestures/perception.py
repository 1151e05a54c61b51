"""Dexter's senses for the gesture stages of seed 000: the person as the larger foreground region, and the
object of interest by its colour, triangulated by the stereo pair.

The person comes from seed 001's perception (`Perception`: background subtraction per head configuration,
the robot's own arms masked out): its largest "other" foreground region. The objects sit still on the
table in the background views, so they are not foreground; the object of interest is found by its
chromaticity (the robot's knowledge of the objects it has seen, `objects` in the config), among segments
no larger than `max_area` (the person's shirt is bluish and large), in both views, and triangulated.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.control_basis.images import PinholeCamera, camera_pose, find_segments, triangulate_consistent
from learning.control_basis.perception import Perception, PerceptionConfig
from learning.gestures.colour_table import ColourTable

# rgb / (r + g + b) of the dexter_gestures objects as the cameras see them under the scene's white light
OBJECT_CHROMATICITY = {
    "red_block": (0.78, 0.12, 0.10),
    "blue_cylinder": (0.12, 0.24, 0.64),
    "yellow_ball": (0.50, 0.44, 0.06),
    "green_box": (0.15, 0.65, 0.20),
}
FEATURES = ("obj_x", "obj_y", "obj_z", "obj_area", "other_x", "other_y", "other_area")


def _processed_size(image: np.ndarray, width: int) -> tuple[int, int]:
    """(W, H) of `image` block-averaged as seed 001's perception segments it (`downsample`'s factor)."""
    H, W = image.shape[:2]
    k = max(1, int(round(W / width)))
    return W // k, H // k


@dataclass(frozen=True)
class GesturePerceptionConfig:
    objects: dict[str, tuple[float, float, float]] = field(default_factory=lambda: dict(OBJECT_CHROMATICITY))
    tolerance: float = 0.07  # chromaticity distance
    min_brightness: float = 40.0
    min_area_px: int = 2
    max_area: float = 0.01  # [fraction of the image]: larger same-coloured regions are not the object
    ray_gap: float = 0.02  # [m] the two rays must pass this near their point
    smoothing: float = 0.3  # weight of a new triangulation of a still object
    jump: float = 0.08  # [m] a triangulation this far off restarts the estimate (the object moved)
    silhouette: float = 0.7  # a view with less of its largest area × depth² this episode is partly hidden
    base: PerceptionConfig = field(default_factory=lambda: PerceptionConfig(learn_background=False))


@dataclass
class GesturePercept:
    human_image: np.ndarray | None  # the person's normalised image position (mean over cameras), now
    object_image: np.ndarray | None  # the object of interest's, now
    object_position: np.ndarray | None  # its latest triangulation this episode [m], world frame
    human_area: float  # the person's region [fraction of the image], 0 when not seen
    new_regions: int
    features: np.ndarray  # FEATURES (NaN where undefined)
    base: Any  # seed 001's Percept, for the schemas that read it (REACH, GRASP)


class GesturePerception:
    def __init__(self, kinematics: Any, config: GesturePerceptionConfig | None = None):
        self.kinematics, self.config = kinematics, config or GesturePerceptionConfig()
        self.base = Perception(kinematics, self.config.base)
        self.target: str | None = None
        self._colours: dict[str, ColourTable] = {}  # object -> its colour test, memoised per colour
        self.begin_episode(None)

    def begin_episode(self, target: str | None) -> None:
        if target is not None and target not in self.config.objects:
            raise ValueError(f"unknown object {target!r}; objects: {sorted(self.config.objects)}")
        self.target = target
        self.base.begin_episode()
        self._position: np.ndarray | None = None
        self._images: tuple = (None, None, None)  # (human, object, head at the image)
        self._last_image_time = None
        self._log: deque = deque(maxlen=30)
        self._human_area = 0.0
        self._silhouette: dict[str, float] = {}  # camera -> the object's largest area × depth² [px m²]

    def learn_background(self, frame: Any, trusted: bool = True, head=None) -> None:
        self.base.learn_background(frame, trusted, head)

    def _object_segments(self, image: np.ndarray):
        cfg = self.config
        table = self._colours.get(self.target)
        if table is None:
            table = self._colours[self.target] = ColourTable(
                cfg.objects[self.target], cfg.tolerance, cfg.min_brightness
            )
        mask = table.mask(image)
        H, W = mask.shape
        segs = [s for s in find_segments(mask, image, cfg.min_area_px) if s.area <= cfg.max_area * H * W]
        return segs[0] if segs else None

    def _triangulate(self, head, found: dict[str, np.ndarray]) -> np.ndarray | None:
        if self.kinematics is None or len(found) < 2:
            return None
        origins, dirs = [], []
        for cam, xy in found.items():
            R, p = camera_pose(self.kinematics, head, self.config.base.cameras[cam])
            origins.append(p)
            dirs.append(R @ np.array([xy[0], xy[1], 1.0]))
        return triangulate_consistent(origins, dirs, self.config.ray_gap)

    def _complete(self, head, areas: dict[str, float], p: np.ndarray) -> bool:
        """Every view shows at least `silhouette` of the largest area × depth² seen this episode."""
        complete = True
        for cam, area in areas.items():
            _, o = camera_pose(self.kinematics, head, self.config.base.cameras[cam])
            size = area * float(np.sum((p - o) ** 2))
            best = self._silhouette.get(cam, 0.0)
            self._silhouette[cam] = max(best, size)
            complete &= size >= self.config.silhouette * best
        return complete

    def _visual(self, frame: Any, base_percept: Any, head: np.ndarray) -> tuple:
        cfg = self.config
        humans, objects = [], {}
        for cam, seg in base_percept.other.items():
            W, H = _processed_size(frame.images[cam], cfg.base.process_width)
            humans.append(PinholeCamera(W, H, cfg.base.fovy_deg).normalised(seg.centroid))
            self._human_area = max(self._human_area, seg.area / (H * W))
        if self.target is not None:
            areas = {}
            for cam in cfg.base.cameras:
                img = frame.images.get(cam)
                if img is None:
                    continue
                seg = self._object_segments(img)
                if seg is not None:
                    cam_model = PinholeCamera(img.shape[1], img.shape[0], cfg.base.fovy_deg)
                    objects[cam], areas[cam] = cam_model.normalised(seg.centroid), seg.area
            p = self._triangulate(head, objects)
            if p is not None and not self._complete(head, areas, p):
                p = None  # partly hidden (behind a hand, an arm): its centroid is not its centre
            if p is not None:
                old = self._position
                jump = old is None or np.linalg.norm(p - old) > cfg.jump
                self._position = p if jump else (1 - cfg.smoothing) * old + cfg.smoothing * p
        human = np.mean(humans, axis=0) if humans else None
        obj = np.mean(list(objects.values()), axis=0) if objects else None
        return human, obj, head

    def perceive(self, frame: Any) -> GesturePercept:
        head = np.asarray(frame.joint_pos["head"], float)
        self._log.append((float(frame.time), head.copy()))
        base = self.base.perceive(frame)
        if frame.images and frame.image_time != self._last_image_time:
            t = frame.time if frame.image_time is None else frame.image_time
            image_head = min(self._log, key=lambda th: abs(th[0] - t))[1]
            self._last_image_time = frame.image_time
            self._images = self._visual(frame, base, image_head)
        human, obj, image_head = self._images
        if image_head is not None and (human is not None or obj is not None):
            # where the feature is now, after the head moved since the image
            moved = head - image_head
            shift = np.array([moved[0], -moved[1]])
            human = None if human is None else human + shift
            obj = None if obj is None else obj + shift
        pos = self._position
        other = base.other_position
        F = np.empty(len(FEATURES))
        F[:3] = np.nan if pos is None else pos
        F[3] = 0.0 if obj is None else 1.0
        F[4:6] = np.nan if other is None else other[:2]
        F[6] = self._human_area
        # seed 001's schemas read `object_position` and `target_image`: the object of interest's. The
        # percept is this step's own (Perception.perceive makes a new one a call): set, not copied.
        base.object_position, base.target_image = pos, obj
        return GesturePercept(human, obj, pos, self._human_area, base.new_regions, F, base)
