"""The camera rig leaves out the geoms outside each view's frustum: the images are the same as with every
geom drawn, for every scenario's cameras, at poses the robots take and far from them."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.scenarios import SCENARIOS
from sim.world import World, WorldConfig


def _random_pose(world: World, rng: np.random.Generator) -> None:
    m, d = world.model, world.data
    for g in world.index.groups.values():
        lo, hi = g.low, g.high
        d.qpos[g.qpos] = rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0))
    mujoco.mj_forward(m, d)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_culled_views_are_the_same_images(scenario):
    world = World(WorldConfig(image_width=160, image_height=120))
    try:
        world.reset(scenario, 0)
        rng = np.random.default_rng(7)
        culled_some = 0
        for k in range(24):
            if k:
                _random_pose(world, rng)
            world.set_person_present(bool(k % 2))
            world._place_person()
            mujoco.mj_forward(world.model, world.data)
            rig = world.rig
            rig.cull = True
            culled = rig.render(world.data)
            for cam_id in rig._cam_ids:
                culled_some += len(rig._outside_view(world.data, cam_id))
            rig.cull = False
            full = rig.render(world.data)
            for cam in rig.cameras:
                assert np.array_equal(culled[cam], full[cam]), (scenario, k, cam)
        assert culled_some > 0  # the test saw culling at work
        assert (world.model.geom_group != 5).all()  # the model's groups are as they were
    finally:
        world.close()
