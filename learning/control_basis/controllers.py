"""The control basis: controllers c(φ, σ, τ), their predicates {X, -, 0, 1}, nullspace composition, monitors.

Seeds 001 §II and 000 §III-C. A controller descends a potential φ = ½‖e‖² of a task error e, read from a
feedback resource σ, by moving an effector resource τ (an actuator group). Its velocity command is the
resolved rate dq = k J⁺ e with J = ∂(feedback)/∂q; `integrate()` turns it into position targets for the
servos. Its dynamic state is a predicate: X not running, - no target stimulus in σ (e undefined), 0
descending, 1 quiescent (φ below a tolerance, or |dφ/dt| below a threshold for a while). A monitor is a
controller without an effector: it only asserts a condition on σ.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np


class ControlBasisError(ValueError):
    """Base exception of the control-basis learner's modules; messages list the valid options."""


class Predicate(StrEnum):
    NOT_RUNNING = "X"
    NO_STIMULUS = "-"
    DESCENDING = "0"
    CONVERGED = "1"


ABSORBING = frozenset({Predicate.NO_STIMULUS, Predicate.CONVERGED})

# Dexter's effector resources τ: actuator group -> joint names in command order (sim's groups).
DEXTER_GROUPS: dict[str, tuple[str, ...]] = {
    **{f"{s}_arm": tuple(f"{s}_wam_j{i}" for i in range(1, 8)) for s in ("left", "right")},
    **{
        f"{s}_hand": (f"{s}_hand_f2_spread", f"{s}_hand_f1_proximal", f"{s}_hand_f2_proximal", f"{s}_hand_f3_proximal")
        for s in ("left", "right")
    },
    "head": ("head_pan", "head_tilt"),
}


@dataclass
class StepContext:
    """What a controller reads in one control step: the sensor frame, the percept built from it, dt [s],
    and the arm the episode uses once one is chosen (σ, τ allocation: by the object's side)."""

    frame: Any
    percept: Any = None
    dt: float = 0.01
    side: str | None = None


class QuiescenceDetector:
    """The predicate of one controller from the time course of its potential (eq. 1 of 001, 000's values).

    1 when φ ≤ `tolerance`, or when |dφ/dt| < `rate_threshold` for `settle_steps` steps after the first
    `min_steps` (so that a servo's start-up lag does not read as quiescence); 0 otherwise while running.
    With `release`, a converged controller stays 1 until φ exceeds it (a tracker that keeps its feature
    near the centre while the arm moves below it has not lost it).
    """

    def __init__(
        self,
        dt: float = 0.01,
        tolerance: float = 0.0,
        rate_threshold: float = 0.0,
        settle_steps: int = 10,
        min_steps: int = 20,
        release: float | None = None,
    ):
        self.dt, self.tolerance, self.rate_threshold = dt, tolerance, rate_threshold
        self.settle_steps, self.min_steps = settle_steps, min_steps
        self.release = release  # once converged, stays so while φ ≤ release (hysteresis; None: none)
        self.predicate = Predicate.NOT_RUNNING
        self.potential: float | None = None
        self.rate: float | None = None  # dφ/dt [units of φ / s]
        self._steps = self._quiet = 0

    def start(self) -> None:
        self.predicate = Predicate.DESCENDING
        self.potential = self.rate = None
        self._steps = self._quiet = 0

    def stop(self) -> None:
        self.predicate = Predicate.NOT_RUNNING

    def observe(self, potential: float | None) -> Predicate:
        if self.predicate is Predicate.NOT_RUNNING:
            return self.predicate
        if potential is None:  # the stimulus is gone: the error is undefined
            self.potential = self.rate = None
            self._steps = self._quiet = 0
            self.predicate = Predicate.NO_STIMULUS
            return self.predicate
        self.rate = None if self.potential is None else (potential - self.potential) / self.dt
        self.potential = potential
        self._steps += 1
        quiet = self.rate is not None and abs(self.rate) < self.rate_threshold
        self._quiet = self._quiet + 1 if quiet else 0
        settled = self._steps >= self.min_steps and self._quiet >= self.settle_steps
        held = self.release is not None and self.predicate is Predicate.CONVERGED and potential <= self.release
        converged = potential <= self.tolerance or settled or held
        self.predicate = Predicate.CONVERGED if converged else Predicate.DESCENDING
        return self.predicate


def damped_pinv(J: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹; λ = 0 gives the Moore-Penrose pseudo-inverse."""
    if damping == 0.0:
        return np.linalg.pinv(J)
    return J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(J.shape[0]))


def nullspace_projector(J: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """N = I − J⁺J. Undamped, J·N = 0 to rounding. Damped, J·N = λ²(JJᵀ + λ²I)⁻¹J, which shrinks each
    singular direction by λ²/(s² + λ²): a leak of the subordinate into the superior task, small where J
    is well conditioned, but bounded near singularities where the undamped projector jumps."""
    return np.eye(J.shape[1]) - damped_pinv(J, damping) @ J


def subject_to(subordinate: np.ndarray, superior_jacobian: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """φ2 ◁ φ1: the subordinate command projected into the nullspace of the superior objective."""
    return nullspace_projector(superior_jacobian, damping) @ subordinate


def integrate(
    target: np.ndarray,
    measured: np.ndarray,
    velocity: np.ndarray,
    dt: float,
    low: np.ndarray,
    high: np.ndarray,
    max_lead: float = 0.3,
) -> np.ndarray:
    """Position targets for the servos: the last target advanced by dt·dq, within the joint range and at
    most `max_lead` [rad] ahead of the measured position (no wind-up when the arm is blocked)."""
    new = target + dt * velocity
    new = np.clip(new, measured - max_lead, measured + max_lead)
    return np.clip(new, low, high)


def joint_limits(kinematics: Any, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [rad] of named joints from a RobotKinematics' pinocchio model."""
    model = kinematics.model
    idx = [model.joints[model.getJointId(j)].idx_q for j in joints]
    return model.lowerPositionLimit[idx].copy(), model.upperPositionLimit[idx].copy()


class Controller(ABC):
    """c(φ, σ, τ): `feedback` reads σ from the step context; `effector` is τ's actuator group."""

    def __init__(
        self, name: str, effector: str | None, detector: QuiescenceDetector, gain: float = 1.0, max_speed=None
    ):
        self.name, self.effector, self.detector, self.gain = name, effector, detector, gain
        self.damping = 0.0  # of J⁺ in the command [units of the feedback]
        self.max_speed = max_speed  # [rad/s] on the largest joint, so a far target is not thrown at the servos

    @property
    def predicate(self) -> Predicate:
        return self.detector.predicate

    @property
    def running(self) -> bool:
        return self.detector.predicate is not Predicate.NOT_RUNNING

    def start(self) -> None:
        self.detector.start()

    def stop(self) -> None:
        self.detector.stop()

    @abstractmethod
    def error(self, ctx: Any) -> np.ndarray | None:
        """e = reference − feedback in task space; None when σ holds no target stimulus."""

    def jacobian(self, ctx: Any) -> np.ndarray:
        """∂(feedback)/∂q of the effector; the identity for configuration-space objectives."""
        return np.eye(len(ctx.frame.joint_pos[self.effector]))

    def _pinv(self, J: np.ndarray) -> np.ndarray:
        return damped_pinv(J, self.damping)

    def step(self, ctx: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """Update the predicate; the velocity command dq and Jacobian J, or None when idle or without stimulus."""
        if not self.running:
            return None
        e = self.error(ctx)
        self.detector.observe(None if e is None else 0.5 * float(e @ e))
        if e is None:
            return None
        J = self.jacobian(ctx)
        if self.damping == 0.0 and type(self).jacobian is Controller.jacobian:
            dq = self.gain * e  # J = I: pinv(I) is I exactly, and SVD-ing it was a third of the arm's time
        else:
            dq = self.gain * self._pinv(J) @ e
        if self.max_speed is not None:
            dq = dq * min(1.0, self.max_speed / max(float(np.abs(dq).max()), 1e-12))
        return dq, J


class JointPositionController(Controller):
    """A position controller in joint space (φ0 head to a configuration, φ2 fingers to closed, postures)."""

    def __init__(self, name, effector, reference, detector, gain=2.0, mask=None, max_speed=2.0):
        super().__init__(name, effector, detector, gain, max_speed)
        self.reference = np.asarray(reference, float)
        self.mask = None if mask is None else np.asarray(mask, float)  # 0: joints this objective ignores

    def error(self, ctx):
        e = self.reference - ctx.frame.joint_pos[self.effector]
        return e if self.mask is None else e * self.mask


class Composite(Controller):
    """φ_sub ◁ φ_sup on one effector: the superior's command plus the subordinate's, projected into the
    superior's nullspace. Its predicate is the superior's (the subordinate only shapes the posture). Its
    Jacobian is the superior's stacked on the subordinate's, so that a third objective composed below
    it, φ3 ◁ (φ2 ◁ φ1), moves in the nullspace of both.

    With `task_priority`, the subordinate's task velocity J2·dq2, less what the superior's command already
    does to it, is resolved through J2·N1 rather than its joint command projected: dq = dq1 +
    (J2 N1)⁺ J2 (dq2 − dq1), still inside N1. For a joint-space subordinate (J2 = I) the two are one;
    for a task with its own Jacobian (the hand's orientation below the reach) the projected command
    loses most of its effect, the resolved one reaches the objective wherever N1 allows."""

    def __init__(
        self,
        superior: Controller,
        subordinate: Controller,
        projector_damping: float = 0.0,
        task_priority: bool = False,
        detector: QuiescenceDetector | None = None,
    ):
        if superior.effector != subordinate.effector:
            raise ControlBasisError(
                f"composition needs one effector, got {superior.effector!r} and {subordinate.effector!r}"
            )
        # The predicate is the superior's, unless the composition reports its subordinate's (`detector`):
        # a posture-like objective kept above the task it shapes (the hand's roll above the reach).
        super().__init__(f"{subordinate.name}◁{superior.name}", superior.effector, detector or superior.detector)
        self.superior, self.subordinate, self.projector_damping = superior, subordinate, projector_damping
        self.task_priority = task_priority

    def start(self):
        self.superior.start()
        self.subordinate.start()

    def stop(self):
        self.superior.stop()
        self.subordinate.stop()

    def error(self, ctx):
        return self.superior.error(ctx)

    def step(self, ctx):
        sup = self.superior.step(ctx)
        sub = self.subordinate.step(ctx)
        if sup is None:
            return None
        dq, J = sup
        if sub is not None:
            if self.task_priority:
                N = nullspace_projector(J, self.projector_damping)
                J2 = sub[1]
                dq = dq + N @ damped_pinv(J2 @ N, 0.05) @ (J2 @ (sub[0] - dq))
            else:
                dq = dq + subject_to(sub[0], J, self.projector_damping)
            J = np.vstack((J, sub[1]))
        return dq, J


class Monitor:
    """A controller without effector: asserts `test` on the value `sigma` reads (None: undefined → -)."""

    def __init__(self, name: str, sigma: Callable[[Any], Any], test: Callable[[Any], bool]):
        self.name, self.sigma, self.test = name, sigma, test
        self.predicate = Predicate.NO_STIMULUS

    def observe(self, ctx: Any) -> Predicate:
        value = self.sigma(ctx)
        if value is None:
            self.predicate = Predicate.NO_STIMULUS
        else:
            self.predicate = Predicate.CONVERGED if self.test(value) else Predicate.DESCENDING
        return self.predicate


class ImageTrackController(Controller):
    """φ1: the tracked visual feature to the image centre, with the pan/tilt head (between the two eyes).

    σ is the percept's `target_image`, the feature's normalised image coordinates (x right, y down, the
    mean over the cameras that see it). Panning left (+) moves features right, tilting down (+) moves
    them up: J = diag(1, −1) near the optical axis.
    """

    JACOBIAN = np.array([[1.0, 0.0], [0.0, -1.0]])

    def __init__(self, detector: QuiescenceDetector, gain: float = 3.0):
        super().__init__("track", "head", detector, gain)
        self._J_pinv: np.ndarray | None = None

    def error(self, ctx):
        xy = None if ctx.percept is None else ctx.percept.target_image
        return None if xy is None else -np.asarray(xy, float)

    def jacobian(self, ctx):
        return self.JACOBIAN

    def _pinv(self, J: np.ndarray) -> np.ndarray:
        # J is the constant diag(1, -1): its pseudo-inverse once, the same bits as an SVD a step (which was
        # 11 of the tracker's 14 us a step)
        if self._J_pinv is None:
            self._J_pinv = damped_pinv(self.JACOBIAN, self.damping)
        return self._J_pinv


class ForceController(Controller):
    """φ3: a reference force at each fingertip (wrench closure with the three fingers of a BarrettHand).

    σ: the load cells' force magnitudes; no contact on any tip → no stimulus. The proximal joints move
    the tips with an assumed contact stiffness; the spread is left alone.
    """

    def __init__(
        self,
        side: str,
        detector: QuiescenceDetector,
        reference: float = 1.0,
        contact: float = 1.0,  # [N]: a finger swinging fast reads up to ~0.7 N of its own inertia
        stiffness: float = 10.0,
        gain: float = 1.0,
    ):
        super().__init__("force", f"{side}_hand", detector, gain)
        self.side, self.reference, self.contact, self.stiffness = side, reference, contact, stiffness

    def tip_forces(self, ctx) -> np.ndarray:
        ft = ctx.frame.fingertip_force
        return np.array(
            [float(np.linalg.norm(np.asarray(ft.get(f"{self.side}_hand_f{i}", np.zeros(3)))[:3])) for i in (1, 2, 3)]
        )

    def error(self, ctx):
        f = self.tip_forces(ctx)
        return None if f.max() < self.contact else self.reference - f

    def jacobian(self, ctx):
        return self.stiffness * np.eye(3, 4, k=1)


class ReachController(Controller):
    """φ4: the hand's grasp point to a Cartesian target, resolved rate with RobotKinematics' Jacobian.

    `target(ctx)` is σ (the object's triangulated position [m], world frame) or None. Damped least
    squares (λ = `damping` [m]) keeps the command bounded when the target is out of reach and the arm
    stretches to its singular, straight configuration, where it then stalls: quiescence, predicate 1.
    """

    def __init__(
        self,
        kinematics: Any,
        side: str,
        target: Callable[[Any], np.ndarray | None],
        detector: QuiescenceDetector,
        gain: float = 2.0,
        damping: float = 0.05,
        offset: Sequence[float] = (0.0, 0.0, 0.12),
        max_speed: float = 1.0,
    ):
        super().__init__("reach", f"{side}_arm", detector, gain, max_speed)
        self.kinematics, self.target, self.damping = kinematics, target, damping
        self.body, self.offset, self.chain = f"{side}_hand_palm", tuple(offset), DEXTER_GROUPS[f"{side}_arm"]

    def _joints(self, ctx) -> dict[str, float]:
        return dict(zip(self.chain, map(float, ctx.frame.joint_pos[self.effector]), strict=True))

    def grasp_point(self, ctx) -> np.ndarray:
        return self.kinematics.position(self.body, self._joints(ctx), self.offset)

    def error(self, ctx):
        t = self.target(ctx)
        return None if t is None else np.asarray(t, float) - self.grasp_point(ctx)

    def jacobian(self, ctx):
        return self.kinematics.jacobian(self.body, self._joints(ctx), self.chain, self.offset)
