"""Where a Shift-drag puts what it holds: along the table, not in the view's plane.

viser reports a drag's pointer on a plane through the grab point that faces the camera, which is right
for lifting but makes "bring it closer" from across the table move things sideways and up. With Shift
held, the viewer instead follows the pointer's ray from the camera down to the horizontal plane at the
height where the drag began, so an object slides over the table (and an arm moves level) towards
wherever the pointer is.
"""

from __future__ import annotations

import numpy as np

MAX_DISTANCE = 4.0  # [m] from the camera: a ray nearly level with the plane meets it too far away to mean it


def along_table(camera_position, pointer, height: float) -> tuple[float, float, float] | None:
    """The point where the ray from `camera_position` through `pointer` meets the plane z = `height`, or
    None when the ray runs away from that plane or meets it beyond `MAX_DISTANCE`."""
    eye = np.asarray(camera_position, dtype=float)
    ray = np.asarray(pointer, dtype=float) - eye
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(ray))) or abs(ray[2]) < 1e-9:
        return None
    t = (height - eye[2]) / ray[2]
    if t <= 0.0:
        return None
    point = eye + t * ray
    if np.linalg.norm(point - eye) > MAX_DISTANCE:
        return None
    return (float(point[0]), float(point[1]), float(height))
