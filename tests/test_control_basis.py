"""Control basis: predicates of converging, stimulus-less and idle controllers; nullspace composition on the
real WAM Jacobians; the reach controller on Dexter's kinematics; the schemas' absorbing states."""

import subprocess
import sys
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from learning.control_basis.arm import HandOrientationController, approach_frame, orientation_error
from learning.control_basis.controllers import (
    DEXTER_GROUPS,
    Composite,
    ControlBasisError,
    ForceController,
    ImageTrackController,
    JointPositionController,
    Predicate,
    QuiescenceDetector,
    ReachController,
    StepContext,
    damped_pinv,
    integrate,
    joint_limits,
    nullspace_projector,
    subject_to,
)
from learning.control_basis.schemas import Grasp, Reach, eq2
from learning.kinematics import RobotKinematics
from sim.robots import robot_mjcf

P = Predicate
ARM = tuple(f"left_wam_j{i}" for i in range(1, 8))


@dataclass
class Frame:
    joint_pos: dict
    joint_vel: dict = field(default_factory=dict)
    fingertip_force: dict = field(default_factory=dict)
    time: float = 0.0


@pytest.fixture(scope="module")
def kin(tmp_path_factory):
    path = tmp_path_factory.mktemp("dexter") / "dexter.xml"
    path.write_text(robot_mjcf("dexter"))
    return RobotKinematics(str(path))


def run(controller, frame, group, steps, dt=0.01, blocked=False):
    """Kinematic plant: the joints follow the commanded velocity exactly (or not at all when blocked)."""
    trace = []
    for _ in range(steps):
        out = controller.step(StepContext(frame, None, dt))
        trace.append(controller.predicate)
        if out is not None and not blocked:
            frame.joint_pos[group] = frame.joint_pos[group] + dt * out[0]
    return trace


def test_converging_on_a_quadratic_potential_goes_from_0_to_1():
    c = JointPositionController("phi", "head", (0.4, 0.6), QuiescenceDetector(0.01, tolerance=1e-6), gain=3.0)
    frame = Frame({"head": np.zeros(2)})
    assert c.predicate is P.NOT_RUNNING and run(c, frame, "head", 5) == [P.NOT_RUNNING] * 5
    c.start()
    trace = run(c, frame, "head", 400)
    first_1 = trace.index(P.CONVERGED)
    assert first_1 > 10 and set(trace[:first_1]) == {P.DESCENDING} and set(trace[first_1:]) == {P.CONVERGED}
    assert np.allclose(frame.joint_pos["head"], (0.4, 0.6), atol=2e-3)
    c.stop()
    assert c.predicate is P.NOT_RUNNING


def test_a_stalled_controller_is_quiescent_by_its_rate_and_not_before_min_steps():
    det = QuiescenceDetector(0.01, tolerance=0.0, rate_threshold=1e-3, settle_steps=10, min_steps=20)
    c = JointPositionController("phi", "head", (0.4, 0.6), det)
    c.start()
    trace = run(c, Frame({"head": np.zeros(2)}), "head", 40, blocked=True)
    assert trace[:19] == [P.DESCENDING] * 19 and trace[-1] is P.CONVERGED


def test_without_a_stimulus_the_predicate_is_no_stimulus():
    track = ImageTrackController(QuiescenceDetector())
    track.start()
    assert track.step(StepContext(Frame({"head": np.zeros(2)}), SimpleNamespace(target_image=None))) is None
    assert track.predicate is P.NO_STIMULUS
    force = ForceController("left", QuiescenceDetector(tolerance=0.1))
    force.start()
    frame = Frame({"left_hand": np.zeros(4)}, fingertip_force={f"left_hand_f{i}": np.zeros(6) for i in (1, 2, 3)})
    force.step(StepContext(frame))
    assert force.predicate is P.NO_STIMULUS
    frame.fingertip_force["left_hand_f3"] = np.array([0.0, 0.6, 0.0, 0, 0, 0])  # a finger's own inertia
    force.step(StepContext(frame))
    assert force.predicate is P.NO_STIMULUS
    frame.fingertip_force["left_hand_f3"] = np.array([0.0, 1.0, 0.0, 0, 0, 0])  # a contact, at the reference
    dq, _ = force.step(StepContext(frame))
    assert force.predicate is P.DESCENDING and dq[0] == 0 and (dq[1:3] > 0).all() and dq[3] == 0  # close the others
    for i in (1, 2, 3):
        frame.fingertip_force[f"left_hand_f{i}"] = np.array([1.0, 0, 0, 0, 0, 0])
    force.step(StepContext(frame))
    assert force.predicate is P.CONVERGED


def test_the_tracker_centres_a_feature_that_moves_with_the_head():
    track = ImageTrackController(QuiescenceDetector(0.01, tolerance=4.5e-4))
    track.start()
    head, feature_at_zero = np.zeros(2), np.array([-0.3, 0.2])  # left of and below the centre
    for _ in range(300):
        percept = SimpleNamespace(target_image=feature_at_zero + ImageTrackController.JACOBIAN @ head)
        out = track.step(StepContext(Frame({"head": head}), percept))
        head = head + 0.01 * out[0]
    assert track.predicate is P.CONVERGED and head[0] > 0.25 and head[1] > 0.15  # panned left, tilted down


@pytest.mark.parametrize("seed", range(5))
def test_subordinate_commands_leave_the_superior_task_alone(kin, seed):
    rng = np.random.default_rng(seed)
    joints = {j: rng.uniform(-1.0, 1.0) for j in ARM}
    J1 = kin.jacobian("left_hand_palm", joints, ARM, (0, 0, 0.12))  # superior: the grasp point
    J2 = kin.jacobian("left_wam_link4", joints, ARM)  # subordinate: the elbow
    e2 = rng.normal(size=3)
    dq2 = damped_pinv(J2) @ e2
    projected = subject_to(dq2, J1)
    assert np.abs(J1 @ projected).max() < 1e-9
    gradient = J2.T @ e2  # descent of φ2 = ½‖e2‖²: the projected command still descends it
    assert (J2 @ subject_to(gradient, J1)) @ e2 >= 0
    lam = 0.01  # the damped projector leaks λ²(JJᵀ + λ²I)⁻¹J into the superior task: bounded, small here
    leak = J1 @ nullspace_projector(J1, lam) @ dq2
    expected = lam**2 * np.linalg.solve(J1 @ J1.T + lam**2 * np.eye(3), J1 @ dq2)
    np.testing.assert_allclose(leak, expected, atol=1e-12)
    assert np.linalg.norm(leak) < 1e-2 * np.linalg.norm(J1 @ dq2)


def test_composition_needs_one_effector():
    a = JointPositionController("a", "head", (0, 0), QuiescenceDetector())
    b = JointPositionController("b", "left_arm", np.zeros(7), QuiescenceDetector())
    with pytest.raises(ControlBasisError, match="one effector"):
        Composite(a, b)


def _reach(kin, target, steps):
    det = QuiescenceDetector(0.01, 5e-5, 5e-4, 20, 30)
    reach = ReachController(kin, "left", lambda ctx: np.asarray(target), det)
    posture = JointPositionController("posture", "left_arm", (0, 1.2, 0, 1.2, 0, 0.6, 0), QuiescenceDetector())
    c = Composite(reach, posture)
    c.start()
    lo, hi = joint_limits(kin, ARM)
    q = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.6, 0.0])
    target_q, frame = q.copy(), Frame({"left_arm": q})
    for _ in range(steps):
        out = c.step(StepContext(frame))
        target_q = integrate(target_q, frame.joint_pos["left_arm"], out[0], 0.01, lo, hi)
        frame.joint_pos["left_arm"] = target_q.copy()  # servos that track their target
        if c.predicate is P.CONVERGED:
            break
    err = np.linalg.norm(target - reach.grasp_point(StepContext(frame)))
    assert (lo <= frame.joint_pos["left_arm"]).all() and (frame.joint_pos["left_arm"] <= hi).all()
    return c.predicate, err


def test_reach_converges_on_a_reachable_target_and_stalls_beyond_reach(kin):
    predicate, err = _reach(kin, np.array([0.75, 0.35, 0.8635]), 600)
    assert predicate is P.CONVERGED and err < 0.011
    predicate, err = _reach(kin, np.array([1.5, 0.35, 0.8635]), 1500)
    assert predicate is P.CONVERGED and err > 0.3  # quiescent at full stretch: 1, yet no touch


def test_eq2_and_grasp_absorbing_states():
    assert eq2(False, (P.CONVERGED,), True, False) is P.NOT_RUNNING
    assert eq2(True, (P.NO_STIMULUS, P.NO_STIMULUS), False, False) is P.NO_STIMULUS
    assert eq2(True, (P.DESCENDING, P.NO_STIMULUS), False, False) is P.DESCENDING
    assert eq2(True, (P.CONVERGED, P.CONVERGED), True, False) is P.CONVERGED
    # GRASP closing on nothing: the fingers reach `closed`, φ3 never sees contact: (1, -), predicate -.
    grasp = Grasp()
    tips = {f"right_hand_f{i}": np.zeros(6) for i in (1, 2, 3)}
    frame = Frame({"right_hand": np.zeros(4)}, fingertip_force=tips)
    ctx = StepContext(frame, SimpleNamespace(object_position=np.array([0.8, -0.3, 0.86])))
    grasp.start(ctx, np.random.default_rng(0))
    assert grasp.effectors == ("right_hand",)
    for _ in range(600):
        frame.joint_pos["right_hand"] = frame.joint_pos["right_hand"] + 0.01 * grasp.step(ctx).get(
            "right_hand", np.zeros(4)
        )
        if grasp.predicate in (P.CONVERGED, P.NO_STIMULUS):
            break
    assert grasp.predicate is P.NO_STIMULUS and grasp.controller_predicates() == {"phi2": "1", "phi3": "-"}


def test_learning_modules_load_no_simulator_viewer_or_web_framework():
    modules = [
        "learning",
        "learning.control_basis.controllers",
        "learning.control_basis.schemas",
        "learning.control_basis.perception",
        "learning.q_learning",
        "learning.hidden_state",
        "learning.control_basis.learner",
    ]
    code = f"import sys, {', '.join(modules)}; print('\\n'.join(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = {m.split(".")[0] for m in out.stdout.split()}
    assert not {"mujoco", "viser", "fastapi", "sim", "studies", "server"} & loaded


def test_a_converged_tracker_with_hysteresis_stays_converged_until_it_drifts_past_release():
    det = QuiescenceDetector(0.01, tolerance=1e-3, release=1e-2)
    det.start()
    assert det.observe(5e-4) is P.CONVERGED
    assert det.observe(5e-3) is P.CONVERGED  # within the release band: still 1
    assert det.observe(2e-2) is P.DESCENDING and det.observe(5e-3) is P.DESCENDING  # lost, then not yet back


def test_the_approach_frame_points_the_palm_from_the_shoulder_with_the_fingers_closing_level():
    shoulder, ball = np.array([0.1, 0.33, 1.1]), np.array([1.0, 0.1, 0.8635])
    R = approach_frame(shoulder, ball)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], (ball - shoulder) / np.linalg.norm(ball - shoulder), atol=1e-12)
    assert abs(R[:, 1] @ (0, 0, 1)) < 1e-12  # hand y (the fingers' closing direction) horizontal
    assert approach_frame(shoulder, ball, current_x=-R[:, 0])[:, 0] @ R[:, 0] == pytest.approx(-1.0)
    assert np.linalg.norm(orientation_error(R, R)) < 1e-12


def test_the_palm_jacobian_by_differences_matches_the_rotations(kin):
    o = HandOrientationController(kin, "left", lambda ctx: None, QuiescenceDetector())
    q = np.array([0.1, 1.0, -0.2, 1.5, 0.3, -0.6, 0.2])
    J = o.jacobian(StepContext(Frame({"left_arm": q})))
    dq = np.array([0.3, -0.2, 0.1, 0.2, -0.4, 0.1, 0.5]) * 1e-4
    joints = dict(zip(DEXTER_GROUPS["left_arm"], q, strict=True))
    moved = dict(zip(DEXTER_GROUPS["left_arm"], q + dq, strict=True))
    R0, R1 = kin.rotation("left_hand_palm", joints), kin.rotation("left_hand_palm", moved)
    W = (R1 - R0) @ R0.T
    np.testing.assert_allclose(J @ dq, (W[2, 1], W[0, 2], W[1, 0]), atol=1e-8)


def test_the_hand_orientation_above_the_reach_meets_both_and_reports_the_reach(kin):
    """Task-priority composition: the orientation (superior) and the grasp point (subordinate) both reach
    their references where the ball is within reach; the composite's predicate is the reach's."""
    shoulder = kin.position("left_wam_link1", {})
    ball = np.array([0.85, 0.3, 0.8635])
    reach = ReachController(kin, "left", lambda ctx: ball, QuiescenceDetector(0.01, 5e-5, 1e-5, 20, 30))
    orient = HandOrientationController(
        kin, "left", lambda ctx: approach_frame(shoulder, ball, orient.rotation(ctx)[:, 0]), QuiescenceDetector()
    )
    arm = Composite(orient, reach, task_priority=True, detector=reach.detector)
    posture = JointPositionController("posture", "left_arm", Reach(kin).posture, QuiescenceDetector(), gain=0.5)
    c = Composite(arm, posture, projector_damping=0.02)
    c.start()
    lo, hi = joint_limits(kin, ARM)
    frame = Frame({"left_arm": Reach(kin).posture.copy()})
    for _ in range(800):
        out = c.step(StepContext(frame))
        frame.joint_pos["left_arm"] = np.clip(frame.joint_pos["left_arm"] + 0.01 * out[0], lo, hi)
        if c.predicate is P.CONVERGED:
            break
    ctx = StepContext(frame)
    assert c.predicate is P.CONVERGED and np.linalg.norm(reach.error(ctx)) < 0.011
    assert np.linalg.norm(orient.error(ctx)) < 0.05
