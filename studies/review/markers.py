"""Timeline markers of a recorded session: episode starts and ends, grabs, hand-overs, cards, gestures, rewards.

Read from what the recording holds: study events (episode start and end, with outcome and reward), the
participant's inputs (a grab of a robot link is a `grab`, kinesthetic teaching; a grab of one of the
scene's objects is a `hand-over`; showing the card is `card`) and the learner's decisions (a decision
named after a gesture is `gesture`, and so is one to look at the person, ST(human), the communicative
half of seed 000's gaze and pointing; a `reward` decision, or an episode end with non-zero reward, is
`reward`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

MARKER_KINDS = ("episode_start", "episode_end", "grab", "hand-over", "card", "gesture", "reward")
# Seed 000's gestures are sequences of SEARCH-TRACK(human) with ST(obj) (gaze) or a failed RG(obj)
# (pointing): turning to the person is the communicative half of either, so it marks one.
GESTURE_ACTIONS = {"st_human": "ST(human), looks at the person"}
GESTURE_WORDS = frozenset({"gaze", "point", "pointing", "gesture", "look"})  # whole words of a decision name


@dataclass(frozen=True)
class Marker:
    t: float  # session time [s]
    kind: str  # one of MARKER_KINDS
    label: str


def _objects_of(scenario: str) -> frozenset[str]:
    from sim.scenarios import SCENARIOS

    spec = SCENARIOS.get(scenario)
    return frozenset(spec.objects) if spec is not None else frozenset()


def markers_of(events: list, decisions: list, inputs: list, scenario: str) -> list[Marker]:
    """Markers in time order from the decoded sparse channels (lists of `Timed`)."""
    objects = _objects_of(scenario)
    out: list[Marker] = []
    for e in events:
        kind = e.data.get("event")
        where = f"{e.data.get('phase', '')} #{e.data.get('trial', '')}".strip()
        details: dict[str, Any] = e.data.get("details") or {}
        if kind == "episode_start":
            out.append(Marker(e.t, "episode_start", f"start {where}"))
        elif kind == "episode_end":
            out.append(Marker(e.t, "episode_end", f"end {where}: {details.get('outcome', '?')}"))
            reward = details.get("reward")
            if isinstance(reward, int | float) and reward != 0:
                out.append(Marker(e.t, "reward", f"episode reward {reward:g}"))
    for i in inputs:
        kind = i.data.get("kind")
        if kind == "grab":
            body = str(i.data.get("body", ""))
            out.append(Marker(i.t, "hand-over" if body in objects else "grab", f"{kind} {body}"))
        elif kind == "show_card":
            out.append(Marker(i.t, "card", f"card {i.data.get('colour', '')}".strip()))
    for d in decisions:
        name = str(d.data.get("decision", ""))
        action = str((d.data.get("details") or {}).get("action", ""))
        if name == "reward":
            out.append(Marker(d.t, "reward", "learner: reward"))
        elif GESTURE_WORDS.intersection(re.split(r"[^a-z]+", name.lower())):
            out.append(Marker(d.t, "gesture", f"learner: {name}"))
        elif action in GESTURE_ACTIONS:
            out.append(Marker(d.t, "gesture", f"learner: {GESTURE_ACTIONS[action]}"))
    out.sort(key=lambda m: m.t)  # stable: at one instant, events, then inputs, then decisions, in file order
    return out
