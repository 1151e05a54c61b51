"""`Item` and `Questionnaire`: what a protocol asks its participants, and the server-side check of an answer.

Kinds (ITEM_KINDS): `likert` (1..points, anchors at the ends or one per point), `scale` (min..max in steps
of `step`, anchors at the ends: NASA-TLX's 0-100 in fives), `single` (one of `choices`), `multiple` (any
of `choices`, `min`/`max` of them), `text` (free text, at most `max_length` characters) and `number`
(`min`/`max`). An answer that does not fit raises `AnswerError` with the message the page shows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from studies.errors import StudiesError

ITEM_KINDS = ("likert", "scale", "single", "multiple", "text", "number")
WHEN = ("before", "after")  # before the live session (after consent) or after it (before the completion code)
TEXT_MAX = 2000  # characters of a free-text answer, unless the item says otherwise


class AnswerError(StudiesError):
    """An answer the item cannot take; the message is the participant's."""


@dataclass(frozen=True)
class Item:
    id: str
    kind: str  # ITEM_KINDS
    text: str
    required: bool = True
    choices: tuple[str, ...] = ()  # single, multiple
    anchors: tuple[str, ...] = ()  # likert, scale: (low end, high end), or one per point (likert)
    points: int = 0  # likert
    minimum: float | None = None  # number, scale; multiple: fewest choices
    maximum: float | None = None  # number, scale; multiple: most choices
    step: float = 1.0  # scale
    max_length: int = TEXT_MAX  # text
    scale: str = ""  # the sub-scale the item belongs to (Godspeed's "likeability", TLX's "mental")
    hint: str = ""  # a longer explanation shown under the question (NASA-TLX's rating scale definitions)

    def values(self) -> list[int | float]:
        """The values a likert or scale item offers, low to high."""
        if self.kind == "likert":
            return list(range(1, self.points + 1))
        if self.kind == "scale":
            n = round((self.maximum - self.minimum) / self.step)
            return [_plain(self.minimum + k * self.step) for k in range(n + 1)]
        return []

    def check(self, raw: Any) -> Any:
        """The stored value of an answer (None when unanswered); AnswerError when it does not fit."""
        if raw is None or raw == "" or raw == []:
            return None
        if self.kind in ("likert", "scale"):
            value = _number(raw)
            if value not in self.values():
                raise AnswerError(f"choose one of the points from {self.values()[0]} to {self.values()[-1]}")
            return _plain(value)
        if self.kind == "single":
            if raw not in self.choices:
                raise AnswerError("choose one of the options shown")
            return raw
        if self.kind == "multiple":
            picked = raw if isinstance(raw, list) else [raw]
            if any(p not in self.choices for p in picked) or len(set(picked)) != len(picked):
                raise AnswerError("choose among the options shown, each at most once")
            if self.minimum is not None and len(picked) < self.minimum:
                raise AnswerError(f"choose at least {int(self.minimum)}")
            if self.maximum is not None and len(picked) > self.maximum:
                raise AnswerError(f"choose at most {int(self.maximum)}")
            return [c for c in self.choices if c in picked]
        if self.kind == "text":
            if not isinstance(raw, str):
                raise AnswerError("write your answer as text")
            if len(raw) > self.max_length:
                raise AnswerError(f"at most {self.max_length} characters, please (this is {len(raw)})")
            return raw.strip() or None
        value = _number(raw)  # number
        lo, hi = self.minimum, self.maximum
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            if lo is not None and hi is not None:
                raise AnswerError(f"give a number from {_plain(lo)} to {_plain(hi)}")
            raise AnswerError(f"give a number of at least {_plain(lo)}" if lo is not None else f"at most {_plain(hi)}")
        return _plain(value)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "kind": self.kind, "text": self.text, "required": self.required}
        out.update({k: v for k, v in (("scale", self.scale), ("hint", self.hint)) if v})
        if self.kind in ("single", "multiple"):
            out["choices"] = list(self.choices)
        if self.kind in ("likert", "scale"):
            out["anchors"] = list(self.anchors)
        if self.kind == "likert":
            out["points"] = self.points
        if self.kind == "scale":
            out["step"] = self.step
        if self.kind in ("number", "scale", "multiple"):
            out.update({k: v for k, v in (("min", self.minimum), ("max", self.maximum)) if v is not None})
        if self.kind == "text":
            out["max_length"] = self.max_length
        return out


@dataclass(frozen=True)
class Questionnaire:
    """One block of items shown on one page, `when` in the participant's path."""

    name: str
    when: str  # WHEN
    title: str
    items: tuple[Item, ...]
    intro: str = ""
    block: str = ""  # the ready block it was made from (studies.questionnaires.blocks.BLOCKS), if any
    source: str = ""  # the block's published source, cited on the page and in the report
    scales: tuple[str, ...] = ()  # the ready block's sub-scales the protocol chose (empty: all)

    def check(self, answers: Mapping[str, Any], final: bool) -> tuple[dict[str, Any], dict[str, str]]:
        """(the values that fit, a message per item that does not); `final`: required items must be there."""
        values, errors = {}, {}
        unknown = sorted(set(answers) - {i.id for i in self.items})
        if unknown:
            errors["_"] = f"unknown items {unknown}"
        for item in self.items:
            try:
                value = item.check(answers.get(item.id))
            except AnswerError as e:
                errors[item.id] = str(e)
                continue
            if value is not None:
                values[item.id] = value
            elif final and item.required:
                errors[item.id] = "this question needs an answer"
        return values, errors

    def to_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "when": self.when, "title": self.title, "intro": self.intro}
        if self.block:  # a ready block is its name and sub-scales; its items are the code's
            return {**out, "block": self.block, "scales": list(self.scales)}
        return {**out, "items": [i.to_dict() for i in self.items]}


def _number(raw: Any) -> float:
    if isinstance(raw, bool):
        raise AnswerError("give a number")
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise AnswerError("give a number") from None
    if not math.isfinite(value):
        raise AnswerError("give a number")
    return value


def _plain(value: float | None) -> int | float | None:
    """12.0 -> 12 (how a person wrote it), 2.5 stays."""
    return int(value) if value is not None and float(value).is_integer() else value
