"""Offscreen rendering of the robot's cameras on the CPU (EGL or OSMesa through Mesa llvmpipe).

Shadows, reflections and multisampling are off and the offscreen buffer is sized to the image: this is
what makes a 64x48 frame cost a few milliseconds instead of ~150 (platform-notes). A renderer belongs to
the thread that made it (EGL), so the rig creates it on first use.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.gl import opengl_context

MIN_SIZE, MAX_SIZE = (32, 24), (640, 480)


class CameraRig:
    """Renders named cameras of one model at one size."""

    def __init__(self, model: mujoco.MjModel, cameras: tuple[str, ...], width: int, height: int):
        if not (MIN_SIZE[0] <= width <= MAX_SIZE[0] and MIN_SIZE[1] <= height <= MAX_SIZE[1]):
            raise ValueError(f"image size {width}x{height} outside {MIN_SIZE}..{MAX_SIZE}")
        self._model = model
        self.cameras = cameras
        self.width, self.height = width, height
        self._renderer: mujoco.Renderer | None = None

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
        for cam in self.cameras:
            self._renderer.update_scene(data, camera=cam)
            out[cam] = self._renderer.render()
        return out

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
