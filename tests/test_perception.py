"""Perception: segments and their moments on synthetic images, background shifts, stereo triangulation
(pinhole pair, then Dexter's own head cameras rendered by MuJoCo), fingertip events and F."""

import os
from dataclasses import dataclass, field

import numpy as np
import pytest

from learning.control_basis.perception import (
    FEATURE_NAMES,
    BackgroundModel,
    Perception,
    PerceptionConfig,
    PinholeCamera,
    camera_pose,
    find_segments,
    foreground_mask,
    label_components,
    triangulate,
)
from learning.kinematics import RobotKinematics
from sim.robots import robot_mjcf

ORANGE = (242, 115, 20)


@dataclass
class Frame:
    joint_pos: dict
    joint_vel: dict
    images: dict
    time: float = 0.0
    image_time: float | None = 0.0
    fingertip_force: dict = field(default_factory=dict)


@pytest.fixture(scope="module")
def kin(tmp_path_factory):
    path = tmp_path_factory.mktemp("dexter") / "dexter.xml"
    path.write_text(robot_mjcf("dexter"))
    return RobotKinematics(str(path))


def textured_background(rng, H=120, W=160):
    base = np.linspace(60, 140, W)[None, :, None] + np.linspace(0, 40, H)[:, None, None]
    return np.clip(base + rng.normal(0, 4, (H, W, 3)), 0, 255).astype(np.uint8)


def with_disc(image, centre, radius, colour=ORANGE):
    H, W = image.shape[:2]
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    out = image.copy()
    out[(u - centre[0]) ** 2 + (v - centre[1]) ** 2 <= radius**2] = colour
    return out


def test_background_subtraction_finds_the_disc_with_its_moments():
    rng = np.random.default_rng(0)
    bg = textured_background(rng)
    img = with_disc(bg, (97.3, 41.8), 9.0)
    model = BackgroundModel()
    model.add("head_left", (0.1, 0.6), bg, trusted=True)
    background, valid = model.background("head_left", (0.1, 0.6), focal=100.0)
    assert valid.all()
    segments = find_segments(foreground_mask(img, background, valid), img)
    assert len(segments) == 1
    s = segments[0]
    assert abs(s.area - np.pi * 81) < 0.03 * np.pi * 81
    np.testing.assert_allclose(s.centroid, (97.3, 41.8), atol=0.05)
    np.testing.assert_allclose(s.covariance, np.eye(2) * 81 / 4, atol=0.05 * 81 / 4)  # a disc: r²/4 per axis
    np.testing.assert_allclose(s.principal_variances, (81 / 4, 81 / 4), rtol=0.05)
    np.testing.assert_allclose(s.colour, ORANGE)


def test_components_are_separated_and_an_elongated_region_has_its_principal_axis():
    mask = np.zeros((40, 60), bool)
    mask[5:8, 5:45] = True  # a horizontal bar, 3 x 40
    mask[20:30, 50:55] = True
    mask[35, 2] = True  # a single pixel: below min_area
    lab = label_components(mask)
    assert len(np.unique(lab[mask])) == 3
    segs = find_segments(mask, np.zeros((40, 60, 3), np.uint8), min_area=4)
    assert [s.area for s in segs] == [120, 50]
    var = segs[0].principal_variances
    np.testing.assert_allclose(var, ((40**2 - 1) / 12, (3**2 - 1) / 12))


def test_the_background_of_a_nearby_head_configuration_is_shifted_like_the_view():
    """Panning left moves the scene right in the image, tilting down moves it up (ImageTrack's J)."""
    img = np.zeros((60, 80, 3), np.uint8)
    img[30, 40] = 255
    model = BackgroundModel(max_offset=0.2)
    model.add("cam", (0.0, 0.5), img, trusted=True)
    f = PinholeCamera(80, 60).focal
    shifted, valid = model.background("cam", (0.1, 0.5 + 0.05), f)
    v, u = np.argwhere(shifted[..., 0] == 255)[0]
    assert (u, v) == (40 + round(f * 0.1), 30 - round(f * 0.05))
    du, dv = round(f * 0.1), round(f * 0.05)  # left columns and bottom rows have no stored pixels
    assert not valid[:, :du].any() and not valid[-dv:].any() and valid[:-dv, du:].all()
    assert model.background("cam", (0.5, 0.5), f) is None  # too far from anything stored


def test_views_from_several_episodes_vote_a_still_object_out_of_the_background():
    rng = np.random.default_rng(3)
    bg = textured_background(rng, 60, 80)
    model = BackgroundModel(min_views=3)
    for i, centre in enumerate(((20, 20), (60, 40), (40, 15))):  # the ball elsewhere in each episode
        assert model.background("cam", (0.0, 0.5), 70.0) is None  # not yet min_views views
        model.add("cam", (0.0, 0.5 + 0.001 * i), with_disc(bg, centre, 6))
    median, valid = model.background("cam", (0.0, 0.5), 70.0)
    assert not foreground_mask(median, bg, valid).any()


def test_triangulation_of_a_point_seen_by_two_pinhole_cameras():
    cam = PinholeCamera(160, 120, 60.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        point = rng.uniform((-0.4, -0.3, 0.5), (0.4, 0.3, 1.6))
        origins, dirs = [], []
        for baseline_x in (-0.06, 0.06):  # 0.12 m apart along the camera's x
            o = np.array([baseline_x, 0.0, 0.0])
            uv = cam.project(point - o)
            x, y = cam.normalised(uv)
            origins.append(o)
            dirs.append(np.array([x, y, 1.0]))
        assert np.linalg.norm(triangulate(origins, dirs) - point) < 0.01


def test_camera_pose_looks_along_the_tilt_body_x_with_image_y_down(kin):
    R, p = camera_pose(kin, (0.0, 0.0), (0.081, 0.06, 0.0))
    np.testing.assert_allclose(R[:, 2], (1, 0, 0), atol=1e-12)  # optical axis forward
    np.testing.assert_allclose(R[:, 1], (0, 0, -1), atol=1e-12)  # image down = world down
    np.testing.assert_allclose(p, (0.02 + 0.081, 0.06, 1.60), atol=1e-12)
    R, _ = camera_pose(kin, (0.0, 0.5), (0.081, 0.06, 0.0))
    assert R[2, 2] < -0.4  # positive tilt looks down


def test_perception_triangulates_the_ball_in_dexters_rendered_images(kin):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim.world import World, WorldConfig

    world = World(WorldConfig(image_width=160, image_height=120))
    perception = Perception(kin, PerceptionConfig(learn_background=False))
    head = np.array([0.25, 0.75])
    try:
        for place in ((1.5, -0.7), (0.9, 0.25)):  # first the ball out of view: the background
            obs = world.reset("dexter_table", 0, placement={"ball": place})
            for _ in range(150):
                obs = world.step({"head": head})
            if place[0] == 1.5:
                perception.learn_background(obs)
        percept = perception.perceive(obs)
        truth = world.ground_truth().object_pos["ball"]
    finally:
        world.close()
    assert set(percept.object) == {"head_left", "head_right"} and percept.new_regions == 1
    assert np.linalg.norm(percept.object_position - truth) < 0.02
    F = dict(zip(FEATURE_NAMES, percept.features, strict=True))
    assert abs(F["obj_x"] - truth[0]) < 0.02 and np.isnan(F["other_x"])
    assert perception.perceive(obs).new_regions == 0  # new once per episode


def test_tactile_events_have_hysteresis_and_new_regions_count_once():
    """A touch: two fingertips over 1.5 N (one brushing is none); another only once no two press over 0.5 N."""
    rng = np.random.default_rng(2)
    bg = textured_background(rng, 60, 80)
    perception = Perception(None, PerceptionConfig(learn_background=False))
    still = {"head": np.zeros(2)}
    perception.learn_background(Frame({"head": np.zeros(2)}, still, {"head_left": bg}))

    def frame(t, force, disc=True):
        img = with_disc(bg, (30, 20), 5) if disc else bg
        tips = {f"left_hand_f{i}": np.array([force, 0, 0, 0, 0, 0]) for i in (1, 2)}  # two tips: a touch
        return Frame({"head": np.zeros(2)}, still, {"head_left": img}, t, t, tips)

    events = [
        (p.new_regions, p.tactile_events)
        for p in map(
            perception.perceive,
            (frame(0.0, 0.0), frame(0.1, 2.0), frame(0.2, 0.8), frame(0.3, 2.0), frame(0.4, 0.1), frame(0.5, 2.2)),
        )
    ]
    assert events == [(1, 0), (0, 1), (0, 0), (0, 0), (0, 0), (0, 1)]
    F = dict(zip(FEATURE_NAMES, perception.perceive(frame(0.6, 0.9)).features, strict=True))
    assert F["tip_left_hand_f1"] == pytest.approx(0.9) and F["n_segments"] == 1 and np.isnan(F["obj_x"])
    assert F["obj_area"] > 0 and F["other_area"] == 0.0  # a region never seen has no pixels, not no area


def test_downsampling_averages_blocks_and_keeps_a_small_image():
    from learning.control_basis.perception import downsample

    img = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    small, k = downsample(img, 3)
    assert k == 2 and small.shape == (2, 3, 3)
    assert abs(int(small[0, 0, 0]) - img[:2, :2, 0].mean()) <= 0.5
    assert downsample(img, 6)[1] == 1


def test_rays_that_miss_each_other_are_no_triangulation(kin):
    from learning.control_basis.perception import Segment

    perception = Perception(kin)
    cam = PinholeCamera(160, 120)
    perception._cams = {("object", c): cam for c in perception.config.cameras}
    head, ball = np.array([0.2, 0.7]), np.array([0.9, 0.2, 0.8635])
    found = {}
    for c, offset in perception.config.cameras.items():
        R, p = camera_pose(kin, head, offset)
        uv = cam.project(R.T @ (ball - p))
        found[c] = Segment(50, uv, np.eye(2), np.zeros(3))
    assert np.linalg.norm(perception._triangulate("object", head, found) - ball) < 1e-6
    found["head_right"] = Segment(50, found["head_right"].centroid + (0.0, 6.0), np.eye(2), np.zeros(3))
    assert perception._triangulate("object", head, found) is None  # 6 px apart vertically: two things


@pytest.fixture(scope="module")
def dexter_views(kin):
    """Dexter's 320 x 240 cameras with a background of the empty table at four head configurations."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from sim.world import World, WorldConfig

    world = World(WorldConfig(image_width=320, image_height=240))
    perception = Perception(kin, PerceptionConfig(learn_background=False))
    world.reset("dexter_table", 0, placement={"ball": (0.9, 0.3)})
    adr = world.index.free_qpos["ball"]
    world.data.qpos[adr : adr + 3] = (-0.5, 1.2, 0.2)  # test set-up only: the ball out of every view
    mujoco.mj_forward(world.model, world.data)
    for head in ((0.1, 0.6), (0.3, 0.6), (0.1, 0.8), (0.3, 0.8)):
        for _ in range(40):
            obs = world.step({"head": np.array(head)})
        perception.learn_background(obs)
    yield world, perception
    world.close()


def _look(world, perception, head, ball=(0.9, 0.3), person=False, arm=None, steps=150):
    obs = world.reset("dexter_table", 0, placement={"ball": ball}, person_present=person)
    perception.begin_episode()
    command = {"head": np.array(head)}
    if arm is not None:
        command["left_arm"] = np.array(arm)
    for _ in range(steps):
        obs = world.step(command)
    return perception.perceive(obs), world.ground_truth().object_pos["ball"]


def test_a_view_between_stored_head_configurations_is_warped_without_spurious_regions(dexter_views):
    world, perception = dexter_views
    percept, truth = _look(world, perception, (0.2, 0.7))  # 0.1 rad from every stored view
    assert set(percept.object) == {"head_left", "head_right"} and not percept.other
    print({c: [seg.area for seg in v] for c, v in percept.segments.items()})
    assert all(sum(seg.area for seg in v[1:]) < 10 for v in percept.segments.values())  # a few edge pixels at most
    assert np.linalg.norm(percept.object_position - truth) < 0.01  # refined at 320 x 240: millimetres


def test_the_robots_own_arm_is_no_other_region_and_a_person_is(dexter_views):
    world, perception = dexter_views
    percept, _ = _look(world, perception, (0.2, 0.7), ball=(1.3, 0.3), arm=(0.0, 0.5, 0.0, 2.2, 0.0, -0.5, 0.0))
    assert not percept.other and percept.new_regions == 1  # the arm moved into view: not a new region
    percept, _ = _look(world, perception, (0.2, 0.7), ball=(1.3, 0.3), person=True)
    assert set(percept.other) == {"head_left", "head_right"} and percept.new_regions == 2
    F = dict(zip(FEATURE_NAMES, percept.features, strict=True))
    assert F["other_area"] > 0.01 and F["other_x"] > 1.6  # the person, across the table
