"""Assignment of participants who join through a study link to slots of the protocol's compiled schedule.

A slot is one participant of the schedule (`studies.protocols.schedule`): its role, its group (the protocol's
counterbalancing: latin square, random or none) and its phase order. The counterbalancing is already in
the slots; assignment decides which free slot a newcomer takes so that the cells (role × group) fill
evenly, counting only **completed** sessions:

- a slot is *completed* once its participant's session completed, *held* while its participant's live
  session steps or they were seen within `timeout_s`, else *free*; an abandoned hold (not seen for
  `timeout_s`) is reclaimed: its slot is free again and the decision lists it;
- training slots fill before test slots (the schedule's order), as the seeds trained before testing;
- among the free slots of that role, the newcomer takes one of the cell with the fewest completed
  sessions, then the fewest held, then the lowest index;
- a protocol whose learner carries across participants (`sequential`) trains one participant after
  another: a slot is offered only when every slot before it is completed, so one participant at a time.

`choose_slot` is pure (the clock is an argument); `server.study_participants` logs every `Decision` in
the Assignment table.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from studies.protocols.schedule import ParticipantSchedule

HOLDING = ("consented", "running")


@dataclass(frozen=True)
class SlotUse:
    """One enrollment as the assigner sees it."""

    enrollment_id: int
    slot: int
    state: str  # ENROLLMENT_STATES
    last_seen: dt.datetime
    live: bool = False  # its live session is open now (never reclaimed while it is)


@dataclass(frozen=True)
class Decision:
    slot: int | None  # None: no slot for the newcomer now
    reason: str  # assigned | full | busy
    reclaimed: tuple[int, ...] = ()  # enrollment ids whose holds were given up
    cells: dict[str, dict[str, int]] = field(default_factory=dict)  # "role/group" -> completed, held, free
    role: str | None = None
    group: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "assign",
            "slot": self.slot,
            "reason": self.reason,
            "role": self.role,
            "group": self.group,
            "reclaimed": list(self.reclaimed),
            "cells": self.cells,
        }


def cell_of(slot: ParticipantSchedule) -> str:
    return f"{slot.role}/{slot.group or '-'}"


def choose_slot(
    slots: Sequence[ParticipantSchedule],
    uses: Sequence[SlotUse],
    now: dt.datetime,
    timeout_s: float,
    sequential: bool = False,
) -> Decision:
    completed: set[int] = set()
    held: set[int] = set()
    stale: list[SlotUse] = []
    for u in uses:
        if u.state == "completed":
            completed.add(u.slot)
        elif u.state in HOLDING:
            if u.live or (now - u.last_seen).total_seconds() < timeout_s:
                held.add(u.slot)
            else:
                stale.append(u)
    reclaimed = tuple(u.enrollment_id for u in stale)
    cells: dict[str, dict[str, int]] = {}
    for s in slots:
        c = cells.setdefault(cell_of(s), {"completed": 0, "held": 0, "free": 0})
        c["completed" if s.index in completed else "held" if s.index in held else "free"] += 1
    free = [s for s in slots if s.index not in completed and s.index not in held]
    if not free:
        reason = "full" if len(completed) == len(slots) else "busy"
        return Decision(None, reason, reclaimed, cells)
    if sequential:
        first = min(free, key=lambda s: s.index)
        if any(s.index < first.index and s.index not in completed for s in slots) or held - completed:
            return Decision(None, "busy", reclaimed, cells)
        return Decision(first.index, "assigned", reclaimed, cells, first.role, first.group)
    role = min(free, key=lambda s: s.index).role
    candidates = [s for s in free if s.role == role]
    best = min(candidates, key=lambda s: (cells[cell_of(s)]["completed"] + cells[cell_of(s)]["held"], s.index))
    return Decision(best.index, "assigned", reclaimed, cells, best.role, best.group)
