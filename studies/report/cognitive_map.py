"""The cognitive map (002) as its recording tells it: where each recruited state put the gripper, the
transitions learned, every transition's potentials over time, and the bifurcation towards the two boxes.

All from `/learner/decisions` (state_recruited, transition_learned, the potentials out of the current
state) and `/tf` (the links' poses when a state was recruited); nothing from the learner object.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from studies.report.data import RECRUITED, SessionData, StudyData

Series = list[tuple[float, float]]  # (session time [s], potential)


@dataclass
class MapRecord:
    positions: dict[int, np.ndarray] = field(default_factory=dict)  # state -> gripper position [m], world
    recruited_at: dict[int, float] = field(default_factory=dict)  # state -> session time [s]
    transitions: set[tuple[int, int]] = field(default_factory=set)
    potentials: dict[str, Series] = field(default_factory=lambda: defaultdict(list))  # "i->j" -> series
    landmarks: dict[str, np.ndarray] = field(default_factory=dict)  # pick-up place and boxes, from /tf


LANDMARKS = ("pickup_place", "box1", "box2")


def _pair(name: str) -> tuple[int, int] | None:
    a, _, b = name.partition("->")
    return (int(a), int(b)) if a.isdigit() and b.isdigit() else None


def tool_positions(session: SessionData) -> dict[float, np.ndarray]:
    """Recruitment time -> the gripper's position: the fingers' midpoint (else the last link) in /tf."""
    frames = session.tool_path
    use = [f for f in frames if "finger" in f] or sorted(f for f in frames if "link" in f)[-1:]
    if not use:
        return {}
    out: dict[float, list[np.ndarray]] = defaultdict(list)
    for f in use:
        for t, p in frames[f]:
            out[t].append(np.asarray(p, float))
    return {t: np.mean(ps, axis=0) for t, ps in out.items() if len(ps) == len(use)}


def read_map(study: StudyData) -> MapRecord:
    """The map of the study's sessions (one learner carried across them shares its state numbers)."""
    rec = MapRecord()
    for s in study.sessions:
        where = tool_positions(s)
        for name in LANDMARKS:
            if name in s.tool_path and name not in rec.landmarks:
                rec.landmarks[name] = np.asarray(s.tool_path[name][0][1], float)
        for t, d in s.decisions:
            for e in d.get("events", ()):
                if e.get("event") == RECRUITED and e.get("state") is not None:
                    rec.recruited_at[int(e["state"])] = t
                    if t in where:
                        rec.positions[int(e["state"])] = where[t]
                elif e.get("event") == "transition_learned" and _pair(e.get("transition") or ""):
                    rec.transitions.add(_pair(e["transition"]))
            for name, value in (d.get("potentials") or {}).items():
                rec.potentials[name].append((t, float(value)))
                if _pair(name):
                    rec.transitions.add(_pair(name))
    return rec


def bifurcation(rec: MapRecord) -> tuple[int | None, dict[str, Series]]:
    """State A and the potentials of its transitions AB, AC (002 Fig. 5): the branching state whose
    outgoing transitions lead to both sides (towards box 1 at +y and box 2 at -y) and whose potentials
    were logged most; without positions, the branching state logged most."""
    by_source: dict[int, list[str]] = defaultdict(list)
    for name in rec.potentials:
        pair = _pair(name)
        if pair:
            by_source[pair[0]].append(name)
    branching = {a: names for a, names in by_source.items() if len(names) >= 2}
    if not branching:
        return None, {}

    def sides(a: int) -> set[int]:
        if a not in rec.positions:
            return set()
        dy = [rec.positions[_pair(n)[1]][1] - rec.positions[a][1] for n in branching[a] if _pair(n)[1] in rec.positions]
        return {int(np.sign(v)) for v in dy if abs(v) > 1e-3}

    both = [a for a in branching if sides(a) >= {-1, 1}]
    pool = both or list(branching)
    a = max(pool, key=lambda k: (sum(len(rec.potentials[n]) for n in branching[k]), -k))
    return a, {n: rec.potentials[n] for n in sorted(branching[a])}


def final_potentials(rec: MapRecord) -> dict[tuple[int, int], float]:
    """Each transition's last logged potential (0 for those never logged)."""
    out = {pair: 0.0 for pair in rec.transitions}
    for name, series in rec.potentials.items():
        pair = _pair(name)
        if pair and series:
            out[pair] = series[-1][1]
    return out
