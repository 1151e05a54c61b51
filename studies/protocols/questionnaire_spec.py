"""The optional `[[questionnaires]]` of a protocol: blocks of items shown before or after the live session.

    [[questionnaires]]
    name = "workload"        # unique, [a-z0-9][a-z0-9_-]*: the block's id in the answers
    when = "after"           # WHEN: "before" (after consent, before the session) or "after" (before the code)
    title* = ""  intro* = "" # the page's heading and its text (a ready block has its own)
    block* = "nasa_tlx"      # a ready block (studies.questionnaires.blocks.BLOCKS), or else items:
    scales* = [...]          # a ready block's sub-scales to ask (default: all of them)
    [[questionnaires.items]] id (unique in the block), kind (ITEM_KINDS), text, required* (default true),
                             likert: points (2..11), anchors (2 or `points` strings);
                             scale: min, max, step* (default 1), anchors (2 strings);
                             single / multiple: choices (unique strings), multiple: min*, max* (how many);
                             number: min*, max*; text: max_length* (default 2000); hint* (any kind)

Blocks of one `when` are shown in file order, one page each.
"""

from __future__ import annotations

from studies.protocols.table import REQUIRED, Table
from studies.questionnaires.blocks import BLOCKS
from studies.questionnaires.items import ITEM_KINDS, TEXT_MAX, WHEN, Item, Questionnaire

QUESTIONNAIRE_KEYS = ("name", "when", "title", "intro", "block", "scales", "items")
ITEM_KEYS = ("id", "kind", "text", "required", "hint", "points", "anchors", "min", "max", "step", "choices",
             "max_length")  # fmt: skip
_KIND_KEYS = {
    "likert": ("points", "anchors"), "scale": ("min", "max", "step", "anchors"), "single": ("choices",),
    "multiple": ("choices", "min", "max"), "number": ("min", "max"), "text": ("max_length",),
}  # fmt: skip


def _strings(t: Table, key: str, default=REQUIRED) -> tuple[str, ...]:
    values = t._get(key, (list,), "an array of strings", default)
    for i, v in enumerate(values):
        if not isinstance(v, str) or not v.strip():
            t.fail(f"{key}[{i}]", f"expected a non-empty string, got {v!r}", "non-empty strings")
    if len(set(values)) != len(values):
        t.fail(key, f"duplicate entries in {values}", "unique strings")
    return tuple(values)


def _item(t: Table) -> Item:
    kind = t.string("kind", choices=ITEM_KINDS)
    Table(t.file, t.path, t.data, ("id", "kind", "text", "required", "hint", *_KIND_KEYS[kind]))
    common = dict(id=t.name("id"), kind=kind, text=t.name("text"), required=t.boolean("required", True),
                  hint=t.string("hint", ""))  # fmt: skip
    if kind == "likert":
        points = t.integer("points", 2)
        if points > 11:
            t.fail("points", f"got {points}", "2 to 11 points")
        anchors = _strings(t, "anchors")
        if len(anchors) not in (2, points):
            t.fail("anchors", f"{len(anchors)} anchors for {points} points", f"2 (the ends) or {points} strings")
        return Item(**common, points=points, anchors=anchors)
    if kind == "scale":
        low, high, step = t.number("min"), t.number("max"), t.number("step", 1.0, positive=True)
        n = (high - low) / step
        if high <= low or abs(n - round(n)) > 1e-9 or n > 200:
            allowed = "min < max, (max - min) a multiple of step, at most 200 steps"
            t.fail("step", f"{low}..{high} in steps of {step}", allowed)
        anchors = _strings(t, "anchors")
        if len(anchors) != 2:
            t.fail("anchors", f"{len(anchors)} anchors", "2 strings: the low end and the high end")
        return Item(**common, minimum=low, maximum=high, step=step, anchors=anchors)
    if kind in ("single", "multiple"):
        choices = _strings(t, "choices")
        if len(choices) < 2:
            t.fail("choices", "fewer than two choices", "two or more strings")
        if kind == "single":
            return Item(**common, choices=choices)
        low = t.integer("min", 0, None) if "min" in t.data else None
        high = t.integer("max", 1, None) if "max" in t.data else None
        if high is not None and (high > len(choices) or (low is not None and low > high)):
            t.fail("max", f"min {low}, max {high} of {len(choices)} choices", "min <= max <= the number of choices")
        return Item(**common, choices=choices, minimum=low, maximum=high)
    if kind == "number":
        low = t.number("min") if "min" in t.data else None
        high = t.number("max") if "max" in t.data else None
        if low is not None and high is not None and low > high:
            t.fail("max", f"min {low} > max {high}", "min <= max")
        return Item(**common, minimum=low, maximum=high)
    return Item(**common, max_length=t.integer("max_length", 1, TEXT_MAX))


def _questionnaire(t: Table) -> Questionnaire:
    name, when = t.name("name"), t.string("when", choices=WHEN)
    from studies.protocols.protocol import NAME_PATTERN  # the protocol's own name rule (it imports this module)

    if not NAME_PATTERN.fullmatch(name) or len(name) > 64:
        t.fail("name", f"invalid name {name!r}", "lower-case letters, digits, '_' and '-', at most 64")
    title, intro = t.string("title", "").strip(), t.string("intro", "").strip()
    if "block" in t.data:
        block = t.string("block", choices=BLOCKS)
        if "items" in t.data:
            t.fail("items", "a ready block brings its own items", "either block or items")
        make, scales, default_title, instruction, source = BLOCKS[block]
        chosen = _strings(t, "scales", [])
        for i, s in enumerate(chosen):
            if s not in scales:
                t.fail(f"scales[{i}]", f"unknown sub-scale {s!r} of {block}", list(scales))
        if block == "godspeed" and tuple(chosen) == ("perceived_safety",):
            from studies.questionnaires.blocks import GODSPEED_EMOTION

            instruction = GODSPEED_EMOTION
        return Questionnaire(
            name, when, title or default_title, make(chosen), intro or instruction, block, source, chosen
        )
    if "scales" in t.data:
        t.fail("scales", "scales choose among a ready block's sub-scales", "block = one of " + ", ".join(BLOCKS))
    items = tuple(_item(i) for i in t.tables("items", ITEM_KEYS))
    if not items:
        t.fail("items", "a questionnaire needs at least one item", "one or more [[questionnaires.items]]")
    ids = [i.id for i in items]
    if len(set(ids)) != len(ids):
        t.fail("items", f"duplicate item ids in {ids}", "unique ids")
    return Questionnaire(name, when, title or name, items, intro)


def parse_questionnaires(root: Table) -> tuple[Questionnaire, ...]:
    blocks = tuple(_questionnaire(t) for t in root.tables("questionnaires", QUESTIONNAIRE_KEYS, []))
    names = [q.name for q in blocks]
    if len(set(names)) != len(names):
        root.fail("questionnaires", f"duplicate questionnaire names in {names}", "unique names")
    return blocks
