"""InputRules: the checks on a human input that can be made before it reaches the session thread.

The world validates every input again when it applies it; these checks exist so that the API can answer
422 at once (an unknown body, a button the robot lacks, a target across the room) instead of accepting an
event the session thread will only drop. They read facts fixed at world construction, plus the last
published body positions for "is the grab point on that body".
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.errors import InvalidInputError
from sim.inputs import Drag, Grab, HumanInput, Press, ShowCard

GRAB_SLACK = 0.15  # [m]: the body may have moved since the last published pose


class InputRules:
    def __init__(
        self,
        robot: str,
        grabbable: Mapping[str, float],  # body -> radius of its geoms around its origin [m]
        buttons: tuple[str, ...],
        card_colours: tuple[str, ...],
        workspace_radius: float,
    ):
        self.robot = robot
        self.grabbable = dict(grabbable)
        self.buttons = tuple(buttons)
        self.card_colours = tuple(card_colours)
        self.workspace_radius = float(workspace_radius)

    @classmethod
    def of_world(cls, world) -> InputRules:
        """The rules of a reset `sim.world.World` (call from the thread that owns it)."""
        from sim.world import BUTTONS, CARD_COLOURS, WORKSPACE_RADIUS

        robot = world.robot
        return cls(robot, world.grabbable(), BUTTONS[robot], CARD_COLOURS, WORKSPACE_RADIUS)

    def check(self, event: HumanInput, body_pos: Mapping[str, np.ndarray] | None = None) -> None:
        """Raise InvalidInputError, naming what is valid, for an input this world cannot apply."""
        if isinstance(event, Grab):
            if event.body not in self.grabbable:
                raise InvalidInputError(f"cannot grab {event.body!r}; grabbable bodies: {sorted(self.grabbable)}")
            point = self._finite3(event.point, "grab point")
            self._within_workspace(self._finite3(event.target, "grab target"))
            if body_pos is not None and event.body in body_pos:
                reach = self.grabbable[event.body] + 0.05 + GRAB_SLACK
                dist = float(np.linalg.norm(point - np.asarray(body_pos[event.body])))
                if dist > reach:
                    raise InvalidInputError(
                        f"grab point {point.tolist()} is not on {event.body!r}: "
                        f"{dist:.2f} m from it, at most {reach:.2f} m"
                    )
        elif isinstance(event, Drag):
            self._within_workspace(self._finite3(event.target, "drag target"))
        elif isinstance(event, ShowCard):
            if event.colour not in self.card_colours:
                raise InvalidInputError(f"no {event.colour!r} card; cards: {list(self.card_colours)}")
        elif isinstance(event, Press) and event.button not in self.buttons:
            raise InvalidInputError(f"no button {event.button!r} on {self.robot}; buttons: {list(self.buttons)}")

    @staticmethod
    def _finite3(value, what: str) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{what} must be three numbers [m], got {value!r}") from None
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{what} must be three finite numbers [m], got {value!r}")
        return arr

    def _within_workspace(self, target: np.ndarray) -> None:
        dist = float(np.linalg.norm(target))
        if dist > self.workspace_radius:
            raise InvalidInputError(
                f"target {target.tolist()} is {dist:.2f} m from the world origin; at most {self.workspace_radius} m"
            )
