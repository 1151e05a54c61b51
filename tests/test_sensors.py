"""What the robot senses: the white card in its camera, the Katana's IR between the fingers, fingertips."""

import mujoco
import numpy as np
import pytest

from sim.inputs import HideCard, ShowCard
from sim.models.props import CARD_HALF
from sim.scenarios import SCENARIOS

WHITE = 230  # every channel at least this bright reads as white


def _white(img: np.ndarray) -> np.ndarray:
    return np.all(img >= WHITE, axis=-1)


def _card_region(world, camera: str, shape) -> tuple[slice, slice]:
    """Pixels the card covers: its half sizes over the view's half extents at the card's distance."""
    fovy = np.radians(world.model.cam_fovy[world.model.camera(camera).id])
    h, w = shape[:2]
    half_h = world.config.card_distance * np.tan(fovy / 2)
    fy, fx = CARD_HALF[1] / half_h, CARD_HALF[0] / (half_h * w / h)
    # the inner 90 % of the card's projection, centred
    ry, rx = int(h / 2 * fy * 0.9), int(w / 2 * fx * 0.9)
    return slice(h // 2 - ry, h // 2 + ry), slice(w // 2 - rx, w // 2 + rx)


def _images_after(world, seconds, inputs=()):
    obs = world.step(inputs=inputs)
    for _ in range(int(seconds / world.config.control_dt)):
        obs = world.step()
    return obs


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_white_card_fills_its_region_and_nothing_white_is_seen_without_it(camera_world, name):
    world = camera_world
    world.reset(name, 0, person_present=True)
    obs = _images_after(world, 0.15)
    camera = SCENARIOS[name].reward_camera
    assert set(obs.images) >= {camera}
    for cam, img in obs.images.items():
        assert img.shape == (60, 80, 3)
        assert not _white(img).any(), f"{cam} sees white with no card shown"
    obs = _images_after(world, 0.15, [ShowCard("white")])
    img = obs.images[camera]
    rows, cols = _card_region(world, camera, img.shape)
    assert _white(img[rows, cols]).mean() > 0.99
    assert _white(img).mean() > 0.3  # the card is a large part of the view
    obs = _images_after(world, 0.15, [HideCard()])
    assert not _white(obs.images[camera]).any()


def test_camera_images_come_at_the_configured_rate(camera_world):
    world = camera_world
    world.reset("katana_pick_place", 0)
    times = set()
    for _ in range(100):
        times.add(world.step().image_time)
    fresh = sorted(times - {0.0})  # the reset's frame, then one every 0.1 s
    assert len(fresh) == 10
    np.testing.assert_allclose(np.diff(fresh), 0.1, atol=1e-6)


def _put_can_between_fingers(world):
    m, d = world.model, world.data
    arm = world.index.groups["arm"]
    d.qpos[arm.qpos] = 0.0  # gripper pointing up, so the can rests in it
    d.ctrl[arm.actuators] = 0.0
    site = m.site("katana_ir_centre").id
    mujoco.mj_forward(m, d)
    axis = d.site_xmat[site].reshape(3, 3)[:, 2]
    adr = world.index.free_qpos["red_can"]
    d.qpos[adr : adr + 3] = d.site_xpos[site] + axis * 0.055
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[site])  # the can's axis along the gripper's
    d.qpos[adr + 3 : adr + 7] = quat
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)


def test_katana_ir_sees_a_can_between_the_fingers_and_nothing_otherwise(world):
    world.reset("katana_pick_place", 0)
    obs = world.step()
    assert obs.ir_range == {"centre": -1.0} and obs.ir_reflectance == {"centre": 0}
    _put_can_between_fingers(world)
    obs = world.step()
    assert 0.0 < obs.ir_range["centre"] < 0.04  # the can's near side, inside the finger span
    assert obs.ir_reflectance["centre"] > 150


def test_katana_finger_pads_feel_a_squeezed_can(world):
    world.reset("katana_pick_place", 0)
    _put_can_between_fingers(world)
    for _ in range(30):
        obs = world.step({"arm": [0.0] * 5, "gripper": [-0.44]})  # close
    assert obs.finger_force["left_front"] + obs.finger_force["left_rear"] > 0.1
    assert obs.finger_force["right_front"] + obs.finger_force["right_rear"] > 0.1


def test_dexter_fingertip_load_cells_report_six_axes_and_feel_contact(world):
    world.reset("dexter_table", 0)
    obs = world.step()
    assert set(obs.fingertip_force) == {f"{s}_hand_f{k}" for s in ("left", "right") for k in (1, 2, 3)}
    assert all(v.shape == (6,) for v in obs.fingertip_force.values())
    resting = np.linalg.norm(obs.fingertip_force["left_hand_f1"][:3])
    # push the ball against the fingertip: its body is the load cell, so contact shows up there
    m, d = world.model, world.data
    tip = d.xpos[m.body("left_hand_f1_tip").id].copy()
    adr = world.index.free_qpos["ball"]
    for _ in range(20):
        d.qpos[adr : adr + 3] = tip + np.array([0.0, 0.0, 0.0635 + 0.004])
        d.qvel[world.model.jnt_dofadr[m.body("ball").jntadr[0]] :][:6] = 0.0
        obs = world.step()
    assert np.linalg.norm(obs.fingertip_force["left_hand_f1"][:3]) > resting + 0.2
