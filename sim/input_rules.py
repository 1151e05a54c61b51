"""InputRules: what a world accepts from a person, written once for the world and for an early refusal.

The world checks every input with its rules before it applies any (`World.step`); the server checks an
input with the same rules as it arrives, so that the API can answer 422 at once (an unknown body, a
button the robot lacks, a target across the room) instead of queueing an event the session would only
drop. The rules are fixed when the world is reset; what changes as it runs (where the bodies are,
whether a grab is in progress) is passed to `check` by whoever knows it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from sim.errors import InvalidInputError
from sim.inputs import Drag, Grab, HideCard, HumanInput, Presence, Press, Release, ShowCard

WORKSPACE_RADIUS = 4.0  # a grab target further than this from the origin is absurd [m]
CARD_COLOURS = ("white",)
BUTTONS = {"katana": ("gripper",), "dexter": ()}
GRAB_MARGIN = 0.05  # a grab point may lie this far outside the sphere of a body's geoms [m]


class InputRules:
    def __init__(
        self,
        robot: str,
        grabbable: Mapping[str, float],  # body -> radius of its geoms around its origin [m]
        buttons: tuple[str, ...],
        card_colours: tuple[str, ...] = CARD_COLOURS,
        workspace_radius: float = WORKSPACE_RADIUS,
    ):
        self.robot = robot
        self.grabbable = dict(grabbable)
        self.buttons = tuple(buttons)
        self.card_colours = tuple(card_colours)
        self.workspace_radius = float(workspace_radius)

    def check(
        self,
        event: HumanInput,
        body_position: Callable[[str], np.ndarray | None] | None = None,
        grabbing: bool | None = None,
        slack: float = 0.0,
    ) -> None:
        """Raise InvalidInputError, naming what is valid, for an input the world would refuse.

        `body_position(body)` [m] places a grab point on its body, `slack` [m] widening the reach for
        positions that may be stale (None, or a body it returns None for: not checked); `grabbing` says
        whether a grab is in progress when the input comes (None: not known, a drag is not checked)."""
        if isinstance(event, Grab):
            if event.body not in self.grabbable:
                raise InvalidInputError(f"cannot grab {event.body!r}; grabbable bodies: {sorted(self.grabbable)}")
            point = finite3(event.point, "grab point")
            self._within_workspace(finite3(event.target, "grab target"))
            body = body_position(event.body) if body_position is not None else None
            if body is not None:
                reach = self.grabbable[event.body] + GRAB_MARGIN + slack
                dist = float(np.linalg.norm(point - np.asarray(body)))
                if dist > reach:
                    raise InvalidInputError(
                        f"grab point {point.tolist()} is not on {event.body!r}: "
                        f"{dist:.2f} m from it, at most {reach:.2f} m"
                    )
            unit_quat(event.orientation)
        elif isinstance(event, Drag):
            self._within_workspace(finite3(event.target, "drag target"))
            if grabbing is False:
                raise InvalidInputError("drag without a grab: send Grab(body, point, target) first")
            unit_quat(event.orientation)
        elif isinstance(event, ShowCard):
            if event.colour not in self.card_colours:
                raise InvalidInputError(f"no {event.colour!r} card; cards: {list(self.card_colours)}")
        elif isinstance(event, Press):
            if event.button not in self.buttons:
                raise InvalidInputError(f"no button {event.button!r} on {self.robot}; buttons: {list(self.buttons)}")
        elif isinstance(event, Presence):
            if not isinstance(event.present, bool):
                raise InvalidInputError(f"presence must be true or false, got {event.present!r}")
        elif not isinstance(event, Release | HideCard):
            raise InvalidInputError(
                f"unknown input {event!r}; inputs: Grab, Drag, Release, ShowCard, HideCard, Press, Presence"
            )

    def _within_workspace(self, target: np.ndarray) -> None:
        dist = float(np.linalg.norm(target))
        if dist > self.workspace_radius:
            raise InvalidInputError(
                f"target {target.tolist()} is {dist:.2f} m from the world origin; at most {self.workspace_radius} m"
            )


def finite3(value, what: str) -> np.ndarray:
    """Three finite numbers [m] as an array, or InvalidInputError saying what `what` must be."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be three numbers [m], got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{what} must be three finite numbers [m], got {value!r}")
    return arr


def unit_quat(value) -> np.ndarray | None:
    """A held orientation: None, or four finite numbers of unit norm (wxyz), normalised."""
    if value is None:
        return None
    try:
        q = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"orientation must be a wxyz quaternion, got {value!r}") from None
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
        raise InvalidInputError(f"orientation must be four finite numbers of unit norm (wxyz), got {value!r}")
    return q / np.linalg.norm(q)
