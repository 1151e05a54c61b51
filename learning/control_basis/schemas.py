"""Schemas of 001 §II as actions with absorbing states: SEARCH-TRACK (φ0, φ1), GRASP (φ2, φ3), REACH (φ4).

A schema runs a fixed policy over the predicates of its controllers (001 Fig. 2) and reports its own
predicate by eq. 2: X not running, 0 outside its absorbing states, 1 in an absorbing goal state, and -
when no controller has a stimulus or it ends in an absorbing state without one (GRASP closing on
nothing: 001's (1, −1); 000 calls it the unrewarding absorbing state). Velocity commands per actuator
group come out; the learner integrates them into servo targets. The arm (and hand) is chosen by the
object's side (001 §III-A): left for y ≥ 0, right otherwise.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from learning.control_basis.arm import HandOrientationController, approach_frame
from learning.control_basis.controllers import (
    Composite,
    ForceController,
    ImageTrackController,
    JointPositionController,
    Predicate,
    QuiescenceDetector,
    ReachController,
    StepContext,
)

P = Predicate
Velocities = dict[str, np.ndarray]


def eq2(running: bool, predicates: Sequence[Predicate], goal: bool, failure: bool) -> Predicate:
    """The predicate of a schema (001 eq. 2): its controllers' predicates and whether its state is an
    absorbing goal or failure state."""
    if not running:
        return P.NOT_RUNNING
    if failure or all(p is P.NO_STIMULUS for p in predicates):
        return P.NO_STIMULUS
    return P.CONVERGED if goal else P.DESCENDING


def object_side(ctx: StepContext, default: str = "right") -> str:
    """The arm (and hand) for the object: the context's `side` once the episode has chosen one, else by
    the object's side of the robot."""
    if getattr(ctx, "side", None) is not None:
        return ctx.side
    pos = None if ctx.percept is None else ctx.percept.object_position
    return default if pos is None else ("left" if pos[1] >= 0 else "right")


class Action(ABC):
    """A schema or controller used as an action: start, step until its predicate is absorbing, stop."""

    name: str
    effectors: tuple[str, ...] = ()
    preempts: tuple[str, ...] = ()  # actions it stops when it starts, beyond those sharing an effector

    def __init__(self):
        self.predicate = P.NOT_RUNNING

    @abstractmethod
    def start(self, ctx: StepContext, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Begin; position targets to set at once (a preshape), per actuator group."""

    @abstractmethod
    def step(self, ctx: StepContext) -> Velocities: ...

    def stop(self) -> None:
        self.predicate = P.NOT_RUNNING

    def controller_predicates(self) -> dict[str, str]:
        return {}


class SearchTrack(Action):
    """φ0 saccades to random head configurations until a feature is found; φ1 then keeps it centred.

    The saccade targets form a grid over the table; a configuration where a feature was found before
    is drawn more often (the context-sensitive distribution of 001). Absorbing: tracking converged (1);
    `max_saccades` without a feature (-). Once converged it keeps tracking when stepped.
    """

    name, effectors = "search_track", ("head",)

    def __init__(
        self,
        pans=(-0.6, -0.2, 0.2, 0.6),
        tilts=(0.55, 0.85),
        max_saccades: int = 8,
        dwell_steps: int = 25,
        dt: float = 0.01,
    ):
        super().__init__()
        self.grid = np.array([(p, t) for p in pans for t in tilts], float)
        self.found_counts = np.zeros(len(self.grid))
        self.max_saccades, self.dwell_steps = max_saccades, dwell_steps
        self.saccade = JointPositionController(
            "saccade", "head", self.grid[0], QuiescenceDetector(dt, 1e-5, 2e-3, 5, 10), gain=4.0
        )
        self.track = ImageTrackController(QuiescenceDetector(dt, 4.5e-4, 1e-3, 10, 10, release=1e-2))

    def start(self, ctx, rng):
        self.rng, self.saccades, self._cell = rng, 0, None
        self.track.stop()
        self._next_saccade()
        return {}

    def _next_saccade(self) -> None:
        self.saccades += 1
        w = 1.0 + self.found_counts
        self._cell = int(self.rng.choice(len(self.grid), p=w / w.sum()))
        self.saccade.reference = self.grid[self._cell]
        self.saccade.start()
        self._dwell = 0

    def step(self, ctx):
        visible = ctx.percept is not None and ctx.percept.target_image is not None
        if visible and not self.track.running:
            if self.saccade.running and self._cell is not None:
                self.found_counts[self._cell] += 1
            self.saccade.stop()
            self.track.start()
        out = None
        if self.track.running:
            out = self.track.step(ctx)
            if self.track.predicate is P.NO_STIMULUS:  # the feature outran the tracker: search again
                self.track.stop()
                self._next_saccade()
        elif self.saccade.running:
            out = self.saccade.step(ctx)
            if self.saccade.predicate is P.CONVERGED:
                self._dwell += 1  # hold still long enough for a fresh, still image
                if self._dwell > self.dwell_steps and self.saccades < self.max_saccades:
                    self._next_saccade()
        exhausted = self.saccades >= self.max_saccades and self._dwell > self.dwell_steps
        self.predicate = eq2(
            True,
            (self.saccade.predicate, self.track.predicate),
            self.track.predicate is P.CONVERGED,
            exhausted and not self.track.running,
        )
        return {} if out is None else {"head": out[0]}

    def stop(self):
        super().stop()
        self.saccade.stop()
        self.track.stop()

    def controller_predicates(self):
        return {"phi0": str(self.saccade.predicate), "phi1": str(self.track.predicate)}


class Grasp(Action):
    """φ2 flexes the fingers toward `closed`; φ3, asserted meanwhile, then holds a reference tip force.

    001 Fig. 2(b): after φ2 converges, (1, −) is absorbing (nothing in the hand: predicate -), (1, 1)
    absorbing (force closure: 1), (1, 0) runs φ3 until 1 or `force_steps` pass (then -).
    """

    name = "grasp"

    def __init__(
        self,
        closed=(2.2, 2.2, 2.2),
        force: float = 3.0,
        force_tolerance: float = 1.5,
        force_steps: int = 300,
        envelop_min: float = 0.45,
        dt: float = 0.01,
    ):
        super().__init__()
        self.closed, self.force, self.force_steps, self.dt = np.asarray(closed, float), force, force_steps, dt
        self.force_tolerance = force_tolerance  # [N] on each tip: the band that reads as wrench closure
        self.envelop_min = envelop_min

    def start(self, ctx, rng):
        self.side = object_side(ctx)
        self.effectors = (f"{self.side}_hand",)
        spread = float(ctx.frame.joint_pos[self.effectors[0]][0])
        self.flex = JointPositionController(
            "flex",
            self.effectors[0],
            (spread, *self.closed),
            # stalled on an object (the fingers creep while it settles) counts as quiescent: |dφ/dt| < 0.1
            QuiescenceDetector(self.dt, 1e-4, 0.1, 10, 20),
            gain=4.0,
            mask=(0, 1, 1, 1),
        )
        self.hold = ForceController(
            self.side, QuiescenceDetector(self.dt, 0.5 * 3 * self.force_tolerance**2), reference=self.force
        )
        self.flex.start()
        self.hold.start()
        self._force_steps, self._done = 0, None
        return {}

    def step(self, ctx):
        if self._done is not None:  # absorbing: keep squeezing an object, leave an empty hand be
            out = self.hold.step(ctx) if self._done is P.CONVERGED else None
            return {} if out is None else {self.effectors[0]: out[0]}
        force_cmd = self.hold.step(ctx)  # φ3's predicate, asserted while φ2 closes
        out = None
        if self.flex.predicate is not P.CONVERGED:
            out = self.flex.step(ctx)
        if self.flex.predicate is P.CONVERGED:
            closure = self.hold.predicate is P.CONVERGED and self.enveloping(ctx)
            if self.hold.predicate is P.NO_STIMULUS or closure:
                self._done = self.hold.predicate
            else:
                out, self._force_steps = force_cmd, self._force_steps + 1
                if self._force_steps > self.force_steps:
                    self._done = P.NO_STIMULUS
        self.predicate = eq2(
            True, (self.flex.predicate, self.hold.predicate), self._done is P.CONVERGED, self._done is P.NO_STIMULUS
        )
        return {} if out is None else {self.effectors[0]: out[0]}

    def enveloping(self, ctx) -> bool:
        """The hand wraps the object: every finger closed at least `envelop_min` [rad]. A finger that
        barely moved means the object sits against it, held at the other fingers' tips: the grip an arm
        at full stretch gets on a ball beyond its reach, which does not count as the grasp."""
        return bool((np.asarray(ctx.frame.joint_pos[self.effectors[0]], float)[1:] >= self.envelop_min).all())

    def controller_predicates(self):
        if not hasattr(self, "flex"):
            return {}
        return {"phi2": str(self.flex.predicate), "phi3": str(self.hold.predicate)}


class Reach(Action):
    """φ4 (posture ◁ orientation ◁ reach): the hand's grasp point to the object's triangulated position,
    approached along the line from the shoulder: first to `approach` [m] short of the ball, then to
    `final` [m] short of its centre (the palm just clear of it) more slowly, the hand turned so that the
    fingers close horizontally (control_basis_arm), the 7-DOF arm's remaining redundancy spent on a
    forward-reaching posture. The hand opens to the preshape before the arm moves (closed fingers
    would knock the ball, and their touch is not the grasp's). An arm far from that posture (more
    than `ready_distance` [rad] on a joint, e.g. hanging straight at the zero pose, a singularity from
    which the Cartesian descent folds the elbow backwards into its limits) first moves to it in joint
    space, unless its hand is already within `ready_radius` [m] of the ball (stretched towards it, or
    towards where it last saw it: the swing back would cost seconds and sweep the table where a person
    is putting the ball down); a hand already at the ball goes straight to the final stage (a second
    REACH does not pull back and brush the ball). A ball seen to move by more than `approach` [m] during
    the final stage (a person set it down elsewhere) sends the hand back to the approach stage, towards
    where it now lies. Predicate: - without an object position, 0 while moving, 1 when
    converged at the ball or stalled at full stretch short of it."""

    name = "reach"
    preempts = ("grasp",)  # it preshapes the hand: a grasp still holding it is over

    def __init__(
        self,
        kinematics: Any,
        offset=(0.0, 0.0, 0.0),
        posture=(0.0, 0.5, 0.0, 2.2, 0.0, -0.5, 0.0),
        preshape=(0.0, 0.0, 0.0, 0.0),
        ready_distance: float = 0.6,
        ready_radius: float = 0.45,
        approach: float = 0.10,
        final: float = 0.025,
        dt: float = 0.01,
    ):
        super().__init__()
        self.kinematics, self.offset, self.dt = kinematics, np.asarray(offset, float), dt
        self.posture, self.preshape = np.asarray(posture, float), np.asarray(preshape, float)
        self.ready_distance, self.ready_radius = ready_distance, ready_radius
        self.approach, self.final = approach, final
        self.open_tolerance = 0.15  # [rad] on each finger: the preshape is reached

    def _ball(self, ctx):
        pos = None if ctx.percept is None else ctx.percept.object_position
        return None if pos is None or self.kinematics is None else np.asarray(pos, float) + self.offset

    def _target(self, short: float):
        def target(ctx):
            ball = self._ball(ctx)
            if ball is None:
                return None
            u = ball - self.shoulder
            return ball - short * u / max(np.linalg.norm(u), 1e-9)

        return target

    def _desired(self, ctx):
        ball = self._ball(ctx)
        if ball is None:
            return None
        return approach_frame(self.shoulder, ball, self.orient.rotation(ctx)[:, 0])

    def _stage(self, short: float, tolerance: float, max_speed: float, rate: float, settle: int) -> Composite:
        reach = ReachController(
            self.kinematics,
            self.side,
            self._target(short),
            QuiescenceDetector(self.dt, 0.5 * tolerance**2, rate, settle, 2 * settle),
            max_speed=max_speed,
        )
        posture = JointPositionController("posture", self.arm, self.posture, QuiescenceDetector(self.dt), gain=0.5)
        # The hand's orientation above the reach: at full stretch short of a ball beyond reach the arm gives
        # up position, not the fingers' horizontal plane (they would strike the table). Where the ball is
        # within reach both are met, and the predicate is the reach's.
        arm = Composite(self.orient, reach, task_priority=True, detector=reach.detector)
        return Composite(arm, posture, projector_damping=0.02)

    def start(self, ctx, rng):
        self.side = object_side(ctx)
        self.arm = arm = f"{self.side}_arm"
        self.effectors = (arm,)
        self.shoulder = self.kinematics.position(f"{self.side}_wam_link1", {}) if self.kinematics is not None else None
        self.orient = HandOrientationController(self.kinematics, self.side, self._desired, QuiescenceDetector(self.dt))
        # The final stage is patient: near full stretch the damped descent creeps, and stopping early
        # leaves the hand short of a ball it could have reached.
        self.stages = [self._stage(self.approach, 0.03, 1.0, 5e-4, 20), self._stage(self.final, 0.008, 0.4, 1e-4, 30)]
        self.controller = self.stages[0]
        self.ready = JointPositionController("ready", arm, self.posture, QuiescenceDetector(self.dt, 0.5 * 0.15**2))
        self._far = np.abs(np.asarray(ctx.frame.joint_pos[arm], float) - self.posture).max() > self.ready_distance
        ball = self._ball(ctx)
        self._final_ball = None  # where the ball was seen when the final stage began
        if ball is not None and self.kinematics is not None:
            gap = np.linalg.norm(self.stages[1].superior.subordinate.grasp_point(ctx) - ball)
            self._far = self._far and gap > self.ready_radius
            if gap < self.approach + 0.03:  # already at the ball: no swing back
                self._far, self.controller = False, self.stages[1]
        self._opening = True
        return {f"{self.side}_hand": self.preshape.copy()}

    def step(self, ctx):
        if self._opening:  # the hand opens before the arm moves: closed fingers would knock the ball
            hand = np.asarray(ctx.frame.joint_pos[f"{self.side}_hand"], float)
            if self._ball(ctx) is None:
                self.predicate = P.NO_STIMULUS
                return {}
            self.predicate = P.DESCENDING
            if np.abs(hand - self.preshape)[1:].max() > self.open_tolerance:
                return {}
            self._opening = False
            (self.ready if self._far else self.controller).start()
        if self.ready.running:
            if self._ball(ctx) is None:
                self.ready.stop()
                self.predicate = P.NO_STIMULUS
                return {}
            out = self.ready.step(ctx)
            self.predicate = P.DESCENDING
            if self.ready.predicate is not P.CONVERGED:
                return {} if out is None else {self.arm: out[0]}
            self.ready.stop()
            self.controller.start()
        if self.controller is self.stages[1]:
            ball = self._ball(ctx)
            if self._final_ball is None:
                self._final_ball = ball
            elif ball is not None and np.linalg.norm(ball - self._final_ball) > self.approach:
                self._switch(self.stages[0])  # the ball was moved: approach it where it now lies
        out = self.controller.step(ctx)
        self.predicate = self.controller.predicate
        if self.controller is self.stages[0] and self.predicate is P.CONVERGED:
            self._switch(self.stages[1])  # at the approach point (or as near as the arm gets): on to the ball
            self.predicate = P.DESCENDING
        return {} if out is None else {self.arm: out[0]}

    def _switch(self, stage: Composite) -> None:
        self.controller.stop()
        self.controller = stage
        self.controller.start()
        self._final_ball = None

    def stop(self):
        super().stop()
        if hasattr(self, "controller"):
            self.controller.stop()
            self.ready.stop()

    def controller_predicates(self):
        if not hasattr(self, "controller"):
            return {}
        stage = "open" if self._opening else "approach" if self.controller is self.stages[0] else "final"
        return {"ready": str(self.ready.predicate), "phi4": str(self.controller.predicate), "stage": stage}
