"""Offscreen rendering of the robot's cameras on the CPU (EGL or OSMesa through Mesa llvmpipe).

Shadows, reflections and multisampling are off and the offscreen buffer is sized to the image: this is
what makes a 64x48 frame cost a few milliseconds instead of ~150 (platform-notes). A renderer belongs to
the thread that made it (EGL), so the rig creates it on first use.

What is left costs ~20 us a geom (llvmpipe's vertex work on the tessellated primitives), whatever the
image size, so each view leaves out the geoms whose bounding spheres lie wholly outside its frustum: they
cannot touch a pixel (no shadows, no reflections), and the image is the same (tests/test_camera_rig.py).
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.gl import opengl_context

MIN_SIZE, MAX_SIZE = (32, 24), (640, 480)
HIDDEN_GROUP = 5  # a geom group the renderer's default option does not draw: where culled geoms go
CULL_MARGIN = 0.02  # [m] added to each bounding sphere, and 5 % to the view's half-angles: only the surely unseen


class CameraRig:
    """Renders named cameras of one model at one size."""

    def __init__(self, model: mujoco.MjModel, cameras: tuple[str, ...], width: int, height: int):
        if not (MIN_SIZE[0] <= width <= MAX_SIZE[0] and MIN_SIZE[1] <= height <= MAX_SIZE[1]):
            raise ValueError(f"image size {width}x{height} outside {MIN_SIZE}..{MAX_SIZE}")
        self._model = model
        self.cameras = cameras
        self.width, self.height = width, height
        self._renderer: mujoco.Renderer | None = None
        self.cull = True  # False draws every geom (the test compares the two)
        self._cam_ids = [model.camera(c).id for c in cameras]
        # planes (rbound 0: unbounded) are always drawn
        self._radius = np.where(model.geom_rbound > 0, model.geom_rbound + CULL_MARGIN, np.inf)

    def _make_renderer(self) -> mujoco.Renderer:
        vis = self._model.vis.global_
        vis.offwidth, vis.offheight = self.width, self.height
        renderer = opengl_context(lambda: mujoco.Renderer(self._model, self.height, self.width))
        flags = renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        return renderer

    def render(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        if self._renderer is None:
            self._renderer = self._make_renderer()
        out = {}
        groups = self._model.geom_group
        for cam, cam_id in zip(self.cameras, self._cam_ids, strict=True):
            unseen = self._outside_view(data, cam_id) if self.cull else np.zeros(0, int)
            kept = groups[unseen].copy()
            groups[unseen] = HIDDEN_GROUP  # only while the scene is gathered: the model is as it was after
            try:
                self._renderer.update_scene(data, camera=cam)
            finally:
                groups[unseen] = kept
            out[cam] = self._renderer.render()
        return out

    def _outside_view(self, data: mujoco.MjData, cam_id: int) -> np.ndarray:
        """Ids of the geoms whose bounding spheres lie wholly outside the camera's frustum (beyond one of
        its four sides, or behind its near plane)."""
        m = self._model
        if m.cam_projection[cam_id] != 0 or m.cam_sensorsize[cam_id].any():  # not a plain fovy perspective
            return np.zeros(0, int)
        R = data.cam_xmat[cam_id].reshape(3, 3)
        v = (data.geom_xpos - data.cam_xpos[cam_id]) @ R  # camera frame: x right, y up, looking along -z
        depth = -v[:, 2]
        ty = np.tan(np.radians(m.cam_fovy[cam_id]) / 2) * 1.05
        tx = ty * self.width / self.height
        r = self._radius
        near = m.vis.map.znear * m.stat.extent
        out = (depth + r < near) | ((np.abs(v[:, 0]) - tx * depth) > r * np.hypot(1.0, tx))
        out |= (np.abs(v[:, 1]) - ty * depth) > r * np.hypot(1.0, ty)
        return np.flatnonzero(out)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def render_view(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    width: int,
    height: int,
    lookat: tuple[float, float, float],
    distance: float,
    azimuth: float,
    elevation: float,
) -> np.ndarray:
    """One frame from a free camera, for overview pictures (docs) rather than the robot's senses."""
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    with opengl_context(lambda: mujoco.Renderer(model, height, width)) as renderer:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        renderer.update_scene(data, camera=cam)
        return renderer.render()
