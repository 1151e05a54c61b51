"""The human-input vocabulary: what a person (real, simulated or programmatic) can do to a world.

Every participant source produces these; the world applies them as physics (DESIGN §2). Positions are
in the world frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Vec3 = tuple[float, float, float]


Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Grab:
    """Take hold of `body` at `point` and pull it towards `target` (MuJoCo's mouse spring).

    With `orientation` (a wxyz quaternion in the world frame) the hand also turns the body towards that
    orientation, as a hand closed around a wrist does; a mouse gives only the point (None).
    """

    body: str
    point: Vec3
    target: Vec3
    orientation: Quat | None = None
    kind: Literal["grab"] = "grab"


@dataclass(frozen=True)
class Drag:
    """Move the held point's target (and, if given, the orientation the hand holds)."""

    target: Vec3
    orientation: Quat | None = None
    kind: Literal["drag"] = "drag"


@dataclass(frozen=True)
class Release:
    """Let go of whatever is held."""

    kind: Literal["release"] = "release"


@dataclass(frozen=True)
class ShowCard:
    """Hold a card of `colour` up in front of the robot's camera until HideCard."""

    colour: str = "white"
    kind: Literal["show_card"] = "show_card"


@dataclass(frozen=True)
class HideCard:
    kind: Literal["hide_card"] = "hide_card"


@dataclass(frozen=True)
class Press:
    """Press a button on the robot (the Katana's gripper-open button is "gripper")."""

    button: str
    kind: Literal["press"] = "press"


@dataclass(frozen=True)
class Presence:
    """The person steps up to the table (True) or away from it (False)."""

    present: bool
    kind: Literal["presence"] = "presence"


HumanInput = Grab | Drag | Release | ShowCard | HideCard | Press | Presence
INPUT_KINDS: dict[str, type] = {
    cls.kind: cls  # type: ignore[attr-defined]
    for cls in (Grab, Drag, Release, ShowCard, HideCard, Press, Presence)
}


def input_to_dict(event: HumanInput) -> dict:
    """A JSON-ready dict of an input (for logs and the wire); `input_from_dict` inverts it."""
    out = {"kind": event.kind}
    for key, value in vars(event).items():
        if key != "kind" and not (key == "orientation" and value is None):
            out[key] = list(value) if isinstance(value, tuple) else value
    return out


def input_from_dict(data: dict) -> HumanInput:
    from sim.errors import InvalidInputError

    kind = data.get("kind")
    if kind not in INPUT_KINDS:
        raise InvalidInputError(f"unknown input kind {kind!r}; kinds: {sorted(INPUT_KINDS)}")
    fields = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items() if k != "kind"}
    try:
        return INPUT_KINDS[kind](**fields)
    except TypeError as exc:
        raise InvalidInputError(f"bad fields for input {kind!r}: {exc}") from None
