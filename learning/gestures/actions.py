"""The actions of seed 000 §V: ST(human), ST(obj) with the object monitor, RG(obj) from REACHGRAB.

- `FeatureSearchTrack`: seed 001's SEARCH-TRACK schema proceduralised to one visual feature, the person
  (the larger foreground region) or the object of interest, with its own saccade grid.
- `object_monitor`: φ_m^obj, a controller without effector: 1 when the object's triangulated position is
  on g's success side, 0 on the other, - before the position is known.
- `ReachGrab`: the REACHGRAB program (REACH, then GRASP; 001's learned π* after SEARCH-TRACK) used as one
  action, with the arm as its procedural parameter (by the object's side, the other arm, both arms).
  Predicate: 0 while it runs, 1 when a hand touches the object (two fingertips) or grasps it, - when
  it ends without (out of reach: the outstretched arm that 000 reads as pointing). A failed REACHGRAB
  gives its arm back: it withdraws to the ready posture (`withdraw_steps` at most) before it reports -,
  so that each RG(obj) is a reach of its own, as a person sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from learning.control_basis.controllers import (
    JointPositionController,
    Monitor,
    Predicate,
    QuiescenceDetector,
    StepContext,
)
from learning.control_basis.schemas import Action, Grasp, Reach, SearchTrack
from learning.prospective import ContextBoundary

P = Predicate
HUMAN_GRID = {"pans": (-0.4, 0.0, 0.4), "tilts": (0.15, 0.35)}
OBJECT_GRID = {"pans": (-0.45, -0.15, 0.15, 0.45), "tilts": (0.45, 0.7)}


@dataclass
class _Target:
    target_image: np.ndarray | None


class FeatureSearchTrack(SearchTrack):
    """SEARCH-TRACK attending to one feature of the gesture percept: "human" or "object". Its quiescence
    (1) is the feature held centred for `dwell_s`: a look, not a glance (a tracker that converges at once,
    on a feature already centred, would otherwise end before anyone could see the robot look)."""

    def __init__(
        self, name: str, feature: str, pans, tilts, dt: float = 0.01, max_saccades: int = 6, dwell_s: float = 1.0
    ):
        super().__init__(pans=pans, tilts=tilts, max_saccades=max_saccades, dt=dt)
        self.name, self.feature = name, feature
        self.dwell = int(round(dwell_s / dt))

    def start(self, ctx, rng):
        self._held = 0
        return super().start(ctx, rng)

    def step(self, ctx):
        p = ctx.percept
        image = None if p is None else (p.human_image if self.feature == "human" else p.object_image)
        out = super().step(StepContext(ctx.frame, _Target(image), ctx.dt, ctx.side))
        self._held = self._held + 1 if self.predicate is P.CONVERGED else 0
        if self.predicate is P.CONVERGED and self._held < self.dwell:
            self.predicate = P.DESCENDING
        return out


def object_monitor(boundary: ContextBoundary) -> Monitor:
    """φ_m^obj for g: reads f_j (the object's x [m]) from the triangulated position."""
    axis = "xyz".index(boundary.feature[-1]) if boundary.feature[-1] in "xyz" else 0

    def sigma(ctx: Any) -> float | None:
        pos = None if ctx.percept is None else ctx.percept.object_position
        return None if pos is None else float(pos[axis])

    side = "<" if boundary.success_below else ">"
    return Monitor(f"m_obj:{boundary.feature}{side}{boundary.threshold:.3f}", sigma, lambda v: boundary.g(v) == 1)


class _Arm:
    """One arm's REACH then GRASP."""

    def __init__(self, kinematics: Any, side: str, dt: float, reach_steps: int, withdraw_steps: int = 120):
        self.side, self.reach_steps, self.withdraw_steps = side, reach_steps, withdraw_steps
        self.reach, self.grasp = Reach(kinematics, dt=dt), Grasp(dt=dt)
        self.withdraw = JointPositionController(
            "withdraw", f"{side}_arm", self.reach.posture, QuiescenceDetector(dt, 0.5 * 0.1**2), gain=3.0
        )
        self.stage, self.steps = "reach", 0

    def start(self, ctx, rng) -> dict[str, np.ndarray]:
        self.stage, self.steps = "reach", 0
        return self.reach.start(StepContext(ctx.frame, ctx.percept, ctx.dt, self.side), rng)

    def step(self, ctx, rng) -> dict[str, np.ndarray]:
        c = StepContext(ctx.frame, ctx.percept, ctx.dt, self.side)
        self.steps += 1
        if self.stage == "reach":
            out = self.reach.step(c)
            if self.reach.predicate is P.NO_STIMULUS:
                self.stage = "failed"  # nothing to reach for: the arm has not moved out
            elif self.reach.predicate is P.CONVERGED or self.steps > self.reach_steps:
                self.grasp.start(c, rng)
                self.stage = "grasp"
            return out
        if self.stage == "grasp":
            out = self.grasp.step(c)
            if self.grasp.predicate is P.CONVERGED:
                self.stage = "grasped"
            elif self.grasp.predicate is P.NO_STIMULUS:
                self.stage, self.steps = "withdraw", 0
                self.grasp.stop()
                self.withdraw.start()
            return out
        if self.stage == "withdraw":
            out = self.withdraw.step(c)
            if self.withdraw.predicate is P.CONVERGED or self.steps > self.withdraw_steps:
                self.withdraw.stop()
                self.stage = "failed"
            return {} if out is None else {f"{self.side}_arm": out[0]}
        return {}

    def stop(self) -> None:
        self.reach.stop()
        self.grasp.stop()
        self.withdraw.stop()


class ReachGrab(Action):
    """RG(obj): REACH then GRASP at the object of interest with the arm(s) of `option`, the head keeping
    the object in view meanwhile (REACHGRAB's own SEARCH-TRACK, `tracker`): the program uses the head too.
    Its step reads the gesture percept (the tracker) and seed 001's percept in it (`base`: the arms)."""

    name = "rg_obj"

    def __init__(self, kinematics: Any, dt: float = 0.01, reach_steps: int = 500, tracker: Any = None):
        super().__init__()
        self.kinematics, self.dt, self.reach_steps, self.tracker = kinematics, dt, reach_steps, tracker
        self.option = "by_side"
        self.arms: list[_Arm] = []
        self.touched = False

    def sides(self, ctx) -> tuple[str, ...]:
        pos = None if ctx.percept is None else ctx.percept.object_position
        by_side = "right" if pos is None or pos[1] < 0 else "left"
        other = "left" if by_side == "right" else "right"
        return {"by_side": (by_side,), "other_arm": (other,), "both_arms": (by_side, other)}[self.option]

    @staticmethod
    def _base(ctx) -> StepContext:
        p = ctx.percept
        return StepContext(ctx.frame, getattr(p, "base", p), ctx.dt, ctx.side)

    def start(self, ctx, rng):
        self.rng, self.touched = rng, False
        base = self._base(ctx)
        sides = self.sides(base)
        self.effectors = tuple(f"{s}_{part}" for s in sides for part in ("arm", "hand"))
        if self.tracker is not None:
            self.effectors += ("head",)
            self.tracker.stop()
            self.tracker.start(ctx, rng)
        self.arms = [_Arm(self.kinematics, s, self.dt, self.reach_steps) for s in sides]
        preset: dict[str, np.ndarray] = {}
        for arm in self.arms:
            preset.update(arm.start(base, rng))
        self.predicate = P.DESCENDING
        return preset

    def step(self, ctx):
        out: dict[str, np.ndarray] = {}
        if self.tracker is not None:
            out.update(self.tracker.step(ctx))
        base_ctx = self._base(ctx)
        for arm in self.arms:
            out.update(arm.step(base_ctx, self.rng))
        base = base_ctx.percept
        self.touched |= bool(base is not None and getattr(base, "tactile_events", 0))
        stages = {a.stage for a in self.arms}
        if self.touched or "grasped" in stages:
            self.predicate = P.CONVERGED
        elif stages <= {"failed"}:
            self.predicate = P.NO_STIMULUS
        else:
            self.predicate = P.DESCENDING
        return out

    def stop(self):
        super().stop()
        for arm in self.arms:
            arm.stop()
        if self.tracker is not None:
            self.tracker.stop()

    def controller_predicates(self):
        return {a.side: a.stage for a in self.arms}
