"""Shared fixtures. Offscreen rendering uses EGL (Mesa) unless the environment says otherwise."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from sim.world import World, WorldConfig  # noqa: E402


@pytest.fixture
def world():
    w = World(WorldConfig(render_cameras=False))
    yield w
    w.close()


@pytest.fixture
def camera_world():
    w = World(WorldConfig(image_width=80, image_height=60))
    yield w
    w.close()
