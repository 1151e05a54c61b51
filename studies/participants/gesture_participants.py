"""Simulated participants of seed 000's gesture stages: people across the table who watch Dexter and, when
they notice what it wants, hand it the object by dragging it into its reach.

They act only through HumanInput (Grab, Drag, Release) and see only what a person sees (PersonView): the
robot's head (where its eyes look), its hands, the objects. They do not know the object of interest.
Each sees gestures as events: the robot's gaze settling on an object (an *alternating* gaze when it
looked at them just before), a hand coming to rest stretched out towards an object (pointing; with eye
contact when the robot looked at them within `window_s`). Each event is noticed with its profile's
probability (a single gaze rarely, alternating gazes more, pointing most); the object is read along the
robot's line of sight or arm with angular noise, so under gaze adjacent objects get confused. A noticed
gesture is answered after `reaction_s`: the object is carried to the robot, sometimes first to a place
still beyond its reach (`p_outside_reach`; after a pointing gesture `p_outside_reach_point`, as the
out-stretched hand shows where it goes), lifted over a robot hand stretched out across the way. After
`retry_s` or at the next gesture they look again, and an object that is not where the robot can take it
(put down short, knocked or rolled away) is moved closer, up to `max_tries` hand-overs of one object a
round. Having handed one object, they bring another if the robot points at it (they took the wrong one).
While a robot arm moves out they watch the arm: a gaze then is not answered, the point it ends in is.
Profiles (numbers in the protocol's phase params, `[phases.params.participants.<profile>]`):
naive, knowledgeable (hesitant, over-analysing), robot_experienced (reads gaze by the dominant eye, a bias
of `dominant_eye_bias_rad`, until they realise, `p_realise` per round), bored_tester (after
`boredom_after` rounds, with `p_test`, hides, moves or stacks objects before helping).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.inputs import Drag, Grab, HumanInput, Release
from studies.errors import StudiesError
from studies.participants.hand_motions import line
from studies.participants.helper import Helper

if TYPE_CHECKING:
    from studies.participants.participant import PersonView
    from studies.protocols.schedule import ScheduledEpisode

GESTURE_PROFILES = ("naive", "knowledgeable", "robot_experienced", "bored_tester")
SPEED = 0.5  # [m/s] of a hand carrying an object
EYE = np.array([0.081, 0.0, 0.0])  # midway between Dexter's cameras in its tilt body [m]
AVATAR_EYES = 1.65  # [m] above the avatar's feet
_PALMS = tuple((side, f"{side}_hand_palm") for side in ("left", "right"))
_SHOULDERS = tuple((side, f"{side}_wam_link1") for side in ("left", "right"))


def _norm(v: np.ndarray) -> float:
    """|v| of a 3- or 2-vector: what np.linalg.norm computes for one (sqrt of v.v), without its overhead."""
    return math.sqrt(float(v @ v))


def _unit_clip(x: float) -> float:
    """x clipped to [-1, 1], as np.clip does, for a scalar."""
    return min(max(float(x), -1.0), 1.0)


@dataclass(frozen=True)
class GestureProfile:
    p_gaze_single: float
    p_gaze_alternating: float
    p_point: float
    p_point_contact: float
    gaze_noise_rad: float
    point_noise_rad: float
    p_outside_reach: float
    reaction_s: float
    # after a pointing gesture: the out-stretched hand shows where the object goes (000 §V-B: pointing
    # "causes less ambiguity regarding which is the desired object and where it needs to be placed");
    # None: as after a gaze
    p_outside_reach_point: float | None = None
    retry_s: float = 2.5
    max_tries: int = 3  # hand-overs of one chosen object in a round
    window_s: float = 4.0
    reach_x: tuple[float, float] = (0.82, 0.95)  # where they put the object for the robot [m]
    outside_x: tuple[float, float] = (1.17, 1.28)  # "close enough" that is not [m]
    dominant_eye_bias_rad: float = 0.0
    p_realise: float = 0.0
    boredom_after: int = 0
    p_test: float = 0.0


def profile_from_params(name: str, params: Mapping[str, Any]) -> GestureProfile:
    """The profile's numbers from the phase's `participants` table, strictly."""
    table = dict(params.get("participants", {})).get(name)
    if table is None:
        raise StudiesError(f"phase params have no participants.{name} table; profiles: {list(GESTURE_PROFILES)}")
    valid = {f.name for f in fields(GestureProfile)}
    unknown = set(table) - valid
    if unknown:
        raise StudiesError(f"participants.{name}: unknown keys {sorted(unknown)}; keys: {sorted(valid)}")
    return GestureProfile(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})


def path(start: np.ndarray, goal: np.ndarray, dt: float, lift: float = 0.12) -> list[np.ndarray]:
    """Hand positions: lift, carry over the goal, set down at the goal's height."""
    up = start + [0.0, 0.0, lift]
    over = np.array([goal[0], goal[1], max(up[2], goal[2] + lift)])
    return [p for a, b in ((start, up), (up, over), (over, goal)) for p in line(a, b, SPEED, dt)]


class GestureParticipant:
    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01, profile: str = "naive"):
        if profile not in GESTURE_PROFILES:
            raise StudiesError(f"unknown gesture profile {profile!r}; profiles: {list(GESTURE_PROFILES)}")
        self.code, self.rng, self.dt, self.profile = code, rng, dt, profile
        self.rounds, self.realised = 0, False
        self.log: list[dict[str, Any]] = []  # per round: what they noticed and handed over
        self._plan: Iterator[list[HumanInput]] | None = None

    # -- a round --------------------------------------------------------------------------------------
    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        self.present = episode.person_present
        self._plan = None
        if not self.present:  # the robot alone (looking around, learning its arms' length)
            return
        self.p = profile_from_params(self.profile, episode.params)
        if self.p.dominant_eye_bias_rad and not self.realised and self.rng.random() < self.p.p_realise:
            self.realised = True  # they see that Dexter keeps the object between its eyes
        self._fix_dir, self._fix_since, self._fixation, self._contact_at = None, 0.0, None, -1e9
        self._hands: dict[str, tuple] = {}
        self._chosen: str | None = None
        self._placed_at: float | None = None  # when they last put the object down for the robot
        self._set_z: dict[str, float] = {}  # each object's height where it stood, as it is put down again
        self._tries = 0  # hand-overs of the object chosen now
        self.round = {"noticed": [], "events": 0, "handed": None, "tries": 0, "test": None}
        self.log.append(self.round)
        self._plan = None
        bored = self.p.boredom_after and self.rounds >= self.p.boredom_after
        if self.present and bored and self.rng.random() < self.p.p_test:
            self._plan = self._test(view)
        self.rounds += 1

    def end_episode(self, outcome: str) -> None:
        if self.present:
            self.round["outcome"] = outcome
        self._plan = None

    def poll(self, view: PersonView) -> list[HumanInput]:
        if not self.present:
            return []
        if self._plan is not None:
            step = next(self._plan, None)
            if step is not None:
                return step
            self._plan = None
        events = self._watch(view)
        for kind, target, p in events:
            # a first gesture noticed; or, once an object is handed, the robot pointing at another one:
            # they took the wrong one (000 §V-B: the arm shows which object it wants)
            other = self._chosen is not None and kind.startswith("point") and target != self._chosen
            if target is not None and (self._chosen is None or other) and self.rng.random() < p:
                self.round["noticed"].append(kind)
                self._chosen, self._tries = target, 0
                self.round["handed"] = target
                self._plan = self._hand_over(view, target, self.rng.random() < self._p_outside(kind))
                return []
        if self._chosen is not None and self._placed_at is not None:
            # they look again after `retry_s`, or at a gesture: is it where the robot can take it?
            short = view.object_position(self._chosen)[0] > self.p.reach_x[1] + 0.05
            if view.time - self._placed_at > self.p.retry_s or (events and short):
                self._placed_at = None
                if short and self._tries < self.p.max_tries:
                    self._plan = self._hand_over(view, self._chosen, False)
        return []

    def _p_outside(self, kind: str) -> float:
        """How likely the first placement falls short of the robot's reach, for the gesture noticed."""
        p = self.p
        pointed = kind.startswith("point") and p.p_outside_reach_point is not None
        return p.p_outside_reach_point if pointed else p.p_outside_reach

    # -- what they see --------------------------------------------------------------------------------
    def _read(self, view: PersonView, origin: np.ndarray, direction: np.ndarray, noise: float) -> str | None:
        """The object nearest where a line of sight (or an arm), turned by `noise` about the vertical,
        meets the tabletop's objects."""
        c, s = np.cos(noise), np.sin(noise)
        d = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1], direction[2]])
        objects = view.objects()
        z = float(np.mean([p[2] for p in objects.values()]))
        if d[2] > -1e-3:
            return None
        point = origin + d * (z - origin[2]) / d[2]
        name, dist = min(((n, _norm(p[:2] - point[:2])) for n, p in objects.items()), key=lambda t: t[1])
        return name if dist < 0.3 else None

    def _along(self, view: PersonView, origin: np.ndarray, direction: np.ndarray, noise: float) -> str | None:
        """The object nearest the line of an arm (from the shoulder through the hand), turned by `noise`."""
        c, s = np.cos(noise), np.sin(noise)
        d = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1], direction[2]])
        best, dist = None, 0.3
        for name, p in view.objects().items():
            along = float((p - origin) @ d)
            off = _norm(p - origin - along * d)
            if along > 0 and off < dist:
                best, dist = name, off
        return best

    def _watch(self, view: PersonView) -> list[tuple[str, str | None, float]]:
        p, t, events = self.p, view.time, []
        R = view.body_axes("head_tilt")
        eye, gaze = view.body_position("head_tilt") + R @ EYE, R[:, 0]
        palms = {side: view.body_position(palm) for side, palm in _PALMS}  # each read once a step
        reaching = any(_norm(palms[side] - h[0]) >= 0.002 for side, h in self._hands.items())
        if self._fix_dir is None or np.arccos(_unit_clip(gaze @ self._fix_dir)) > 0.03:
            self._fix_dir, self._fix_since = gaze.copy(), t  # the head moves: no fixation yet
        elif t - self._fix_since > 0.3:
            if self._fixation == "person":
                self._contact_at = t  # it is looking at me (eye contact lasts as long as the look)
            person = view.body_position("avatar") + [0.0, 0.0, AVATAR_EYES]
            to_person = (person - eye) / _norm(person - eye)
            at_person = np.arccos(_unit_clip(gaze @ to_person)) < 0.4
            target = "person" if at_person else self._read(view, eye, gaze, 0.0)
            if target != self._fixation and target is not None:
                self._fixation = target
                self.round["events"] += 1
                if target == "person":
                    self._contact_at = t
                    pointing = [h for h in self._hands.values() if h[2]]
                    if pointing:  # it looks at me while its arm points
                        events.append(("point_contact", pointing[0][3], p.p_point_contact))
                else:
                    alternating = t - self._contact_at < p.window_s
                    bias = 0.0 if self.realised else p.dominant_eye_bias_rad
                    seen = self._read(view, eye, gaze, bias + self.rng.normal(0.0, p.gaze_noise_rad))
                    kind, prob = (
                        ("gaze_alternating", p.p_gaze_alternating) if alternating else ("gaze", p.p_gaze_single)
                    )
                    if not reaching:  # an arm on its way out is watched, not the eyes (000 §V-B)
                        events.append((kind, seen, prob))
        for side, shoulder_body in _SHOULDERS:
            palm = palms[side]
            shoulder = view.body_position(shoulder_body)
            prev = self._hands.get(side)
            still = prev is not None and _norm(palm - prev[0]) < 0.002
            since = prev[1] if still else t
            extended = palm[0] - shoulder[0] > 0.6 and palm[2] < shoulder[2] + 0.3
            was, target = (prev[2], prev[3]) if prev is not None else (False, None)
            if extended and still and t - since > 0.3 and not was:
                d = (palm - shoulder) / _norm(palm - shoulder)
                target = self._along(view, shoulder, d, self.rng.normal(0.0, p.point_noise_rad))
                self.round["events"] += 1
                contact = t - self._contact_at < p.window_s
                events.append(
                    ("point_contact" if contact else "point", target, p.p_point_contact if contact else p.p_point)
                )
                was = True
            elif not extended:
                was = False
            self._hands[side] = (palm if still else palm.copy(), since, was, target)
        return events

    # -- what they do ---------------------------------------------------------------------------------
    def _carry(self, view: PersonView, name: str, goal: np.ndarray) -> Iterator[list[HumanInput]]:
        start = view.object_position(name)
        yield [Grab(name, tuple(start), tuple(start))]
        for q in path(start, goal, self.dt, self._clearance(view, start, goal)):
            yield [Drag(tuple(q))]
        yield [Release()]

    @staticmethod
    def _clearance(view: PersonView, start: np.ndarray, goal: np.ndarray, lift: float = 0.12) -> float:
        """How high to lift the object: over a robot hand stretched out across its way (a person hands
        the object past the hand rather than pushing it into the fingers)."""
        lo, hi = sorted((float(goal[0]), float(start[0])))
        for side in ("left", "right"):
            palm = view.body_position(f"{side}_hand_palm")
            near = min(abs(palm[1] - start[1]), abs(palm[1] - goal[1])) < 0.25
            if lo - 0.15 < palm[0] < hi + 0.15 and near:
                lift = max(lift, float(palm[2]) + 0.2 - float(start[2]))
        return lift

    def _hand_over(self, view: PersonView, name: str, outside: bool) -> Iterator[list[HumanInput]]:
        for _ in range(int(self.p.reaction_s / self.dt)):
            yield []
        self.round["tries"] += 1
        self._tries += 1
        start = view.object_position(name)
        z = self._set_z.setdefault(name, float(start[2]))
        lo, hi = self.p.outside_x if outside else self.p.reach_x
        goal = np.array([self.rng.uniform(lo, hi), float(np.clip(start[1], -0.3, 0.3)), z])
        yield from self._carry(view, name, goal)
        self._placed_at = view.time

    def _test(self, view: PersonView) -> Iterator[list[HumanInput]]:
        """A bored tester's experiment before helping: hide an object a while, move one, or stack two."""
        names = sorted(view.objects())
        kind = str(self.rng.choice(["hide", "move", "stack"]))
        self.round["test"] = kind
        a = names[int(self.rng.integers(len(names)))]
        start = view.object_position(a)
        if kind == "hide":  # held up behind the person's shoulder a while, out of the robot's view, put back
            yield [Grab(a, tuple(start), tuple(start))]
            away = path(start, start + [0.35, 0.0, 0.45], self.dt, lift=0.0)
            for q in away:
                yield [Drag(tuple(q))]
            for _ in range(int(1.5 / self.dt)):
                yield []
            for q in away[::-1]:
                yield [Drag(tuple(q))]
            yield [Release()]
        elif kind == "move":
            goal = np.array([self.rng.uniform(1.3, 1.45), self.rng.uniform(-0.5, 0.5), start[2]])
            yield from self._carry(view, a, goal)
        else:
            b = [n for n in names if n != a][int(self.rng.integers(len(names) - 1))]
            top = view.object_position(b)
            yield from self._carry(view, a, top + [0.0, 0.0, 0.08])


class NaivePerson:
    """The `naive` profile: seed 000's naive helper where the phase gives gesture numbers
    (`participants.naive`), else the demo study's hand-over helper (studies.participants.helper.Helper)."""

    profile = "naive"

    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01):
        self.code = code
        self._helper, self._gestures = Helper(code, rng, dt), GestureParticipant(code, rng, dt, "naive")
        self._active: Any = self._helper

    @property
    def log(self) -> list[dict[str, Any]]:
        return self._gestures.log

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        gestures = "naive" in dict(episode.params.get("participants", {}))
        self._active = self._gestures if gestures else self._helper
        self._active.begin_episode(episode, view)

    def poll(self, view: PersonView) -> list[HumanInput]:
        return self._active.poll(view)

    def end_episode(self, outcome: str) -> None:
        self._active.end_episode(outcome)
