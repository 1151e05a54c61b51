"""Pinocchio models built from the robot-only MJCF agree with MuJoCo, and their Jacobians are right."""

import mujoco
import numpy as np
import pytest

from learning.kinematics import KinematicsError, RobotKinematics
from sim.robots import robot_mjcf
from sim.scenarios import SCENARIOS

HANDS = {"dexter": ("left_hand_palm", "right_hand_palm", "head_tilt"), "katana": ("katana_link5",)}
SCENE = {"dexter": "dexter_table", "katana": "katana_pick_place"}


@pytest.fixture(params=sorted(HANDS))
def robot(request, tmp_path):
    path = tmp_path / f"{request.param}.xml"
    path.write_text(robot_mjcf(request.param))
    base = SCENARIOS[SCENE[request.param]].robot_base
    return request.param, RobotKinematics(str(path), base)


def test_pinocchio_and_mujoco_agree_on_hand_positions(world, robot):
    name, kin = robot
    world.reset(SCENE[name], 0)
    m, d = world.model, world.data
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        joints = {}
        for j in kin.joint_names:
            jid = m.joint(j).id
            joints[j] = rng.uniform(*m.jnt_range[jid])
            d.qpos[m.jnt_qposadr[jid]] = joints[j]
        mujoco.mj_kinematics(m, d)
        for body in HANDS[name]:
            b = m.body(body).id
            worst = max(worst, np.abs(kin.position(body, joints) - d.xpos[b]).max())
            np.testing.assert_allclose(kin.rotation(body, joints), d.xmat[b].reshape(3, 3), atol=1e-9)
    print(f"{name}: worst position disagreement {worst:.2e} m")
    assert worst < 1e-9


def test_frame_jacobian_matches_finite_differences(robot):
    name, kin = robot
    body = HANDS[name][0]
    chain = [j for j in kin.joint_names if j.startswith(body.split("_")[0])][:7]
    rng = np.random.default_rng(1)
    joints = {j: rng.uniform(-0.5, 0.5) for j in chain}
    offset = (0.0, 0.0, 0.12)
    J = kin.jacobian(body, joints, chain, offset)
    eps = 1e-6
    for i, j in enumerate(chain):
        plus, minus = dict(joints), dict(joints)
        plus[j] += eps
        minus[j] -= eps
        column = (kin.position(body, plus, offset) - kin.position(body, minus, offset)) / (2 * eps)
        np.testing.assert_allclose(J[:, i], column, atol=1e-7)


def test_unknown_names_are_reported_with_the_valid_ones(robot):
    _, kin = robot
    with pytest.raises(KinematicsError, match="bodies"):
        kin.position("elbow_of_nobody", {})
    with pytest.raises(KinematicsError, match="joints"):
        kin.configuration({"j99": 0.0})
